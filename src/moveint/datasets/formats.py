"""Upstream file formats (PROTOCOL.md §1) -> per-trajectory feature arrays (§2, §4).

Each reader takes the arrays of one upstream file and returns, per split, the list of
``Trajectory`` objects: validated (shape, finiteness, length) with errors that name the file,
the trajectory and the frame.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np

from moveint.datasets.base import Trajectory
from moveint.datasets.retarget import pepper_right_arm
from moveint.datasets.transforms import resample, with_velocity
from moveint.datasets.windowing import WINDOW
from moveint.errors import DataError

# Upstream index ranges per action (PROTOCOL.md §1): trajectories are sorted by action.
RANGES = {
    "buetepage": {"train": (24, 54, 110, 149), "test": (7, 15, 29, 39)},
    "buetepage_hr": {"train": (8, 16, 24, 32), "test": (2, 4, 6, 9)},
    "alap": {"train": (105, 168), "test": (12, 24)},
}
HANDOVER_JOINTS = ("Hip", "Ab", "Chest", "Neck", "Head", "LShoulder", "LUArm", "LFArm", "LHand",
                   "RShoulder", "RUArm", "RFArm", "RHand")
HANDOVER_USED = ("LUArm", "LFArm", "LHand", "RUArm", "RFArm", "RHand")


def _actions_from_ranges(ends: tuple[int, ...], n: int, where: str,
                         onehot: list[np.ndarray] | None = None) -> np.ndarray:
    """Action id per trajectory from the published index ranges (trajectories sorted by action).

    When the count differs from the published one (e.g. a newer upstream file) and per-frame
    one-hot labels ``(T, A + 1)`` are available, the most frequent labelled action is used.
    """
    if n == ends[-1]:
        return np.searchsorted(np.asarray(ends), np.arange(n), side="right")
    if onehot is not None and len(onehot) == n:
        return np.array([int(np.argmax(np.asarray(o, float)[:, : len(ends)].sum(0)))
                         for o in onehot])
    raise DataError(f"{where}: expected {ends[-1]} trajectories (PROTOCOL.md §1), found {n}; "
                    "is this the right file for this dataset?")


def _key(arrays: dict[str, np.ndarray], key: str, path: Path) -> np.ndarray:
    if key not in arrays:
        raise DataError(f"{path}: missing array '{key}' (found {sorted(arrays)}); "
                        "is this an upstream traj_data.npz?")
    return arrays[key]


def check_trajectory(x: np.ndarray, where: str, columns: int | tuple[int, ...],
                     w: int = WINDOW) -> np.ndarray:
    """Validate one raw trajectory: numeric, expected trailing shape, finite, >= 2w frames."""
    x = np.asarray(x)
    if x.dtype.kind not in "biuf":
        raise DataError(f"{where}: dtype {x.dtype} is not numeric")
    x = x.astype(np.float64, copy=False)
    want = (columns,) if isinstance(columns, int) else columns
    if x.ndim != 1 + len(want) or tuple(x.shape[1:]) != want:
        raise DataError(f"{where}: shape {x.shape}, expected (T, {', '.join(map(str, want))}); "
                        "check that the file matches the dataset's layout (`moveint data info`)")
    bad = ~np.isfinite(x.reshape(len(x), -1))
    if bad.any():
        frame, col = np.argwhere(bad)[0]
        raise DataError(f"{where}: non-finite value ({x.reshape(len(x), -1)[frame, col]}) at "
                        f"frame {frame}, column {col} ({int(bad.any(1).sum())} bad frames); "
                        "interpolate or drop those frames before training")
    if len(x) < 2 * w:
        raise DataError(f"{where}: {len(x)} frames, shorter than two windows (2 x {w}); "
                        f"it gives no (input, target) sample; remove it or record at least "
                        f"{2 * w} frames")
    return x


def _split_list(arrays: dict[str, np.ndarray], split: str, path: Path) -> list[np.ndarray]:
    data = _key(arrays, f"{split}_data", path)
    return list(data) if data.dtype == object else [data[i] for i in range(len(data))]


def nuisi_like(path: Path, arrays: dict[str, np.ndarray], split: str,
               robot: Callable[[np.ndarray], np.ndarray], rate_factor: float | None = None,
               ranges: tuple[int, ...] | None = None, columns: int = 18) -> list[Trajectory]:
    """Two-person skeleton files (NuiSI, Bütepage HHI): columns 0-8 person 1, 9-17 person 2.

    ``robot`` maps person 2's (T, 9) resampled positions to robot features. With
    ``rate_factor`` the positions are resampled first and velocities taken afterwards.
    """
    trajs = _split_list(arrays, split, path)
    if ranges is None:
        labels = np.asarray(_key(arrays, f"{split}_labels", path), dtype=np.float64).ravel()
        if len(labels) != len(trajs):
            raise DataError(f"{path}: {len(trajs)} trajectories but {len(labels)} labels")
        actions = labels.astype(int)
    else:
        labels = arrays.get(f"{split}_labels")
        onehot = list(labels) if labels is not None and labels.dtype == object else None
        actions = _actions_from_ranges(ranges, len(trajs), f"{path}[{split}_data]", onehot)
    out = []
    for i, (x, a) in enumerate(zip(trajs, actions, strict=True)):
        x = check_trajectory(x, f"{path}[{split}_data][{i}]", columns)
        if rate_factor is not None:
            x = resample(x, rate_factor)
            check_trajectory(x, f"{path}[{split}_data][{i}] after resampling", columns)
        out.append(Trajectory(human=with_velocity(x[:, :9]), robot=robot(x[:, 9:18]),
                              action=int(a), index=i, raw=x))
    return out


def partner_cartesian(p2: np.ndarray) -> np.ndarray:
    """Person 2 as the generated agent: ``[pos(9), vel(9)]``."""
    return with_velocity(p2)


def partner_pepper(p2: np.ndarray) -> np.ndarray:
    """Person 2 retargeted to Pepper's 4 right-arm angles (PROTOCOL.md §4)."""
    return pepper_right_arm(p2[:, 0:3], p2[:, 3:6], p2[:, 6:9])


