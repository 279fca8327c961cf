"""What the figures draw: one trajectory's predictions per frame, and the arm geometry.

Window convention (PROTOCOL.md §2): prediction ``k`` covers robot frames ``k+w .. k+2w-1``
given human frames ``k .. k+w-1``. A trajectory over time is drawn with the *first* predicted
frame of each window, i.e. frame ``k+w`` at time ``(k+w) / sample_rate``.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Any

import numpy as np

from moveint.datasets import DatasetInfo, InteractionDataset, Trajectory, load_for_run
from moveint.errors import CheckpointError, DataError
from moveint.training.methods import Predictor, load_predictor

# Datasets whose two agents are recorded in one shared (motion-capture) frame: no placement.
# Every other Cartesian dataset stores each person in their own body frame (x forward, y left,
# z up); the figures then place the partner facing the human (see ``place_partner``).
SHARED_FRAME_DATASETS = frozenset({"handover-hhi"})
DEFAULT_PARTNER_DISTANCE = 1.0  # metres between the two body frames along the human's x axis
SHOULDER_WIDTH = 0.34  # metres, only for the schematic torso


@dataclass
class TrajectoryPrediction:
    """One trajectory and what a predictor made of it, one row per window ``k`` (frame ``k+w``)."""

    info: DatasetInfo
    method: str
    split: str
    index: int  # position of the trajectory in the split
    action: str
    frames: np.ndarray  # (K,) frame index k+w of the first predicted frame of each window
    time: np.ndarray  # (K,) seconds, frames / sample_rate
    human: np.ndarray  # (K, Dh) human features at frame k+w
    truth: np.ndarray  # (K, Dr) ground-truth robot features at frame k+w
    robot: np.ndarray  # (K, Dr) generated robot features (first predicted frame of window k)
    components: np.ndarray | None  # (K, N, Dr) each mixture component decoded, if available
    alpha: np.ndarray | None  # (K, N) mixture weights, if available
    human_full: np.ndarray | None = None  # (T, Dh) all human frames (context for the 3D view)

    @property
    def dataset(self) -> str:
        return self.info.name

    @property
    def num_components(self) -> int:
        if self.alpha is not None:
            return self.alpha.shape[1]
        return 0 if self.components is None else self.components.shape[1]

    @property
    def title(self) -> str:
        return (f"{self.dataset} · {self.split} trajectory {self.index} · action '{self.action}'"
                f" · {self.method}")


def _as_predictor(run: str | os.PathLike | Predictor) -> tuple[Predictor, str]:
    if isinstance(run, (str, os.PathLike)):
        return load_predictor(run), str(run)
    if not hasattr(run, "predict_trajectory") or not hasattr(run, "config"):
        raise TypeError("expected a run directory or a predictor (with .predict_trajectory "
                        f"and .config), got {type(run).__name__}")
    return run, "<predictor>"


def load_split(config: dict[str, Any], split: str, data_dir: str | os.PathLike | None,
               source: str | None = None) -> InteractionDataset:
    """The ``split`` of the dataset a run was trained on (``source``: where to read it, e.g. the
    run's own demonstrations file after it moved; see ``datasets.load_for_run``)."""
    if "dataset" not in config:
        raise CheckpointError("the run's config names no dataset")
    return load_for_run(config, split, data_dir, source)


def _check(name: str, arr: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
    arr = np.asarray(arr, dtype=np.float64)
    if arr.shape != shape:
        raise CheckpointError(f"predictor output '{name}' has shape {arr.shape}, expected {shape}")
    return arr


def from_prediction(out: dict[str, np.ndarray], traj: Trajectory, ds: InteractionDataset,
                    index: int, method: str) -> TrajectoryPrediction:
    """Assemble a ``TrajectoryPrediction`` from a predictor's output for trajectory ``index``."""
    info = ds.info
    w, dr = info.window, len(info.robot_layout)
    _, y = traj.samples(w)
    k = len(y)
    if k == 0:
        raise DataError(f"{ds.name} {ds.split} trajectory {index} has {traj.length} frames: fewer "
                        f"than 2w = {2 * w}, so no window to predict")
    robot = _check("robot", out["robot"], (k, w * dr))[:, :dr]
    alpha = comps = None
    if out.get("alpha") is not None:
        alpha = np.asarray(out["alpha"], dtype=np.float64)
        if alpha.ndim != 2 or len(alpha) != k:
            raise CheckpointError(f"predictor output 'alpha' has shape {alpha.shape}, expected "
                                  f"({k}, N)")
    if out.get("components") is not None:
        n = np.asarray(out["components"]).shape[1] if np.ndim(out["components"]) == 3 else -1
        comps = _check("components", out["components"], (k, n, w * dr))[:, :, :dr]
    frames = np.arange(k) + w
    return TrajectoryPrediction(
        info=info, method=method, split=ds.split, index=index,
        action=info.action_names[traj.action], frames=frames, time=frames / info.sample_rate,
        human=np.asarray(traj.human, np.float64)[frames], truth=y[:, :dr].astype(np.float64),
        robot=robot, components=comps, alpha=alpha, human_full=np.asarray(traj.human, np.float64))


def trajectory_prediction(run: str | os.PathLike | Predictor, trajectory: int = 0,
                          split: str = "test", data_dir: str | os.PathLike | None = None,
                          dataset: InteractionDataset | None = None) -> TrajectoryPrediction:
    """Predict one trajectory of a run's dataset (``run``: a run directory or a loaded predictor).

    ``dataset`` (an already loaded split) skips loading the data again.
    """
    predictor, where = _as_predictor(run)
    cfg = predictor.config
    ds = dataset if dataset is not None else load_split(cfg, split, data_dir)
    if cfg.get("dataset") not in (None, ds.name):
        raise CheckpointError(f"{where} was trained on '{cfg.get('dataset')}', not '{ds.name}'")
    # no negative indexing: a figure named "...test-1.png" must show trajectory 1 (as `play`)
    if not 0 <= trajectory < len(ds):
        raise DataError(f"{ds.name} {ds.split} has {len(ds)} trajectories (0..{len(ds) - 1}); "
                        f"there is no trajectory {trajectory}")
    traj = ds[trajectory]
    out = predictor.predict_trajectory(traj, ds.info)
    return from_prediction(out, traj, ds, trajectory, str(cfg.get("method", "moveint")))


# -- arm geometry ---------------------------------------------------------------------------

def joint_columns(layout: tuple[str, ...]) -> list[tuple[str, list[int]]]:
    """Position columns per joint, in layout order: ``[(joint, [ix, iy, iz]), ...]``.

    Layout names are ``agent.joint.c`` with ``c`` in x, y, z (velocities are ``vx`` ...).
    """
    joints: dict[str, list[int | None]] = {}
    for col, name in enumerate(layout):
        parts = name.split(".")
        if len(parts) < 3 or parts[-1] not in ("x", "y", "z"):
            continue
        cols = joints.setdefault(".".join(parts[1:-1]), [None, None, None])
        cols[" xyz".index(parts[-1]) - 1] = col
    return [(j, [int(c) for c in cols]) for j, cols in joints.items() if None not in cols]


_TORSO = ("pelvis", "hip", "spine", "torso", "neck", "head", "chest", "waist", "root", "base")


def arm_chains(joints: list[str]) -> list[list[int]]:
    """Joints connected as arms: consecutive joints of one side (``L...``/``R...``) form a chain.

    ``shoulder, elbow, wrist`` is one chain; ``LUArm, LFArm, LHand, RUArm, RFArm, RHand`` two.
    A torso joint (pelvis, hip, spine, neck, head, ...) is a point of its own, not part of an arm.
    """
    def side(j: str) -> str:
        return j[0] if len(j) > 1 and j[0] in "LR" and j[1].isupper() else ""

    def body(j: str) -> bool:
        return any(w in j.lower() for w in _TORSO)

    chains: list[list[int]] = []
    for i, j in enumerate(joints):
        if chains and not body(j) and not body(joints[chains[-1][-1]]) \
                and side(joints[chains[-1][-1]]) == side(j):
            chains[-1].append(i)
        else:
            chains.append([i])
    return chains


def positions(features: np.ndarray, layout: tuple[str, ...]) -> np.ndarray:
    """Joint positions ``(..., J, 3)`` from per-frame features ``(..., D)``."""
    cols = [c for _, c in joint_columns(layout)]
    if not cols:
        shown = ", ".join(layout[:4]) + (", ..." if len(layout) > 4 else "")
        raise DataError(f"the figure draws 3D arms from columns named agent.joint.x/y/z, and the "
                        f"layout ({shown}) has none; datasets written by "
                        "moveint.datasets.save_demos are named that way")
    return np.asarray(features)[..., np.asarray(cols)]


def place_partner(points: np.ndarray, distance: float) -> np.ndarray:
    """The partner's body-frame points in the human's frame: rotated 180° about z, then moved
    ``distance`` metres along the human's x (forward) axis, so the two people face each other.

    ``(x, y, z) -> (distance - x, -y, z)``.
    """
    p = np.array(points, dtype=np.float64, copy=True)
    p[..., 0] = distance - p[..., 0]
    p[..., 1] = -p[..., 1]
    return p


def partner_distance_for(dataset: str, distance: float | None) -> float | None:
    """The placement used for ``dataset``: ``None`` (no placement) for shared-frame datasets."""
    if dataset in SHARED_FRAME_DATASETS:
        return None
    return DEFAULT_PARTNER_DISTANCE if distance is None else float(distance)


def torso(shoulder: np.ndarray, body_frame: bool = True) -> np.ndarray:
    """A schematic torso (right shoulder, left shoulder, spine) from the right shoulder ``(3,)``.

    In a body frame (y left) the left shoulder is ``SHOULDER_WIDTH`` to the left; the spine hangs
    0.5 m down from the middle of the shoulders. Returns ``(4, 3)``: R, L, mid, hip.
    """
    s = np.asarray(shoulder, np.float64)
    left = s + np.array([0.0, SHOULDER_WIDTH, 0.0])
    mid = (s + left) / 2
    return np.stack([s, left, mid, mid - np.array([0.0, 0.0, 0.5])])
