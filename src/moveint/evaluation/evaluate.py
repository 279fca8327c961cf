"""Evaluate a run directory on a split with the Table II measure; save JSON and CSV."""

from __future__ import annotations

import csv
import dataclasses
import os
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from moveint.datasets import InteractionDataset, load_for_run
from moveint.errors import CheckpointError, MoveintWarning
from moveint.evaluation.columns import label_width, left, num
from moveint.evaluation.measure import ActionScore, pool_by_action, trajectory_errors
from moveint.evaluation.paper import paper_note, paper_value, published_sha256
from moveint.training import checkpoint as ck
from moveint.training.methods import load_predictor, predict_dataset
from moveint.training.moveint_method import load_model  # noqa: F401  (re-exported)


@dataclass
class EvalResult:
    run: str
    dataset: str
    split: str
    unit: str
    scores: list[ActionScore]
    method: str = "moveint"
    deviation: str = ""  # how the run departs from the published setup (config.json)
    data_file: str | None = None  # the file evaluated on, as read (None: not known)
    data_sha256: str | None = None  # its sha256, as read
    unseen: list[str] = dataclasses.field(default_factory=list)  # no training trajectory

    def paper_note(self) -> str:
        """Why the paper's values do not compare with this result ("" when they do)."""
        return paper_note(self.dataset, self.split, {s.action: s.trajectories for s in self.scores},
                          self.data_sha256)

    def unseen_note(self) -> str:
        """Says which scored actions the run had no training trajectory of ("" when none)."""
        return (f"note: the run had no training trajectory of {self.unseen}: those rows score "
                "actions the model never saw") if self.unseen else ""

    def to_dict(self) -> dict:
        # "data" was added later: readers of older eval_*.json files find no such key
        return {"run": self.run, "method": self.method, "dataset": self.dataset,
                "split": self.split, "unit": self.unit, "deviation": self.deviation,
                "actions": [dataclasses.asdict(s) for s in self.scores],
                "unseen_actions": self.unseen,
                "data": {"file": self.data_file, "sha256": self.data_sha256,
                         "published_sha256": published_sha256(self.dataset)}}


def score(ds: InteractionDataset, predictions: list[np.ndarray]) -> list[ActionScore]:
    """Table II measure per action from per-trajectory predicted target windows."""
    info = ds.info
    errors = trajectory_errors(predictions, [ds.samples(i)[1] for i in range(len(ds))], info)
    return pool_by_action(errors, ds.actions, info.action_names, info.error_scale)


def evaluate(run_dir: str | os.PathLike, split: str = "test",
             data_dir: str | os.PathLike | None = None, dataset: str | None = None,
             save: bool = True) -> EvalResult:
    """Table II measure of a run on ``split``; writes ``eval_<split>.json`` / ``.csv`` in the run."""
    run = Path(run_dir)
    predictor = load_predictor(run)
    cfg = predictor.config
    ds = load_for_run(cfg, split, data_dir, dataset, run)
    check_fits(run, cfg, ds)
    preds = [p["robot"] for p in predict_dataset(predictor, ds)]
    result = result_for(run, cfg, ds, preds, data_dir, dataset)
    if save:
        save_result(result, run / f"eval_{split}")
    return result


def check_fits(run: Path, cfg: dict, ds: InteractionDataset) -> None:
    """Refuse a run whose model sizes do not fit ``ds`` (before anything is predicted)."""
    dims = cfg.get("dims") or [cfg["model"]["input_dim"], cfg["model"]["target_dim"]]
    if tuple(dims) != (ds.info.input_dim, ds.info.target_dim):
        raise CheckpointError(f"{run}: model {dims[0]}->{dims[1]} does not fit '{ds.name}' "
                              f"({ds.info.input_dim}->{ds.info.target_dim})")


