"""CLI subcommands of the runtime: ``play``, ``import-checkpoint``, ``export``.

Wired into ``moveint.cli.build_parser`` with ``add_commands(sub, data_dir)``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from moveint.errors import CheckpointError, ConfigError
from moveint.runtime.conventions import LIMITS_FILE


def _play(args: argparse.Namespace) -> None:
    from moveint.runtime.play import play

    report = play(args.run_dir, args.dataset, args.trajectory, args.split, args.data_dir,
                  args.backend, args.feed)
    print(report.format())
    _warn_unfinished(args.run_dir)


def _warn_unfinished(run_dir: str) -> None:
    from moveint.training.checkpoint import unfinished_note

    if (note := unfinished_note(run_dir)) is not None:
        print(note, file=sys.stderr)


def _import(args: argparse.Namespace) -> None:
    from moveint.runtime.original import import_checkpoint
    from moveint.training import checkpoint as ck

    run = import_checkpoint(args.checkpoint, args.dataset, args.out, force=args.force,
                            data_dir=args.data_dir)
    cfg = ck.load_json(run / ck.CONFIG)
    m = cfg["model"]
    print(f"imported {args.checkpoint} -> {run} ({cfg['dataset']}: {m['input_dim']} -> "
          f"{m['target_dim']}, hidden {m['hidden']}, latent {m['latent_dim']}, "
          f"{m['num_components']} components, activation {m['activation']}, epoch "
          f"{cfg['imported']['epoch']})")
    print("convention check: training position stats stored" if "observation_stats" in cfg else
          "convention check: off for this run (the dataset's training file was not read: not "
          "found, or refused as said above; pass --data-dir to store its position stats)")
    print(f"next: moveint evaluate {run}  |  moveint play {run} --trajectory 0")


def _export(args: argparse.Namespace) -> None:
    from moveint.runtime.export import export_onnx

    if args.format != "onnx":
        raise CheckpointError(f"unknown export format '{args.format}' (supported: onnx)")
    import importlib.util

    path = export_onnx(args.run_dir, args.out, check=not args.no_check,
                       limits=_limits_arg(args.limits))
    checked = ("; onnxruntime matches PyTorch" if importlib.util.find_spec("onnxruntime")
               else "; not checked: onnxruntime is not installed")
    print(f"wrote {path}: one reactive step (inputs window, h; outputs command, robot, alpha, "
          f"components, h_new){'' if args.no_check else checked}")
    print("  command = the first predicted frame clamped to the joint limits (if the dataset has "
          "them); smoothing, max_delta and gap filling are the caller's (docs/runtime.md)")
    if args.limits != "default":
        print(f"  these limits are stored with the run ({Path(args.run_dir) / LIMITS_FILE}): every "
              "backend of ReactivePolicy.from_run clamps to them")
    print(f"use it: ReactivePolicy.from_run({str(args.run_dir)!r}, backend='onnx'"
          f"{'' if args.out is None else f', onnx_path={str(path)!r}'})")
    _warn_unfinished(args.run_dir)


def _limits_arg(text: str) -> object:
    """``--limits``: "default", "none", or a JSON object {joint: [lo, hi]} (null: unbounded)."""
    if text in ("default", "none"):
        return None if text == "none" else "default"
    import json

    try:
        value = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ConfigError(f"--limits {text!r}: not JSON ({exc}); give 'default', 'none' or e.g. "
                          "'{\"robot.joint_1\": [-2.94, 2.94]}' (radians; names from the run's robot "
                          "layout, which `moveint data info DATASET` lists)") from exc
    if not isinstance(value, dict) or not all(
            isinstance(v, list) and len(v) == 2 for v in value.values()):
        raise ConfigError(f"--limits {text!r}: expected an object {{joint: [lo, hi]}}")
    return {k: tuple(v) for k, v in value.items()}  # numbers and null checked by parse_limits


def add_commands(sub: argparse._SubParsersAction, data_dir_parent: argparse.ArgumentParser
                 ) -> None:
    """Add ``play``, ``import-checkpoint`` and ``export`` to the ``moveint`` subparsers."""
    from moveint.runtime.policy import BACKENDS

    pl = sub.add_parser("play", parents=[data_dir_parent],
                        help="stream a recorded trajectory through the reactive policy")
    pl.add_argument("run_dir")
    pl.add_argument("--dataset", default=None, help="default: the run's dataset")
    pl.add_argument("--trajectory", type=int, default=0, help="index within the split")
    pl.add_argument("--split", default="test", choices=["train", "test"])
    pl.add_argument("--backend", default="auto", choices=list(BACKENDS))
    pl.add_argument("--feed", default="auto", choices=["auto", "model", "source"],
                    help="stream the preprocessed frames ('model' rate) or the upstream "
                         "recording ('source', e.g. 100 Hz, resampled online); auto: source "
                         "when the rates differ")
    pl.set_defaults(func=_play)

    im = sub.add_parser("import-checkpoint", parents=[data_dir_parent],
                        help="convert a checkpoint of the original MoVEInt code to a run dir")
    im.add_argument("checkpoint", metavar="ORIGINAL.pth")
    im.add_argument("--dataset", default=None,
                    help="dataset it was trained on (default: from the checkpoint's args)")
    im.add_argument("--out", required=True, help="new run directory")
    im.add_argument("--force", action="store_true", help="overwrite an existing run directory")
    im.set_defaults(func=_import)

    ex = sub.add_parser("export", help="export one reactive step (ONNX) for onnxruntime")
    ex.add_argument("run_dir")
    ex.add_argument("--format", default="onnx", choices=["onnx"])
    ex.add_argument("--out", default=None, help="default: RUN_DIR/model.onnx")
    ex.add_argument("--no-check", action="store_true",
                    help="skip the onnxruntime-vs-PyTorch check after writing")
    ex.add_argument("--limits", default="default",
                    help="joint limits the graph clamps `command` to: 'default' (the run's stored "
                         "limits, else Pepper's table for Pepper datasets, none otherwise), "
                         "'none', or JSON '{\"NAME\": [lo, hi], ...}' with NAME from the run's "
                         "robot layout (e.g. RElbowRoll for Pepper, robot.joint_1 for own "
                         "demonstrations; `moveint data info DATASET` lists them). Given "
                         "limits are also stored with the run (RUN_DIR/limits.json), for every "
                         "backend of ReactivePolicy.from_run")
    ex.set_defaults(func=_export)
