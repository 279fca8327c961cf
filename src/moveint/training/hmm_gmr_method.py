"""Classic HMM-GMR (observation space, no networks) behind the common method interface.

Model selection: the number of states K and the covariance shrinkage n0 are chosen on the
validation split (``split_validation`` of the train split, the same trajectories every method
validates on; the test split is never loaded), by the unweighted mean over actions of the
Table II measure. The chosen setting is then refitted on ALL training trajectories with the
same seed. ``epochs`` is accepted for the common interface but neither used nor recorded: EM
runs to convergence (``max_iter``).

Run directory: config.json, hmm.npz (numeric arrays), selection.jsonl (one line per grid
point, re-used on resume), state.pt ({"finished": True}).
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path
from typing import Any

import numpy as np

from moveint.datasets import (
    DatasetInfo,
    InteractionDataset,
    Trajectory,
    hold_out_rule,
    load,
    split_validation,
)
from moveint.errors import CheckpointError, ConfigError
from moveint.evaluation.measure import selection_error
from moveint.models import hmm_gmr as H
from moveint.training import checkpoint as ck
from moveint.training.methods import Method, register

HMM_FILE = "hmm.npz"
SELECTION = ck.SELECTION
STATES_GRID = (1, 2, 4, 8, 16)
SHRINKAGE_GRID = (1.0, 10.0, 100.0)


def _blas_threads(n: int):  # noqa: ANN202 - a context manager
    """Limit BLAS threads (threadpoolctl, if installed): on 2 shared cores one thread is ~3x
    faster per EM iteration than OpenBLAS's default."""
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # pragma: no cover - optional
        import contextlib

        return contextlib.nullcontext()
    return threadpool_limits(limits=n, user_api="blas")


def _joint(ds: InteractionDataset) -> list[np.ndarray]:
    return [np.hstack(ds.samples(i)) for i in range(len(ds))]


def validation_error(model: H.HMMGMR, val: InteractionDataset) -> float:
    """Unscaled Table II measure on ``val``, mean over actions of the per-action means."""
    xy = [val.samples(i) for i in range(len(val))]
    preds = [model.predict(x)["robot"] for x, _ in xy]
    return selection_error(preds, [y for _, y in xy], val.actions, val.info)


def fit_hmm_gmr(dataset: str, run_dir: str | os.PathLike, *, seed: int = 0, epochs: int = 400,
                data_dir: str | os.PathLike | None = None, resume: bool = True,
                progress: bool = True, states: tuple[int, ...] | list[int] = STATES_GRID,
                shrinkage: tuple[float, ...] | list[float] = SHRINKAGE_GRID,
                val_fraction: float = 0.15, val_seed: int = 0, num_threads: int = 1,
                **model_kw: Any) -> Path:
    """Select (K, n0) on the validation split, refit on all training trajectories, save.

    ``states`` / ``shrinkage``: the grid; ``model_kw``: other ``HMMGMRConfig`` fields.
    """
    with _blas_threads(num_threads):
        return _fit(dataset, Path(run_dir), seed, data_dir, resume, progress,
                    states, shrinkage, val_fraction, val_seed, model_kw)