def result_for(run: Path, cfg: dict, ds: InteractionDataset, predictions: list[np.ndarray],
               data_dir: str | os.PathLike | None = None, dataset: str | None = None,
               train: Callable[[], InteractionDataset] | None = None) -> EvalResult:
    """The ``EvalResult`` of a run's predicted target windows on ``ds`` (one per trajectory):
    Table II scores, the data read, and the scored actions the run never trained on.
    ``train``: gives the run's training split (a caller's cache), else it is loaded."""
    scores = score(ds, predictions)
    return EvalResult(str(run), ds.name, ds.split, ds.info.error_unit, scores,
                      cfg.get("method", "moveint"), cfg.get("deviation", ""),
                      data_file=ds.info.file, data_sha256=ds.info.sha256,
                      unseen=_unseen(cfg, ds, [s.action for s in scores], data_dir, dataset, run,
                                     train))


def _unseen(cfg: dict, ds: InteractionDataset, scored: list[str], data_dir: str | os.PathLike | None,
            dataset: str | None, run: Path,
            given: Callable[[], InteractionDataset] | None = None) -> list[str]:
    """Scored actions the run had no training trajectory of (a score of an unseen action)."""
    if ds.split == "train":
        return []
    fit = (cfg.get("splits") or {}).get("fit")
    with warnings.catch_warnings():  # the same file: its warnings were given for the split
        warnings.simplefilter("ignore", MoveintWarning)
        train = given() if given is not None else load_for_run(cfg, "train", data_dir, dataset,
                                                                run)
    fitted = None if fit is None else set(fit)
    seen = {t.action for t in train if fitted is None or t.index in fitted}
    return [a for a in scored if ds.info.action_names.index(a) not in seen]


def _paper(result: EvalResult, action: str) -> tuple[float, float] | None:
    """The paper's (mean, std) to show beside ``result``: None unless the split is comparable."""
    return None if result.paper_note() else paper_value(result.dataset, action, result.method)


def save_result(result: EvalResult, stem: Path) -> None:
    ck.save_json(stem.with_suffix(".json"), result.to_dict())
    with open(stem.with_suffix(".csv"), "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["dataset", "split", "action", "mean", "std", "windows", "trajectories",
                    "paper_mean", "paper_std", "unit"])
        for s in result.scores:
            p = _paper(result, s.action) or (None, None)
            w.writerow([result.dataset, result.split, s.action, f"{s.mean:.6g}", f"{s.std:.6g}",
                        s.windows, s.trajectories, p[0], p[1], result.unit])


def format_table(result: EvalResult) -> str:
    # The unit is not put in parentheses: it may hold its own, e.g. "x100 (paper's 'cm')".
    note = result.paper_note()
    lines = [f"{result.dataset} [{result.split}] {result.method}: Table II measure; unit "
             f"{result.unit}"]
    # no paper columns where they would put non-comparable numbers side by side (note), or where
    # the paper has no value at all (own data, synthetic: a column of dashes says nothing)
    n = label_width(s.action for s in result.scores)
    if note or not any(paper_value(result.dataset, s.action, result.method) for s in result.scores):
        lines.append(f"{left('action', n)}{'ours mean ± std':>22}{'windows':>9}")
        lines += [f"{left(s.action, n)}{num(s.mean):>12} ± {num(s.std, s.mean):<7}{s.windows:>9}"
                  for s in result.scores]
        if note:
            lines.append(note)
    else:
        lines.append(f"{left('action', n)}{'ours mean ± std':>22}{'paper':>20}{'ratio':>8}{'windows':>9}")
        for s in result.scores:
            p = paper_value(result.dataset, s.action, result.method)
            paper = f"{p[0]:.3f} ± {p[1]:.3f}" if p else "-"
            ratio = f"{s.mean / p[0]:.2f}" if p else "-"
            lines.append(f"{left(s.action, n)}{num(s.mean):>12} ± {num(s.std, s.mean):<7}{paper:>20}"
                         f"{ratio:>8}{s.windows:>9}")
    if result.unseen:
        lines.append(result.unseen_note())
    if result.deviation:
        lines.append(f"deviation from the published setup: {result.deviation}")
    return "\n".join(lines)
