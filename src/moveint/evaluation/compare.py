"""Table II for one dataset: every method's mean ± std across seeds per action, beside the paper.

All methods share the data pipeline and the PROTOCOL.md §3 measure; each seed's per-action
mean enters the mean ± std (no per-action best-seed picking).
"""

from __future__ import annotations

import csv
import json
import os
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path

from moveint.datasets import load, name_of
from moveint.errors import CheckpointError, ConfigError, MoveintError
from moveint.evaluation.columns import label_width, left, right
from moveint.evaluation.paper import DEFAULT_METHODS, PAPER_NAMES, paper_value
from moveint.evaluation.reproduce import SeedSummary, check_reusable, reproduce, run_dir_for
from moveint.training import checkpoint as ck
from moveint.training.methods import check_plan, method_names

# What each method is given, with the defaults `compare` trains (as published for the
# baselines; BASELINES.md): a fair reading of the table needs these next to the numbers.
PROTOCOL = {
    "moveint": "trained on the training split minus round(15 %) of each action's trajectories "
               "(at least one where an action has 3 or more) held out for validation, the "
               "checkpoint picked on it; at test time sees the human windows only",
    "mild": "trained on every training trajectory, last epoch; at test time uses the true "
            "action label to pick its HMM (as published)",
    "buetepage": "trained on every training trajectory, last epoch; at test time uses the true "
                 "action one-hot and the ground-truth first robot frame (as published)",
    "hmm-gmr": "(states, shrinkage) picked on the same validation split, then refit on every "
               "training trajectory; EM runs to convergence (--epochs does not apply); at test "
               "time sees the human windows only",
}


@dataclass
class Comparison:
    dataset: str
    unit: str
    seeds: list[int]
    rows: dict[str, list[SeedSummary]]  # method -> per action
    notes: dict[str, str]  # method -> deviations from the published setup
    paper_note: str = ""  # why the paper's values are not shown ("" when they are)
    epochs: int | None = None

    def protocol(self) -> dict[str, str]:
        """What each compared method was given (training data, selection, test-time inputs)."""
        return {m: PROTOCOL[m] for m in self.rows if m in PROTOCOL}

    def to_dict(self) -> dict:
        return {"dataset": self.dataset, "unit": self.unit, "seeds": self.seeds,
                "epochs": self.epochs, "protocol": self.protocol(),
                "notes": self.notes, "paper_note": self.paper_note,
                # one seed has no std across seeds: null, as the tables' "n/a"
                "methods": {m: [asdict(r) | {"std": r.seed_std} for r in rows]
                            for m, rows in self.rows.items()}}


def compare(dataset: str, methods: list[str] | None = None, seeds: list[int] | None = None,
            root: str | os.PathLike = "runs", epochs: int = 400,
            data_dir: str | os.PathLike | None = None, jobs: int = 1,
            log: Callable[[str], None] = print) -> Comparison:
    """Train what is missing (re-using finished runs), evaluate every seed, summarise.

    A method that cannot run on this dataset (its wiring or the data's demands, a
    ``ConfigError`` / ``DataError``) is left out of the table with its reason as a note; the
    other methods are still compared. Any ``CheckpointError`` (an existing run made with other
    settings, a damaged or changed run it depends on) stops the whole comparison instead: a table
    of the remaining methods would replace the saved one. Runs with another seed or epoch count
    are found before anything trains; other settings when their method's turn comes.
    """
    methods = list(methods or DEFAULT_METHODS)
    unknown = [m for m in methods if m not in method_names()]
    if unknown:  # before any training: a typo must not cost a run or overwrite a table
        raise ConfigError(f"unknown method(s) {unknown}; choose from {', '.join(method_names())}")
    seeds, epochs = check_plan(seeds if seeds is not None else [0, 1, 2], epochs)
    info = load(dataset, "train", data_dir).info  # a missing or bad file: said once, not per method
    for m in methods:  # every method's existing runs first: a stale one must not cost a training
        for s in seeds:
            run = run_dir_for(Path(root), dataset, s, m)
            if (run / ck.CONFIG).exists():
                check_reusable(run, s, epochs, {}, m)
    rows, notes, paper_omitted = {}, {}, ""
    first_error: MoveintError | None = None
    for m in methods:
        log(f"[{m}]")
        try:
            results, summary = reproduce(dataset, seeds, root, epochs, data_dir, jobs, method=m,
                                         log=log)
        except CheckpointError:
            raise
        except MoveintError as exc:
            log(f"[{m}] not compared: {exc}")
            notes[m], first_error = f"not compared: {exc}", first_error or exc
            continue
        rows[m] = summary
        paper_omitted = paper_omitted or results[0].paper_note()
        dev = {r.deviation for r in results if getattr(r, "deviation", "")}
        dev |= {r.unseen_note().removeprefix("note: ") for r in results if r.unseen}
        configs = {r.run: ck.load_json(Path(r.run) / ck.CONFIG) for r in results}  # read once
        dev |= _other_data_notes(configs, info.name)
        if m == "moveint":
            dev |= _selection_notes(configs)
        if dev:
            notes[m] = "; ".join(sorted(dev))
    if not rows:
        raise first_error
    return Comparison(info.name, info.error_unit, seeds, rows, notes, paper_omitted, epochs)


