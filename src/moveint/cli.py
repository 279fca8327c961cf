"""The ``moveint`` command: a thin layer over the Python API."""

from __future__ import annotations

import argparse
import os
import sys
import warnings
from pathlib import Path

from moveint.errors import ConfigError, MoveintError, MoveintWarning

DESCRIPTION = ("moveint: learn reactive human-robot interaction policies (MoVEInt and baselines), "
               "reproduce Table II, run a policy in a control loop. `moveint COMMAND --help` "
               "for each command.")


def _data_list(args: argparse.Namespace) -> None:
    from moveint.datasets import registry

    print(f"{'name':<18}{'present':<9}description")
    for name in registry.names():
        spec = registry.get_spec(name)
        where = "embedded" if spec.generated else (
            str(registry.find_file(name, args.data_dir) or "no"))
        print(f"{name:<18}{'yes' if registry.is_present(name, args.data_dir) else 'no':<9}"
              f"{spec.info.description}\n{'':<18}{'':<9}file: {where}")


def _data_info(args: argparse.Namespace) -> None:
    import numpy as np

    from moveint.datasets import load
    from moveint.evaluation.columns import label_width, left

    first = None
    for split in ("train", "test"):
        ds = load(args.name, split, args.data_dir)
        info = first = ds.info
        lengths = [t.length for t in ds]
        print(f"[{split}] {len(ds)} trajectories, {ds.num_windows()} windows, "
              f"{min(lengths)}-{max(lengths)} frames (median {float(np.median(lengths)):g})")
        n = label_width((f"{a} {name}" for a, name in enumerate(info.action_names)))
        print(f"  {left('action', n)}{'trajectories':>13}{'windows':>9}{'frames':>12}")
        for a, row in ds.per_action().items():
            frames = f"{row['min_len']}-{row['max_len']}"
            print(f"  {left(f'{a} {info.action_names[a]}', n)}{row['trajectories']:>13}{row['windows']:>9}"
                  f"{frames:>12}")
    assert first is not None
    info = first
    print(f"name: {info.name} - {info.description}")
    print(f"file: {info.file}  source: {info.source}")
    print(f"rate: {info.sample_rate:g} Hz (recorded at {info.source_rate:g} Hz); window w = "
          f"{info.window}: input = {info.window} human frames, target = the next {info.window} "
          "robot frames")
    print(f"input: {info.input_dim} = {info.window} x {len(info.human_layout)} human features "
          f"[{info.human_units}]: {', '.join(info.human_layout)}")
    print(f"target: {info.target_dim} = {info.window} x {len(info.robot_layout)} robot features "
          f"[{info.robot_units}]: {', '.join(info.robot_layout)}")
    print(f"Table II measure: window viewed as ({info.window}, {info.error_groups}, "
          f"{info.error_coords}), sum over coords, mean over groups and frames; unit "
          f"{info.error_unit}")


def _data_download(args: argparse.Namespace) -> None:
    from moveint.datasets import registry
    from moveint.datasets.download import download_file, is_present

    spec = registry.get_spec(args.name)
    if spec.generated:
        print(f"'{args.name}' is generated in memory; nothing to download")
        return
    info = spec.info
    dest = registry.download_dir(args.data_dir) / info.file
    if is_present(dest, info.sha256) and not args.force:
        print(f"{args.name}: already present at {dest}")
        return
    url = args.url or info.url
    print(f"{args.name}: downloading {url}\n  -> {dest}\n  licence/source: {info.source}")
    result = download_file(url, dest, info.sha256, name=args.name)
    note = "verified" if info.sha256 else "(no published checksum to verify against)"
    print(f"{args.name}: {result.nbytes} bytes, sha256 {result.sha256} {note}")


def _data_from_csv(args: argparse.Namespace) -> None:
    from moveint.datasets.csv_demos import collect, csv_to_demos

    kw = {k: getattr(args, k) for k in ("human_units", "robot_units", "window")
          if getattr(args, k) is not None}
    path = csv_to_demos(args.directory, args.out, name=args.name, human_joints=args.human_joints,
                        robot_joints=args.robot_joints, sample_rate=args.rate,
                        robot_kind=args.robot_kind, test_fraction=args.test_fraction,
                        actions=args.actions, **kw)
    print(f"wrote {path}")
    if args.test_fraction is not None:  # say which recordings were held out
        for action, files in collect(args.directory, args.test_fraction)["test"].items():
            print(f"test split, {action}: {', '.join(str(f.relative_to(args.directory)) for f in files)}")
    args.name = str(path)
    _data_info(args)
    print(f"next: moveint train --dataset {path} --out runs/{Path(path).stem}-s0")