def buetepage_yumi(path: Path, arrays: dict[str, np.ndarray], split: str) -> list[Trajectory]:
    """HRI-Yumi: human velocity at 100 Hz, then [pos, vel] and the 7 angles resampled together."""
    trajs = _split_list(arrays, split, path)
    actions = _actions_from_ranges(RANGES["buetepage_hr"][split], len(trajs),
                                   f"{path}[{split}_data]")
    out = []
    for i, (x, a) in enumerate(zip(trajs, actions, strict=True)):
        x = check_trajectory(x, f"{path}[{split}_data][{i}]", 16)
        both = resample(np.concatenate([with_velocity(x[:, :9]), x[:, 9:16]], axis=1), 0.2)
        check_trajectory(both, f"{path}[{split}_data][{i}] after resampling to 20 Hz", 25)
        out.append(Trajectory(human=both[:, :18], robot=both[:, 18:], action=int(a), index=i,
                              raw=x))
    return out


def handovers(path: Path, arrays: dict[str, np.ndarray], split: str) -> list[Trajectory]:
    """Handovers: giver = robot, receiver = human; 6 arm joints, every 4th frame (120 -> 30 Hz)."""
    data = _key(arrays, f"{split}_data", path)
    if data.ndim != 2 or data.shape[0] != 4:
        raise DataError(f"{path}[{split}_data]: shape {data.shape}, expected (4, N): giver, "
                        "receiver, object, phase labels")
    names = arrays.get("joints")
    names = tuple(str(j) for j in names) if names is not None else HANDOVER_JOINTS
    missing = [j for j in HANDOVER_USED if j not in names]
    if missing:
        raise DataError(f"{path}[joints]: missing {missing}; found {list(names)}")
    cols = [names.index(j) for j in HANDOVER_USED]
    actions = _actions_from_ranges(RANGES["alap"][split], data.shape[1], f"{path}[{split}_data]")
    out = []
    for i in range(data.shape[1]):
        where = f"{path}[{split}_data][:, {i}]"
        giver = check_trajectory(data[0, i], where + " (giver)", (len(names), 3))
        receiver = check_trajectory(data[1, i], where + " (receiver)", (len(names), 3))
        if len(giver) != len(receiver):
            raise DataError(f"{where}: giver has {len(giver)} frames, receiver {len(receiver)}")
        g = giver[::4, cols].reshape(-1, 18)
        r = receiver[::4, cols].reshape(-1, 18)
        check_trajectory(g, where + " after downsampling to 30 Hz", 18)
        out.append(Trajectory(human=with_velocity(r), robot=with_velocity(g),
                              action=int(actions[i]), index=i))
    return out