def _other_data_notes(configs: dict[str, dict], dataset: str) -> set[str]:
    """The data a method's human side was trained on when it is not ``dataset``'s (MILD's and
    Bütepage's HHI stage for an HRI dataset, as published): a fair reading must know it.
    ``configs``: run directory -> its config.json."""
    out = set()
    for cfg in configs.values():
        source = ((cfg.get("human_model") or {}).get("dataset")
                  or (cfg.get("human_side") or {}).get("dataset"))
        if source and name_of(source) != dataset:
            out.add(f"its human side (HHI stage) was trained on '{source}' training "
                    "trajectories, as published; the other methods are given this dataset's "
                    "alone")
    return out


def _selection_notes(configs: dict[str, dict]) -> set[str]:
    """Where PROTOCOL's "the checkpoint picked on it" does not hold: runs whose validation
    split came out empty (own data with < 3 demonstrations of every action)."""
    empty = [Path(run).name for run, cfg in configs.items()  # a refit run selects on "select"
             if "refit" not in cfg and not (cfg.get("splits") or {}).get("val", [None])]
    return ({f"{', '.join(empty)}: the validation split was empty, so the last epoch was kept "
             "(no model selection)"} if empty else set())


def _epochs(c: Comparison) -> str:
    return f"{c.epochs} epochs; " if c.epochs is not None else ""


def _paper_value(c: Comparison, action: str, method: str) -> tuple[float, float] | None:
    return None if c.paper_note else paper_value(c.dataset, action, method)


def _paper(c: Comparison, action: str, method: str) -> str:
    p = _paper_value(c, action, method)
    return f"{p[0]:.3f} ± {p[1]:.3f}" if p else "-"


def format_text(c: Comparison) -> str:
    actions = [r.action for r in next(iter(c.rows.values()))]
    shown = any(_paper_value(c, a, m) for a in actions for m in c.rows)  # else: no [-] column
    lines = [f"Table II, {c.dataset}; unit {c.unit}; test split; {_epochs(c)}mean ± std across "
             f"seeds {' '.join(map(str, c.seeds))} of the per-seed means"
             + ("; [paper: mean ± std over windows]" if shown else "")]
    n = label_width(actions)
    head = left("action", n) + "".join(right(PAPER_NAMES.get(m, m), 34) for m in c.rows)
    lines.append(head)
    for i, a in enumerate(actions):
        cells = "".join(f"{rows[i].cell() + (' [' + _paper(c, a, m) + ']' if shown else ''):>34}"
                        for m, rows in c.rows.items())
        lines.append(left(a, n) + cells)
    for m, n in c.protocol().items():
        lines.append(f"given ({m}): {n}")
    for m, n in c.notes.items():
        lines.append(f"note ({m}): {n}")
    if c.paper_note:
        lines.append(c.paper_note)
    return "\n".join(lines)


_TEX = {"\\": r"\textbackslash{}", "&": r"\&", "%": r"\%", "$": r"\$", "#": r"\#",
        "_": r"\_", "{": r"\{", "}": r"\}", "~": r"\textasciitilde{}", "^": r"\textasciicircum{}"}


def _tex(text: str) -> str:
    """``text`` as LaTeX prints it (own action / dataset names may hold & % _ $ ...)."""
    return "".join(_TEX.get(ch, ch) for ch in text)


def _md(text: str) -> str:
    """``text`` inside a Markdown table cell."""
    return text.replace("\\", "\\\\").replace("|", "\\|")