RECIPES = ("paper", "original")  # moveint.training.RECIPES, without importing torch for --help
RECIPE_HELP = ("paper (default): PROTOCOL.md §5, the model selected on a validation split; "
               "original: the original code's recipe (all training trajectories, last epoch, its "
               "output activations and temporal-term reduction), to compare like with like with "
               "the 'orig. code' column")

DATASET_HELP = ("a registered dataset (`moveint data list`) or the path of an own-demonstrations "
                "file (.npz written by moveint.datasets.save_demos)")


# `moveint train` flags that set a TrainConfig field (None: not given on the command line)
TRAIN_FLAGS = ("epochs", "seed", "lr", "patience", "device", "refit", "val_fraction", "init_from",
               "recipe")


def _train_flags(args: argparse.Namespace) -> dict:
    """The TrainConfig fields given on the command line, as the run records them."""
    kw = {k: getattr(args, k) for k in TRAIN_FLAGS if getattr(args, k) is not None}
    if "init_from" in kw:  # recorded with the run: absolute, so it names the source from anywhere
        kw["init_from"] = str(Path(kw["init_from"]).resolve())
    return kw


def _train_config(args: argparse.Namespace):  # noqa: ANN202
    from moveint.training import TrainConfig

    return TrainConfig(**_train_flags(args))


def _check_resume_flags(args: argparse.Namespace) -> None:
    """--resume continues a run as it was configured; a flag asking otherwise is an error."""
    from moveint.training import checkpoint as ck
    from moveint.training.trainer import with_defaults

    # the run's settings with the defaults it took for keys it predates
    saved = with_defaults("train", ck.load_json(Path(args.resume) / ck.CONFIG).get("train", {}),
                          args.resume)
    clash = [f"--{k.replace('_', '-')} {getattr(args, k)} (the run has {saved[k]})"
             for k in ck.differing_keys(saved, _train_flags(args))]
    if clash:
        raise ConfigError(f"{args.resume}: --resume continues the run with its own settings; "
                          f"{', '.join(clash)} would change it. Drop the flag(s), or train a new "
                          "run with --out.")


def _train(args: argparse.Namespace) -> None:
    from moveint.evaluation.evaluate import evaluate, format_table
    from moveint.training import train

    if args.resume:
        if args.out and Path(args.out).resolve() != Path(args.resume).resolve():
            raise ConfigError(f"--resume {args.resume} continues that run in its own directory; "
                              f"drop --out {args.out} (or train a new run with --out alone)")
        started = (Path(args.resume) / "config.json").is_file()
        if started:
            _check_resume_flags(args)
        # a run killed before its config was written starts with the flags given now
        run = train(args.dataset or _saved_dataset(args.resume), args.resume, resume=True,
                    data_dir=args.data_dir, config=None if started else _train_config(args))
    else:
        if not args.dataset or not args.out:
            raise SystemExit("moveint train: --dataset and --out are required (or --resume RUN)")
        run = train(args.dataset, args.out, config=_train_config(args), data_dir=args.data_dir)
    print(f"run directory: {run}")
    from moveint.training import checkpoint as ck

    init = ck.load_json(Path(run) / ck.CONFIG).get("initialised_from")
    if init:
        print(f"initialised from {init['run']}: {init['copied']} tensors copied"
              + (f", not copied (shapes differ): {', '.join(init['not_copied'])}"
                 if init["not_copied"] else "")
              + (f"; its architecture kept: {', '.join(init['architecture_taken'])}"
                 if init.get("architecture_taken") else ""))
    if not args.no_eval:
        print(format_table(evaluate(run, "test", args.data_dir)))


def _saved_dataset(run: str) -> str:
    from moveint.datasets import dataset_source
    from moveint.training import checkpoint as ck

    return dataset_source(ck.load_json(Path(run) / ck.CONFIG))


def _evaluate(args: argparse.Namespace) -> None:
    from moveint.evaluation.evaluate import evaluate, format_table
    from moveint.training.checkpoint import unfinished_note

    for run in args.run_dirs:
        result = evaluate(run, args.split, args.data_dir, dataset=args.dataset)
        if (note := unfinished_note(run)) is not None:
            print(note, file=sys.stderr)
        print(format_table(result))
        print(f"saved {Path(run) / ('eval_' + args.split)}.json / .csv")


