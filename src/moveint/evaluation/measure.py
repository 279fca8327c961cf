"""The error measure of Table II (PROTOCOL.md §3)."""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np


def window_errors(pred: np.ndarray, target: np.ndarray, window: int, groups: int,
                  coords: int) -> np.ndarray:
    """One number per window: squared error viewed as (w, G, C), summed over C, mean over G, w.

    ``pred``, ``target``: (K, w * G * C) -> (K,). Not yet scaled (see ``DatasetInfo.error_scale``).
    """
    pred = np.asarray(pred, dtype=np.float64)
    target = np.asarray(target, dtype=np.float64)
    if pred.shape != target.shape or pred.shape[-1] != window * groups * coords:
        raise ValueError(f"prediction {pred.shape} and target {target.shape} must both be "
                         f"(K, {window}*{groups}*{coords})")
    se = (pred - target).reshape(len(pred), window, groups, coords) ** 2
    return se.sum(-1).mean(axis=(1, 2))


@dataclass(frozen=True)
class ActionScore:
    action: str
    mean: float
    std: float  # population std (ddof = 0) over the pooled windows
    windows: int
    trajectories: int


def pool_by_action(errors: Sequence[np.ndarray], actions: Sequence[int],
                   action_names: Sequence[str], scale: float = 1.0) -> list[ActionScore]:
    """Pool per-window errors of all trajectories of each action; mean ± std (ddof=0), scaled."""
    out = []
    actions = np.asarray(actions)
    for a, name in enumerate(action_names):
        idx = np.flatnonzero(actions == a)
        if len(idx) == 0:
            continue
        pooled = np.concatenate([errors[i] for i in idx]) * scale
        out.append(ActionScore(name, float(pooled.mean()), float(pooled.std(ddof=0)),
                               int(pooled.size), int(len(idx))))
    return out


def mean_of_actions(scores: Iterable[ActionScore]) -> float:
    """Unweighted mean over actions of the per-action means (the model-selection criterion)."""
    values = [s.mean for s in scores]
    return float(np.mean(values)) if values else float("nan")


def trajectory_errors(predictions: Sequence[np.ndarray], targets: Sequence[np.ndarray],
                      info: Any) -> list[np.ndarray]:
    """``window_errors`` of each trajectory; ``info`` is the dataset's ``DatasetInfo``."""
    return [window_errors(p, y, info.window, info.error_groups, info.error_coords)
            for p, y in zip(predictions, targets, strict=True)]


def selection_error(predictions: Sequence[np.ndarray], targets: Sequence[np.ndarray],
                    actions: Sequence[int], info: Any) -> float:
    """Unscaled Table II measure, mean over actions: every method's model-selection score."""
    errors = trajectory_errors(predictions, targets, info)
    return mean_of_actions(pool_by_action(errors, actions, info.action_names))