def format_markdown(c: Comparison) -> str:
    actions = [r.action for r in next(iter(c.rows.values()))]
    ms = list(c.rows)
    out = [f"**{_md(c.dataset)}**, unit {c.unit}, {_epochs(c)}seeds {', '.join(map(str, c.seeds))}: "
           "mean ± std across seeds (paper: mean ± std over windows)", "",
           "| action | " + " | ".join(PAPER_NAMES.get(m, m) for m in ms) + " |",
           "|---|" + "---|" * len(ms)]
    for i, a in enumerate(actions):
        out.append(f"| {_md(a)} | " + " | ".join(f"{c.rows[m][i].cell()} ({_paper(c, a, m)})"
                                            for m in ms) + " |")
    out += ([""] + [f"- {m} was given: {n}" for m, n in c.protocol().items()]
            + [f"- {m}: {n}" for m, n in c.notes.items()]
            + ([f"- {c.paper_note}"] if c.paper_note else []))
    return "\n".join(out) + "\n"


def format_latex(c: Comparison) -> str:
    """The paper's Table II layout: one row per action, one column per method, best in bold."""
    actions = [r.action for r in next(iter(c.rows.values()))]
    ms = list(c.rows)
    lines = [f"% {c.dataset}, {_epochs(c)}seeds {' '.join(map(str, c.seeds))}: mean $\\pm$ std "
             "across seeds of the per-seed means (the paper's $\\pm$ is the std over windows)",
             *(f"% {m} was given: {n}" for m, n in c.protocol().items()),
             *(f"% {m}: {n}" for m, n in c.notes.items()),
             r"\begin{tabular}{|c|c|" + "c|" * len(ms) + "}", r"\hline",
             "Dataset & Action & " + " & ".join(PAPER_NAMES.get(m, m).replace("ü", r"\"u")
                                                for m in ms) + r" \\ \hline"]
    for i, a in enumerate(actions):
        best = min(ms, key=lambda m: c.rows[m][i].mean)
        cells = []
        for m in ms:
            txt = c.rows[m][i].cell().replace("±", "$\\pm$")
            cells.append(rf"\textbf{{{txt}}}" if m == best else txt)
        unit = _tex(_row_unit(c.unit))  # own units hold ^ ( ) ...: escaped, so the table compiles
        first = rf"\multirow{{{len(actions)}}}{{*}}{{{_tex(c.dataset)} ({unit})}}" if i == 0 else ""
        end = r" \\ \hline" if i == len(actions) - 1 else rf" \\ \cline{{2-{len(ms) + 2}}}"
        lines.append(f"{first} & {_tex(a)} & " + " & ".join(cells) + end)
    lines.append(r"\end{tabular}")
    return "\n".join(lines) + "\n"


def _row_unit(unit: str) -> str:
    """The label of the dataset's rows: the paper's "cm" / "rad" for its units, else ours."""
    return {"rad^2": "rad", "x100 (paper's 'cm')": "cm"}.get(unit, unit)


def dropped_methods(c: Comparison, stem: str | os.PathLike) -> list[str]:
    """Methods of the table already at ``stem`` that ``c`` leaves out: saving replaces them."""
    try:
        old = json.loads(Path(stem).with_suffix(".json").read_text()).get("methods", {})
    except (OSError, ValueError, AttributeError):  # none yet, or not a table of ours
        return []
    return [m for m in old if m not in c.rows]


def save(c: Comparison, stem: str | os.PathLike) -> list[Path]:
    """Write ``stem``.json / .csv / .md / .tex; returns the paths."""
    stem = Path(stem)
    stem.parent.mkdir(parents=True, exist_ok=True)
    paths = [stem.with_suffix(s) for s in (".json", ".csv", ".md", ".tex")]
    paths[0].write_text(json.dumps(c.to_dict(), indent=2) + "\n")
    with open(paths[1], "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["dataset", "method", "action", "mean", "std", "per_seed", "paper_mean",
                    "paper_std", "unit"])
        for m, rows in c.rows.items():
            for r in rows:
                p = _paper_value(c, r.action, m) or (None, None)
                std = "" if r.seed_std is None else f"{r.seed_std:.6g}"  # one seed: none
                w.writerow([c.dataset, m, r.action, f"{r.mean:.6g}", std,
                            " ".join(f"{v:.6g}" for v in r.per_seed), p[0], p[1], c.unit])
    paths[2].write_text(format_markdown(c))
    paths[3].write_text(format_latex(c))
    return paths