def _reproduce(args: argparse.Namespace) -> None:
    from moveint.evaluation.reproduce import format_summary, reproduce

    epochs = args.epochs if args.epochs is not None else (100 if args.dataset == "synthetic"
                                                          else 400)
    from moveint.datasets import name_of

    name = name_of(args.dataset)  # own demonstrations: the name in the file, not its path
    print(f"reproduce {name}: seeds {args.seeds}, {epochs} epochs, runs in "
          f"{Path(args.out) / name}")
    from moveint.training import TrainConfig

    TrainConfig(recipe=args.recipe, refit=args.refit)  # refuse a clash before anything is logged
    results, rows = reproduce(args.dataset, args.seeds, args.out, epochs, args.data_dir,
                              args.jobs, device=args.device, refit=args.refit, recipe=args.recipe)
    label = "moveint" if args.recipe == "paper" else f"moveint, the {args.recipe} code's recipe"
    print(format_summary(name, results[0].unit, args.seeds, rows, method=label,
                         note=results[0].paper_note()))


def _compare(args: argparse.Namespace) -> None:
    from moveint.evaluation.compare import compare, dropped_methods, format_text, save

    c = compare(args.dataset, args.methods, args.seeds, args.out, args.epochs, args.data_dir,
                args.jobs)
    print(format_text(c))
    stem = Path(args.out) / c.dataset / "table2"
    gone = dropped_methods(c, stem)
    print("saved " + ", ".join(str(p) for p in save(c, stem)))
    if gone:
        print(f"note: the table replaced held {', '.join(gone)} too; their runs are kept: give "
              f"--methods {' '.join([*c.rows, *gone])} to tabulate them together", file=sys.stderr)