def _fit(dataset: str, run: Path, seed: int, data_dir: str | os.PathLike | None,
         resume: bool, progress: bool, states: tuple[int, ...] | list[int],
         shrinkage: tuple[float, ...] | list[float], val_fraction: float, val_seed: int,
         model_kw: dict[str, Any]) -> Path:
    ds = load(dataset, "train", data_dir)
    train = {"seed": seed, "states": [int(k) for k in states],  # epochs: EM runs to convergence
             "shrinkage": [float(s) for s in shrinkage], "val_fraction": val_fraction,
             "val_seed": val_seed}
    saved = ck.existing_run(run, "hmm-gmr", ds.info, resume)
    if saved is not None:  # check_settings compares the asked keys: an old record's epochs is not one
        ck.check_settings(run, saved["train"], train)
        if (run / ck.STATE).exists() and ck.load_state(run / ck.STATE).get("finished"):
            return run
        train = saved["train"]
    fit, val = split_validation(ds, train["val_fraction"], train["val_seed"])
    grid = len(train["states"]) * len(train["shrinkage"])
    if not len(val) and grid > 1:  # before fitting the grid: nothing could select among it
        raise ConfigError(
            f"'{ds.name}': HMM-GMR picks (K, n0) from a grid of {grid} on the validation split, "
            f"but val_fraction {train['val_fraction']} holds out no trajectory "
            f"({hold_out_rule(ds)}). Record more demonstrations, or fit one grid point from "
            "Python: moveint.training.hmm_gmr_method.fit_hmm_gmr(DATA, RUN_DIR, states=[K], "
            "shrinkage=[n0]).")
    base = dict(input_dim=ds.info.input_dim, target_dim=ds.info.target_dim, dataset=ds.name,
                window=ds.info.window, **model_kw)
    config = ck.run_config("hmm-gmr", ds.info, None, train=train,
                           splits={"fit": [t.index for t in fit], "val": [t.index for t in val]},
                           deviation="")
    if not (run / ck.CONFIG).exists():
        ck.start_run(run, config)
    done = {}
    if (run / SELECTION).exists():
        for line in (run / SELECTION).read_text().splitlines():
            row = json.loads(line)
            done[(row["num_states"], row["shrinkage"])] = row
    seqs_fit = _joint(fit)
    for k in train["states"]:
        for n0 in train["shrinkage"]:
            if (k, n0) in done:
                continue
            t0 = time.perf_counter()
            model = H.fit(seqs_fit, H.HMMGMRConfig(num_states=k, shrinkage=n0, **base), seed)
            row = {"num_states": k, "shrinkage": n0, "val_error": validation_error(model, val),
                   "em_iterations": len(model.log_likelihood),
                   "seconds": time.perf_counter() - t0}
            done[(k, n0)] = row
            with open(run / SELECTION, "a") as f:
                f.write(json.dumps(row) + "\n")
            if progress:
                print(f"  hmm-gmr {ds.name}: K={k:<3} n0={n0:<6g} val={row['val_error']:.4g} "
                      f"({row['seconds']:.0f} s)", flush=True)
    finite = [r for r in done.values() if np.isfinite(r["val_error"])]
    if not len(val):  # one grid point (checked above): nothing to select, its error is NaN
        finite = list(done.values())
    if not finite:
        raise ConfigError(f"{run}: every (K, n0) of the grid gave a non-finite validation error "
                          f"on '{ds.name}'; try fewer states or more shrinkage (states=, shrinkage=)")
    best = min(finite, key=lambda r: (r["val_error"], r["num_states"], r["shrinkage"]))
    cfg = H.HMMGMRConfig(num_states=best["num_states"], shrinkage=best["shrinkage"], **base)
    t0 = time.perf_counter()
    model = H.fit(_joint(ds), cfg, seed)  # refit on all training trajectories
    config["model"] = cfg.to_dict()
    config["selected"] = {**best, "refit_seconds": time.perf_counter() - t0,
                          "refit_em_iterations": len(model.log_likelihood)}
    ck.save_npz(run / HMM_FILE, model.to_arrays())
    ck.save_json(run / ck.CONFIG, config)
    ck.save_state(run / ck.STATE, {"finished": True, "epoch": 0})
    return run


class HMMGMRPredictor:
    def __init__(self, model: H.HMMGMR, config: dict[str, Any]) -> None:
        self.model, self.config = model, config

    def predict_trajectory(self, traj: Trajectory, info: DatasetInfo) -> dict[str, np.ndarray]:
        x, _ = traj.samples(info.window)
        return self.model.predict(x)


def load_hmm_gmr(run_dir: str | os.PathLike) -> HMMGMRPredictor:
    run = Path(run_dir)
    cfg = ck.load_json(run / ck.CONFIG)
    if cfg.get("method") != "hmm-gmr":
        raise CheckpointError(f"{run}: not an hmm-gmr run directory")
    if "model" not in cfg:
        raise CheckpointError(f"{run}: the hmm-gmr fit has not finished; {ck.resume_hint(run)}")
    model = H.HMMGMR.from_arrays(H.HMMGMRConfig.from_dict(cfg["model"]),
                                 ck.load_run_npz(run / HMM_FILE))
    return HMMGMRPredictor(model, cfg)


register(Method("hmm-gmr", "Classic HMM-GMR in observation space: one HMM over [human window; "
                "robot window], online forward variable, GMR (no networks)", fit_hmm_gmr,
                load_hmm_gmr, ignores=("epochs",)))

__all__ = ["HMMGMRPredictor", "fit_hmm_gmr", "load_hmm_gmr", "validation_error"]
