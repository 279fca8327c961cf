"""Stream one recorded trajectory through ``ReactivePolicy``: latency, error, batch agreement."""

from __future__ import annotations

import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from moveint.datasets import load_for_run
from moveint.datasets.base import DatasetInfo, Trajectory
from moveint.errors import DataError
from moveint.evaluation.measure import window_errors
from moveint.runtime.conventions import offline_resample_step
from moveint.runtime.policy import ReactivePolicy
from moveint.runtime.weights import read_config


def recorded_frames(traj: Trajectory, info: DatasetInfo, feed: str = "auto"
                    ) -> tuple[np.ndarray, dict[str, Any]]:
    """The human positions to stream and the policy options that replay them exactly.

    ``feed``: "model" streams the preprocessed frames at the model rate; "source" streams the
    upstream recording (e.g. 100 Hz for Bütepage data) and resamples online with the offline
    step, which reproduces the batch features bit for bit; "auto" picks "source" when the
    recording has another rate and is kept (``traj.raw``), else "model".
    """
    n_pos = len(info.human_layout) // 2
    has_source = traj.raw is not None and info.source_rate != info.sample_rate
    if feed == "auto":
        feed = "source" if has_source else "model"
    if feed == "model":
        return traj.human[:, :n_pos], {}
    if feed != "source":
        raise ValueError(f"feed must be 'auto', 'model' or 'source', not {feed!r}")
    if not has_source:
        raise DataError(f"{info.name}: trajectory {traj.index} has no upstream recording at "
                        f"another rate to stream (it is {info.sample_rate:g} Hz already); use "
                        "feed='model' (`moveint play --feed model`)")
    raw = traj.raw
    assert raw is not None
    step = offline_resample_step(len(raw), info.sample_rate / info.source_rate)
    return raw[:, :n_pos], {"input_rate": info.source_rate, "resample_step": step}


def stream(policy: ReactivePolicy, frames: np.ndarray) -> tuple[np.ndarray, np.ndarray, list]:
    """reset, then step every frame: (predicted windows (K', D), per-call latency s, results)."""
    policy.reset()
    lat = np.empty(len(frames))
    results = []
    clock = time.perf_counter
    for i, f in enumerate(frames):
        t0 = clock()
        res = policy.step(f)
        lat[i] = clock() - t0
        results.append(res)
    preds = np.array([r.window.reshape(-1) for r in results if r.updated])
    return preds, lat, results


@dataclass
class PlayReport:
    dataset: str
    split: str
    trajectory: int
    action: str
    frames: int
    input_rate: float
    backend: str
    windows: int
    latency_all: np.ndarray  # s, every step() call
    latency_model: np.ndarray  # s, calls that ran the model
    streamed_error: tuple[float, float]  # Table II window measure, mean and std over windows
    batch_error: tuple[float, float]
    max_abs_diff: float  # streamed vs batch predictions
    unit: str
    convention: str

    def format(self) -> str:
        def us(a: np.ndarray) -> str:
            return (f"median {np.median(a) * 1e6:.1f} µs, p99 {np.percentile(a, 99) * 1e6:.1f} µs "
                    f"(n={len(a)})") if len(a) else "-"

        return "\n".join([
            f"{self.dataset} [{self.split}] trajectory {self.trajectory} ({self.action}): "
            f"{self.frames} frames fed at {self.input_rate:g} Hz, backend {self.backend}",
            f"  {self.convention}",
            f"  latency per step(), model steps: {us(self.latency_model)}",
            f"  latency per step(), all frames:  {us(self.latency_all)}",
            f"  Table II window measure ({self.unit}), {self.windows} windows: streamed "
            f"{self.streamed_error[0]:.4f} ± {self.streamed_error[1]:.4f}, batch "
            f"{self.batch_error[0]:.4f} ± {self.batch_error[1]:.4f}",
            f"  agreement with batch evaluation: max |streamed - batch| = {self.max_abs_diff:.2e}",
        ])


def play(run_dir: str | os.PathLike, dataset: str | None = None, trajectory: int = 0,
         split: str = "test", data_dir: str | os.PathLike | None = None, backend: str = "auto",
         feed: str = "auto") -> PlayReport:
    """Stream test trajectory ``trajectory`` of ``dataset`` and compare with batch prediction."""
    import torch

    from moveint.training.moveint_method import load_model

    run = Path(run_dir)
    cfg = read_config(run)
    ds = load_for_run(cfg, split, data_dir, dataset, run)
    name = ds.name
    if not 0 <= trajectory < len(ds):
        raise DataError(f"{name} [{split}] has trajectories 0..{len(ds) - 1}, not {trajectory}")
    traj, info = ds[trajectory], ds.info
    frames, opts = recorded_frames(traj, info, feed)
    policy = ReactivePolicy.from_run(run, backend, **opts)
    x, y = traj.samples(info.window)
    model, _ = load_model(run)
    batch = model.predict(torch.tensor(x, dtype=torch.float32))["robot"].numpy()
    preds, lat, results = stream(policy, frames)
    k = len(x)
    if len(preds) < k:
        raise DataError(f"streamed {len(preds)} windows, fewer than the {k} batch windows")
    preds = preds[:k]
    updated = np.array([r.updated for r in results])

    def measure(p: np.ndarray) -> tuple[float, float]:
        e = window_errors(p, y, info.window, info.error_groups, info.error_coords) * info.error_scale
        return float(e.mean()), float(e.std())

    return PlayReport(name, split, trajectory, ds.action_name(trajectory), len(frames),
                      policy.convention.input_rate, policy.backend, k, lat, lat[updated],
                      measure(preds), measure(batch), float(np.abs(preds - batch).max()),
                      info.error_unit, policy.convention.describe())
