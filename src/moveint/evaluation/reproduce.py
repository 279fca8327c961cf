"""Train and evaluate several seeds of one dataset; summarise across seeds beside the paper."""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from moveint.datasets import name_of
from moveint.evaluation.columns import label_width, left, num, pm, spread
from moveint.evaluation.evaluate import EvalResult, evaluate
from moveint.evaluation.paper import ORIGINAL_FROM_SCRATCH, paper_value
from moveint.training import checkpoint as ck
from moveint.training.methods import check_plan, get_method
from moveint.training.parallel import run_calls


@dataclass
class SeedSummary:
    action: str
    mean: float  # mean across seeds of the per-seed means
    std: float  # population std across seeds of the per-seed means
    per_seed: list[float]
    paper: float | None
    original: float | None

    @property
    def seed_std(self) -> float | None:
        """The std across seeds; None for one seed, which has no spread across seeds."""
        return self.std if len(self.per_seed) > 1 else None

    def cell(self) -> str:
        return pm(self.mean, self.seed_std)


def run_dir_for(root: Path, dataset: str, seed: int, method: str = "moveint",
                recipe: str | None = None) -> Path:
    """``root/DATASET/METHOD-seedS``; another recipe than the default gets its own directories
    (``moveint-original-seed0``), so both can live under one root."""
    tag = method if recipe in (None, "paper") else f"{method}-{recipe}"
    return root / name_of(dataset) / f"{tag}-seed{seed}"  # a demos file: its name, not its path


def _is_finished(run: Path) -> bool:
    if not (run / ck.STATE).exists():
        return False
    return bool(ck.load_state(run / ck.STATE).get("finished"))


def _fit_one(method: str, dataset: str, run: str, seed: int, epochs: int,
             data_dir: str | None, kw: dict[str, Any], progress: bool) -> str:
    get_method(method).fit(dataset, Path(run), seed=seed, epochs=epochs, data_dir=data_dir,
                           resume=True, progress=progress, **kw)
    return run


def check_reusable(run: Path, seed: int, epochs: int, kw: dict[str, Any], method: str = "moveint"
                   ) -> None:
    """Raise unless ``run`` was trained with ``seed``, ``epochs`` and the settings ``kw`` (those
    it records, except what ``method`` ignores): checked before any worker starts; the method's
    fit checks every setting."""
    asked = {"seed": seed, "epochs": epochs, **kw}
    m = get_method(method)
    ignored = set(m.ignores)
    saved = m.stored_settings("train", ck.load_json(run / ck.CONFIG).get("train", {}), run)
    ck.check_settings(run, saved, {k: v for k, v in asked.items() if k not in ignored})


def train_seeds(dataset: str, seeds: list[int], root: Path, epochs: int = 400,
                data_dir: str | os.PathLike | None = None, jobs: int = 1, method: str = "moveint",
                log: Callable[[str], None] = print, **kw: Any) -> list[Path]:
    """Train (or resume) every seed's run of ``method``; finished runs are re-used."""
    seeds, epochs = check_plan(seeds, epochs)
    runs = [run_dir_for(root, dataset, s, method, kw.get("recipe")) for s in seeds]
    todo, stopped = [], []
    dd = None if data_dir is None else str(data_dir)
    for seed, run in zip(seeds, runs, strict=True):
        if (run / ck.CONFIG).exists():
            check_reusable(run, seed, epochs, kw, method)
            if _is_finished(run):
                # the method's own fit checks every training setting of the run against the
                # defaults this call implies (a run trained with another lr is refused) and
                # returns at once
                get_method(method).fit(dataset, run, seed=seed, epochs=epochs, data_dir=dd,
                                       resume=True, progress=False, **kw)
                log(f"  {method} seed {seed}: re-using finished run {run}")
                continue
            stopped.append(seed)
        todo.append((str(run), seed))
    parallel = jobs > 1 and len(todo) > 1
    if parallel:
        log(f"  {method}: training {len(todo)} seed(s) in {jobs} processes ...")
    for run, seed in todo:
        if seed in stopped or not parallel:
            log(f"  {method} seed {seed}: {'resuming stopped run' if seed in stopped else 'training'}"
                f" -> {run}")
    run_calls(_fit_one, [(method, dataset, run, seed, epochs, dd, kw) for run, seed in todo],
              jobs, done=lambda run: log(f"  finished {run}"))
    return runs


def summarise(results: list[EvalResult]) -> list[SeedSummary]:
    """Per action: mean ± std across the runs of the per-run means, beside the paper's value and
    the original code's (none when the split is not the published test split)."""
    dataset, method = results[0].dataset, results[0].method
    actions = [s.action for s in results[0].scores]
    published = not results[0].paper_note()
    out = []
    for a in actions:
        vals = [next(s.mean for s in r.scores if s.action == a) for r in results]
        p = paper_value(dataset, a, method) if published else None
        orig = (ORIGINAL_FROM_SCRATCH.get(dataset, {}).get(a)
                if method == "moveint" and published else None)
        out.append(SeedSummary(a, float(np.mean(vals)), float(np.std(vals)), vals,
                               p[0] if p else None, orig))
    return out


def format_summary(dataset: str, unit: str, seeds: list[int], rows: list[SeedSummary],
                   method: str = "moveint", note: str = "") -> str:
    head = (f"{dataset}: {method}, test split, seeds {' '.join(map(str, seeds))} - mean ± std "
            f"across seeds of the per-seed means; unit {unit}")
    n = label_width(r.action for r in rows)
    if all(r.paper is None and r.original is None for r in rows):  # own data, synthetic
        lines = [head, f"{left('action', n)}{'ours':>18}   per seed"]
        lines += [f"{left(r.action, n)}{num(r.mean):>9} ± {spread(r.seed_std, r.mean):<6}   "
                  + " ".join(num(v, r.mean) for v in r.per_seed) for r in rows]
        return "\n".join([*lines, note] if note else lines)
    lines = [head, f"{left('action', n)}{'ours':>18}{'paper':>9}{'ours/paper':>12}"
                   f"{'orig. code':>12}{'ours/orig':>11}   per seed"]
    for r in rows:
        paper = f"{r.paper:.3f}" if r.paper is not None else "-"
        ratio = f"{r.mean / r.paper:.2f}" if r.paper else "-"
        orig = f"{r.original:.3f}" if r.original is not None else "-"
        oratio = f"{r.mean / r.original:.2f}" if r.original else "-"
        seeds_s = " ".join(num(v, r.mean) for v in r.per_seed)
        sd = spread(r.seed_std, r.mean)
        lines.append(f"{left(r.action, n)}{num(r.mean):>9} ± {sd:<6}{paper:>9}{ratio:>12}"
                     f"{orig:>12}{oratio:>11}   {seeds_s}")
    if note:
        lines.append(note)
    return "\n".join(lines)


def reproduce(dataset: str = "synthetic", seeds: list[int] | None = None,
              root: str | os.PathLike = "runs", epochs: int = 400,
              data_dir: str | os.PathLike | None = None, jobs: int = 1, method: str = "moveint",
              log: Callable[[str], None] = print, **kw: Any
              ) -> tuple[list[EvalResult], list[SeedSummary]]:
    """Train every seed (re-using finished runs), evaluate each on the test split, summarise."""
    seeds = list(seeds if seeds is not None else [0, 1, 2])
    runs = train_seeds(dataset, seeds, Path(root), epochs, data_dir, jobs, method, log, **kw)
    results = [evaluate(r, "test", data_dir) for r in runs]
    return results, summarise(results)
