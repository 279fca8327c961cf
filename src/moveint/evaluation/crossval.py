"""Compare MoVEInt training settings without touching the test split: nested cross-validation.

Each fold holds out a stratified share of the *training* trajectories (``split_validation``
with seed ``100 + fold``, so folds differ from the default validation split). The folds are
independent random hold-outs (repeated hold-out, not a partition): two folds may share held-out
trajectories. MoVEInt settings only; the baselines have no such tool yet. The setting under
study is then trained on the remaining trajectories exactly as ``train`` does — including its own
inner validation split and model selection — and scored on the held-out fold with the Table II
measure. Paired comparisons (same fold, same seed) of two settings show whether a lever helps
before anyone looks at test numbers. docs/reproduction.md lists what it measured.
"""

from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from moveint.datasets import InteractionDataset, hold_out_rule, load, split_validation, uncovered_actions
from moveint.errors import ConfigError
from moveint.evaluation.columns import label_width, right
from moveint.evaluation.evaluate import score
from moveint.evaluation.measure import ActionScore
from moveint.models.moveint import MoVEIntConfig
from moveint.training.methods import check_plan, load_predictor, predict_dataset
from moveint.training.parallel import run_calls
from moveint.training.trainer import TrainConfig, train


@dataclass
class FoldResult:
    fold: int
    seed: int
    run: str
    scores: list[ActionScore]  # on the held-out training trajectories of this fold

    @property
    def mean(self) -> float:
        """Mean over actions of the per-action means (what model selection uses)."""
        return float(np.mean([s.mean for s in self.scores]))


def held_out_fold(ds: InteractionDataset, fold: int, fraction: float = 0.25
                  ) -> tuple[InteractionDataset, InteractionDataset]:
    """(inner, held) for ``fold`` of the training split; both keep split name ``train``."""
    inner, held = split_validation(ds, fraction, 100 + fold)
    return (inner.subset(range(len(inner)), "train"), held.subset(range(len(held)), "train"))


def _fit_fold(inner: InteractionDataset, run: Path, model: MoVEIntConfig | None,
              config: TrainConfig, progress: bool) -> Path:
    """Train (or re-use) one (fold, seed) run; module level so worker processes can run it."""
    return train(inner, run, model=model, config=config, resume=True, progress=progress,
                 tensorboard=False)


def cross_validate(dataset: str, out_root: str | os.PathLike, *,
                   model: MoVEIntConfig | None = None, config: TrainConfig | None = None,
                   folds: tuple[int, ...] = (1, 2, 3), seeds: tuple[int, ...] = (0,),
                   fraction: float = 0.25, data_dir: str | os.PathLike | None = None,
                   progress: bool = False, jobs: int = 1) -> list[FoldResult]:
    """Train one setting per (fold, seed) under ``out_root`` (finished runs are re-used), ``jobs``
    runs at a time, and score each on its held-out fold."""
    seeds = tuple(check_plan(seeds)[0])
    folds = tuple(check_plan(folds, what="--folds")[0])  # fold f holds out with seed 100 + f
    ds = load(dataset, "train", data_dir)
    config = config or TrainConfig()
    splits = {fold: held_out_fold(ds, fold, fraction) for fold in folds}
    for fold, (_, held) in splits.items():  # a fold must score every action (else NaN / a mean
        missing = uncovered_actions(ds, held)  # over some actions only)
        if missing:
            raise ConfigError(
                f"'{ds.name}': fold {fold} holds out no trajectory of {missing} (a {fraction:g} "
                f"hold-out: {hold_out_rule(ds)}). Cross-validation cannot score those actions; "
                "record more demonstrations.")
    keys = [(fold, seed) for fold in folds for seed in seeds]
    calls = [(splits[f][0], Path(out_root) / f"fold{f}-seed{s}", model,
              dataclasses.replace(config, seed=s)) for f, s in keys]
    runs = run_calls(_fit_fold, calls, jobs, progress=progress)
    results = []
    for (fold, seed), run in zip(keys, runs, strict=True):
        held = splits[fold][1]
        preds = [p["robot"] for p in predict_dataset(load_predictor(run), held)]
        results.append(FoldResult(fold, seed, str(run), score(held, preds)))
    return results


def paired_ratios(study: list[FoldResult], reference: list[FoldResult]) -> dict[str, float]:
    """Geometric mean over matching (fold, seed) pairs of study / reference, per action and
    for the mean over actions (< 1: the studied setting is better on held-out trajectories)."""
    ref = {(r.fold, r.seed): r for r in reference}
    pairs = [(s, ref[(s.fold, s.seed)]) for s in study if (s.fold, s.seed) in ref]
    if not pairs:
        raise ValueError("no (fold, seed) pair in common between the two settings")
    out = {}
    for k, a in enumerate(s.action for s in pairs[0][0].scores):
        out[a] = float(np.exp(np.mean([np.log(s.scores[k].mean / r.scores[k].mean)
                                       for s, r in pairs])))
    out["mean"] = float(np.exp(np.mean([np.log(s.mean / r.mean) for s, r in pairs])))
    return out


def results_to_dict(results: list[FoldResult]) -> list[dict]:
    """JSON-ready per-(fold, seed) scores."""
    return [{"fold": r.fold, "seed": r.seed, "run": r.run, "mean": r.mean,
             "actions": [dataclasses.asdict(s) for s in r.scores]} for r in results]


def format_results(dataset: str, unit: str, results: list[FoldResult],
                   ratios: dict[str, float] | None = None, against: str = "", label: str = "") -> str:
    """Per-(fold, seed) held-out means per action; with ``ratios``, the paired ratio line.
    ``label`` names the setting in the first line (two tables are printed with --against)."""
    names = [s.action for s in results[0].scores] + ["mean"]
    width = [label_width([a], 10) for a in names]

    def row(head: str, values: list[float], digits: int) -> str:
        return head + "".join(f"{v:>{n}.{digits}f}" for v, n in zip(values, width, strict=True))

    lines = [f"cross-validation on {dataset}'s training trajectories (the test split is not read); "
             f"Table II measure on each held-out fold ({unit})" + (f"; {label}" if label else ""),
             f"{'fold':<6}{'seed':<6}" + "".join(right(a, n) for a, n in zip(names, width, strict=True))]
    lines += [row(f"{r.fold:<6}{r.seed:<6}", [s.mean for s in r.scores] + [r.mean], 4)
              for r in results]
    if ratios is not None:
        lines.append(f"paired ratio vs {against} (geometric mean over matching (fold, seed) "
                     "pairs; < 1: better on held-out trajectories)")
        lines.append(row(" " * 12, [ratios[a] for a in names], 3))
    return "\n".join(lines)


__all__ = ["FoldResult", "cross_validate", "format_results", "held_out_fold", "paired_ratios",
           "results_to_dict"]