def _cross_validate(args: argparse.Namespace) -> None:
    import dataclasses

    import moveint.datasets as mds
    from moveint.evaluation.crossval import cross_validate, format_results, paired_ratios, results_to_dict
    from moveint.training import TrainConfig
    from moveint.training import checkpoint as ck

    if args.against and Path(args.against).resolve() == Path(args.out).resolve():
        raise ConfigError(f"--against {args.against} is --out itself: the setting would be compared "
                          "with itself; give the reference runs their own directory")
    default = TrainConfig(epochs=args.epochs, device=args.device)
    study = {k: v for k, v in (("lr", args.lr), ("weight_decay", args.weight_decay),
                               ("lr_schedule", args.lr_schedule), ("ema_decay", args.ema_decay),
                               ("val_fraction", args.val_fraction)) if v is not None}
    kw = dict(folds=tuple(args.folds), seeds=tuple(args.seeds), data_dir=args.data_dir,
              jobs=args.jobs)
    results = cross_validate(args.dataset, args.out,
                             config=dataclasses.replace(default, **study), **kw)
    # the file the fold runs read, as they recorded it (no second load of the split)
    cfg = ck.load_json(Path(results[0].run) / ck.CONFIG)
    info = mds.info_for_run(cfg)
    record = {"dataset": info.name, "data_file": cfg["data"]["file"],
              "data_sha256": cfg["data"]["sha256"], "unit": info.error_unit, "setting": study,
              "results": results_to_dict(results)}
    if args.against:
        # the reference: finished runs are re-used; missing ones are trained with the defaults
        reference = cross_validate(args.dataset, args.against, config=default, **kw)
        ratios = paired_ratios(results, reference)
        record |= {"against": args.against, "reference": results_to_dict(reference),
                   "paired_ratios": ratios}
        changed = ", ".join(f"{k} {v}" for k, v in study.items()) or "the defaults"
        print(format_results(info.name, info.error_unit, reference,
                             label=f"reference: {args.against} (the defaults)") + "\n")
        print(format_results(info.name, info.error_unit, results, ratios, args.against,
                             label=f"setting: {args.out} ({changed})"))
    else:
        print(format_results(info.name, info.error_unit, results, label=f"setting: {args.out}"))
    ck.save_json(Path(args.out) / "crossval.json", record)
    print(f"saved {Path(args.out) / 'crossval.json'}")


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="moveint", description=DESCRIPTION)
    sub = p.add_subparsers(dest="command", required=True)
    data_dir = argparse.ArgumentParser(add_help=False)
    data_dir.add_argument("--data-dir", default=None,
                          help="directory holding the upstream files (else $MOVEINT_DATA_DIR, "
                               "else the user cache)")

    data = sub.add_parser("data", help="list, inspect and download datasets")
    dsub = data.add_subparsers(dest="data_command", required=True)
    dsub.add_parser("list", parents=[data_dir], help="datasets and whether they are present"
                    ).set_defaults(func=_data_list)
    info = dsub.add_parser("info", parents=[data_dir], help="splits, counts, rate, layout")
    info.add_argument("name", help=DATASET_HELP)
    info.set_defaults(func=_data_info)
    dl = dsub.add_parser("download", parents=[data_dir], help="fetch an upstream file")
    dl.add_argument("name")
    dl.add_argument("--url", default=None, help="override the upstream URL (mirror)")
    dl.add_argument("--force", action="store_true", help="download even if present")
    dl.set_defaults(func=_data_download)
    fc = dsub.add_parser("from-csv", help="own demonstrations: a folder of CSV files -> a "
                         "demonstrations .npz for --dataset",
                         description="DIR/train/<action>/*.csv and DIR/test/<action>/*.csv (or "
                         "DIR/<action>/*.csv with --test-fraction), one file per demonstration, "
                         "a header row, one row per frame. A human joint J is the columns J_x, "
                         "J_y, J_z (also J.x, 'J x'); a robot joint is one column (angles) or "
                         "three (--robot-kind cartesian). Other columns are ignored.")
    fc.add_argument("directory")
    fc.add_argument("--out", required=True, help="the .npz file to write")
    fc.add_argument("--name", required=True, help="the dataset's name in tables and runs")
    fc.add_argument("--human-joints", nargs="+", required=True, metavar="J",
                    help="tracked human joints, in order (e.g. shoulder elbow wrist)")
    fc.add_argument("--robot-joints", nargs="+", required=True, metavar="J",
                    help="robot joint columns (angles) or points (cartesian), in order")
    fc.add_argument("--rate", type=float, required=True, help="frames per second of the files")
    fc.add_argument("--robot-kind", choices=["joints", "cartesian"], default="joints")
    fc.add_argument("--test-fraction", type=float, default=None,
                    help="without train/ and test/ folders: the last share of each action's "
                         "files (name order) that becomes the test split")
    fc.add_argument("--actions", nargs="+", default=None,
                    help="action order (ids 0, 1, ...); default: the folder names sorted")
    fc.add_argument("--human-units", default=None, help="default m")
    fc.add_argument("--robot-units", default=None,
                    help="default rad (joints) or m (cartesian); deg, cm and mm are converted")
    fc.add_argument("--window", type=int, default=None, help="frames per window (default 5)")
    fc.add_argument("--data-dir", default=None, help=argparse.SUPPRESS)
    fc.set_defaults(func=_data_from_csv)

    tr = sub.add_parser("train", parents=[data_dir], help="train MoVEInt on a dataset",
                        description="Train MoVEInt on a dataset. The baselines (MILD, Bütepage "
                        "et al., HMM-GMR) are trained by `moveint compare --methods NAME ...`.")
    tr.add_argument("--dataset", help=DATASET_HELP)
    tr.add_argument("--out", help="new run directory")
    tr.add_argument("--resume", metavar="RUN_DIR", help="continue a stopped run")
    tr.add_argument("--epochs", type=int, default=None, help="default 400 (PROTOCOL.md §5)")
    tr.add_argument("--seed", type=int, default=None, help="default 0")
    tr.add_argument("--lr", type=float, default=None, help="default 5e-4")
    tr.add_argument("--patience", type=int, default=None,
                    help="early stopping: epochs without validation improvement")
    tr.add_argument("--device", default=None, help="default cpu; cuda where a GPU exists")
    tr.add_argument("--refit", action="store_true", default=None,
                    help="after selecting the epoch count on the validation split, retrain on all "
                         "training trajectories for that many epochs (twice the time)")
    tr.add_argument("--val-fraction", type=float, default=None,
                    help="share of each action's training trajectories held out for model "
                         "selection (default 0.15; 0 with --recipe original); 0 trains on all of "
                         "them and keeps the last epoch, as the original code did")
    tr.add_argument("--recipe", choices=RECIPES, default=None, help=RECIPE_HELP)
    tr.add_argument("--init-from", metavar="RUN_DIR", default=None,
                    help="start from another run's weights where names and shapes match (e.g. a "
                         "nuisi-hhi run for nuisi-pepper: the human MDN and inner robot layers)")
    tr.add_argument("--no-eval", action="store_true", help="skip the test evaluation at the end")
    tr.set_defaults(func=_train)

    ev = sub.add_parser("evaluate", parents=[data_dir], help="Table II measure of run(s)")
    ev.add_argument("run_dirs", nargs="+")
    ev.add_argument("--split", default="test", choices=["train", "test"])
    ev.add_argument("--dataset", default=None,
                    help="read the test split from here (a registered name, or the moved "
                         ".npz of own demonstrations); must be the run's dataset")
    ev.set_defaults(func=_evaluate)

    rp = sub.add_parser("reproduce", parents=[data_dir],
                        help="train + evaluate seeds, summarise beside the paper")
    rp.add_argument("--dataset", default="synthetic", help=DATASET_HELP)
    rp.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    rp.add_argument("--epochs", type=int, default=None,
                    help="default 400 (paper); 100 for synthetic")
    rp.add_argument("--out", default="runs", help="root of the run directories")
    rp.add_argument("--jobs", type=int, default=min(2, os.cpu_count() or 1),
                    help="seeds trained in parallel (one CPU thread each)")
    rp.add_argument("--device", default="cpu")
    rp.add_argument("--refit", action="store_true",
                    help="refit each seed on all training trajectories (see `train --refit`)")
    rp.add_argument("--recipe", choices=RECIPES, default="paper", help=RECIPE_HELP)
    rp.set_defaults(func=_reproduce)

    from moveint.evaluation.paper import DEFAULT_METHODS

    cp = sub.add_parser("compare", parents=[data_dir],
                        help="Table II rows of every method for one dataset")
    cp.add_argument("--dataset", required=True, help=DATASET_HELP)
    cp.add_argument("--methods", nargs="+", default=list(DEFAULT_METHODS),
                    help=f"any of {', '.join(DEFAULT_METHODS)} (default: all)")
    cp.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    cp.add_argument("--epochs", type=int, default=400)
    cp.add_argument("--out", default="runs", help="root of the run directories")
    cp.add_argument("--jobs", type=int, default=min(2, os.cpu_count() or 1))
    cp.set_defaults(func=_compare)

    cv = sub.add_parser("cross-validate", parents=[data_dir],
                        help="judge a training setting on held-out training trajectories")
    cv.add_argument("--dataset", required=True, help=DATASET_HELP)
    cv.add_argument("--out", required=True, help="root of this setting's fold runs")
    cv.add_argument("--against", metavar="ROOT", default=None,
                    help="root of the reference setting's fold runs (missing ones are trained "
                         "with the defaults); prints the paired ratios")
    cv.add_argument("--folds", type=int, nargs="+", default=[1, 2, 3])
    cv.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    cv.add_argument("--epochs", type=int, default=400)
    cv.add_argument("--lr", type=float, default=None)
    cv.add_argument("--weight-decay", type=float, default=None)
    cv.add_argument("--lr-schedule", choices=["constant", "cosine"], default=None)
    cv.add_argument("--ema-decay", type=float, default=None)
    cv.add_argument("--val-fraction", type=float, default=None,
                    help="inner validation share (per action) for model selection")
    cv.add_argument("--jobs", type=int, default=min(2, os.cpu_count() or 1))
    cv.add_argument("--device", default="cpu")
    cv.set_defaults(func=_cross_validate)

    from moveint.runtime.commands import add_commands as runtime_commands

    runtime_commands(sub, data_dir)

    from moveint.viz.commands import add_commands as viz_commands

    viz_commands(sub, data_dir)
    return p


