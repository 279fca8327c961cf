"""Train and evaluate several seeds of one dataset; summarise across seeds beside the paper."""

from __future__ import annotations

import os
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from multiprocessing import get_context
from pathlib import Path

import numpy as np

from moveint.errors import CheckpointError
from moveint.evaluation.evaluate import EvalResult, evaluate
from moveint.evaluation.paper import ORIGINAL_FROM_SCRATCH, paper_value
from moveint.training import checkpoint as ck
from moveint.training.trainer import TrainConfig, train


@dataclass
class SeedSummary:
    action: str
    mean: float  # mean across seeds of the per-seed means
    std: float  # population std across seeds of the per-seed means
    per_seed: list[float]
    paper: float | None
    original: float | None


def run_dir_for(root: Path, dataset: str, seed: int, method: str = "moveint") -> Path:
    return root / dataset / f"{method}-seed{seed}"


def _is_finished(run: Path) -> bool:
    if not (run / ck.STATE).exists():
        return False
    return bool(ck.load_state(run / ck.STATE).get("finished"))


def _train_one(dataset: str, run: str, config: TrainConfig, data_dir: str | None) -> str:
    train(dataset, run, config=config, resume=True, data_dir=data_dir, progress=False)
    return run


def _check_reusable(run: Path, config: TrainConfig) -> None:
    saved = ck.load_json(run / ck.CONFIG)["train"]
    want = config.to_dict()
    diff = {k: (saved.get(k), v) for k, v in want.items() if saved.get(k) != v}
    if diff:
        raise CheckpointError(f"{run} exists with other training settings {diff} (saved, asked); "
                              "remove it or use another --out root")


def train_seeds(dataset: str, seeds: list[int], root: Path, config: TrainConfig,
                data_dir: str | os.PathLike | None = None, jobs: int = 1,
                log=print) -> list[Path]:  # noqa: ANN001
    """Train (or resume) every seed's run; finished runs are re-used. Returns the run dirs."""
    runs = [run_dir_for(root, dataset, s) for s in seeds]
    todo = []
    for seed, run in zip(seeds, runs, strict=True):
        cfg = TrainConfig(**{**config.to_dict(), "seed": seed})
        if (run / ck.CONFIG).exists():
            _check_reusable(run, cfg)
            if _is_finished(run):
                log(f"  seed {seed}: re-using finished run {run}")
                continue
        todo.append((str(run), cfg))
    dd = None if data_dir is None else str(data_dir)
    if jobs <= 1 or len(todo) <= 1:
        for run, cfg in todo:
            log(f"  seed {cfg.seed}: training -> {run}")
            train(dataset, run, config=cfg, resume=True, data_dir=dd, progress=True)
    elif todo:
        log(f"  training {len(todo)} seed(s) in {jobs} processes ...")
        with ProcessPoolExecutor(jobs, mp_context=get_context("spawn")) as pool:
            futures = [pool.submit(_train_one, dataset, run, cfg, dd) for run, cfg in todo]
            for fut in as_completed(futures):
                log(f"  finished {fut.result()}")
    return runs


def summarise(results: list[EvalResult]) -> list[SeedSummary]:
    dataset = results[0].dataset
    actions = [s.action for s in results[0].scores]
    out = []
    for a in actions:
        vals = [next(s.mean for s in r.scores if s.action == a) for r in results]
        p = paper_value(dataset, a)
        out.append(SeedSummary(a, float(np.mean(vals)), float(np.std(vals)), vals,
                               p[0] if p else None, ORIGINAL_FROM_SCRATCH.get(dataset, {}).get(a)))
    return out


def format_summary(dataset: str, unit: str, seeds: list[int], rows: list[SeedSummary]) -> str:
    head = (f"{dataset}: MoVEInt, test split, seeds {' '.join(map(str, seeds))} - mean ± std "
            f"across seeds of the per-seed means ({unit})")
    lines = [head, f"{'action':<20}{'ours':>18}{'paper':>9}{'ours/paper':>12}"
                   f"{'orig. code':>12}{'ours/orig':>11}   per seed"]
    for r in rows:
        paper = f"{r.paper:.3f}" if r.paper is not None else "-"
        ratio = f"{r.mean / r.paper:.2f}" if r.paper else "-"
        orig = f"{r.original:.3f}" if r.original is not None else "-"
        oratio = f"{r.mean / r.original:.2f}" if r.original else "-"
        seeds_s = " ".join(f"{v:.3f}" for v in r.per_seed)
        lines.append(f"{r.action:<20}{r.mean:>9.3f} ± {r.std:<6.3f}{paper:>9}{ratio:>12}"
                     f"{orig:>12}{oratio:>11}   {seeds_s}")
    return "\n".join(lines)


def reproduce(dataset: str = "synthetic", seeds: list[int] | None = None,
              root: str | os.PathLike = "runs", config: TrainConfig | None = None,
              data_dir: str | os.PathLike | None = None, jobs: int = 1,
              log=print) -> tuple[list[EvalResult], list[SeedSummary]]:  # noqa: ANN001
    """Train every seed (re-using finished runs), evaluate each on the test split, summarise."""
    seeds = list(seeds if seeds is not None else [0, 1, 2])
    config = config or TrainConfig()
    runs = train_seeds(dataset, seeds, Path(root), config, data_dir, jobs, log)
    results = [evaluate(r, "test", data_dir) for r in runs]
    return results, summarise(results)