def _format_warning(message, category, filename, lineno, line=None) -> str:  # noqa: ANN001
    """moveint's own warnings read like its errors on the command line (no source line)."""
    if issubclass(category, MoveintWarning):
        return f"moveint: warning: {message}\n"
    return _default_format(message, category, filename, lineno, line)


_default_format = warnings.formatwarning


def main(argv: list[str] | None = None) -> int:
    warnings.formatwarning = _format_warning
    args = build_parser().parse_args(argv)
    try:
        args.func(args)
    except MoveintError as exc:
        print(f"moveint: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        run = getattr(args, "resume", None) or getattr(args, "out", None)
        if args.func is _train and run:
            print(f"moveint: interrupted; resume with `moveint train --resume {run}`", file=sys.stderr)
        elif args.func in (_compare, _reproduce, _cross_validate):
            print("moveint: interrupted; run the same command again to continue: finished runs "
                  "are re-used and a stopped one continues from its last saved epoch",
                  file=sys.stderr)
        else:
            print("moveint: interrupted; a training run resumes with `moveint train --resume "
                  "RUN_DIR`", file=sys.stderr)
        return 130
    except BrokenPipeError:  # output piped into e.g. `head`, which closed early: not an error
        sys.stdout = None  # no flush at exit into the closed pipe
        return 0
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
