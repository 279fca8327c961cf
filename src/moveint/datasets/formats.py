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
from moveint.errors import DataError, MoveintWarning, warn

# Upstream index ranges per action (PROTOCOL.md §1): trajectories are sorted by action. NuiSI
# files carry one label per trajectory, which the reader uses; its ranges are kept as the
# published counts (registry.published_counts).
RANGES = {
    "nuisi": {"train": (9, 17, 26, 33), "test": (3, 6, 9, 11)},
    "buetepage": {"train": (24, 54, 110, 149), "test": (7, 15, 29, 39)},
    "buetepage_hr": {"train": (8, 16, 24, 32), "test": (2, 4, 6, 9)},
    "alap": {"train": (105, 168), "test": (12, 24)},
}
# What each upstream file's arrays look like (PROTOCOL.md §1): columns per frame and the form of
# its labels, or the handover (4, N) layout. Trajectory counts alone do not tell a subset of one
# dataset from another dataset's file (registry._check_file).
LAYOUTS = {"nuisi": (18, "per trajectory"), "buetepage": (18, "per frame"),
           "buetepage_hr": (16, "per frame"), "alap": "handovers"}
HANDOVER_JOINTS = ("Hip", "Ab", "Chest", "Neck", "Head", "LShoulder", "LUArm", "LFArm", "LHand",
                   "RShoulder", "RUArm", "RFArm", "RHand")
HANDOVER_USED = ("LUArm", "LFArm", "LHand", "RUArm", "RFArm", "RHand")


def _labelled_actions(labels: np.ndarray | None, n: int, n_actions: int) -> np.ndarray | None:
    """Action id per trajectory from a file's own labels, or None where they cannot say.

    Accepts one id per trajectory (``(n,)`` numbers, as NuiSI stores them) or per-frame one-hot
    arrays ``(T_i, A + 1)`` (Bütepage; the last column is "not active"), where the most
    frequent labelled action counts.
    """
    if labels is None or len(labels) != n:
        return None
    if labels.dtype != object and labels.ndim == 1 and labels.dtype.kind in "biuf":
        ids = labels.astype(np.float64)
        whole = np.isfinite(ids).all() and (ids == np.round(ids)).all()
        in_range = ((0 <= ids) & (ids < n_actions)).all()
        return ids.astype(int) if whole and in_range else None
    out = []
    for o in labels:
        try:
            o = np.asarray(o).astype(np.float64)
        except (TypeError, ValueError):
            return None
        if o.ndim != 2 or o.shape[1] < n_actions:
            return None
        counts = o[:, :n_actions].sum(0)
        if not np.isfinite(counts).all() or counts.max() <= 0:
            return None
        out.append(int(np.argmax(counts)))
    return np.array(out)


def _actions(ends: tuple[int, ...], n: int, where: str,
             labels: np.ndarray | None = None, published: bool = False) -> np.ndarray:
    """Action id per trajectory.

    A file of the published size that is or may be the published one (``published``: its sha256
    is the registry's, or none is published) takes the published index ranges (PROTOCOL.md §1:
    trajectories sorted by action), which is what the protocol uses; labels that disagree are
    warned about. A file known to be another (its sha256 differs) takes its own labels where
    they are usable: a reordered or re-preprocessed file of the published size is grouped by
    what it says, not by where the published file had each action. Other sizes take the
    labels; without usable labels, a file of the published size takes the ranges.
    """
    own = _labelled_actions(labels, n, len(ends))
    ranged = (np.searchsorted(np.asarray(ends), np.arange(n), side="right") if n == ends[-1]
              else None)
    if published and ranged is not None:
        if own is not None and (own != ranged).any():
            warn(f"{where}: the file's labels of {int((own != ranged).sum())} of {n} "
                 "trajectories disagree with the published action order (PROTOCOL.md §1), "
                 "which is used. If the file was reordered or re-preprocessed, restore the "
                 "upstream order.", MoveintWarning)
        return ranged
    if own is not None:
        if ranged is not None and (own != ranged).any():
            warn(f"{where}: the file's labels put {int((own != ranged).sum())} of {n} "
                 "trajectories under other actions than the published order (PROTOCOL.md §1); "
                 "its labels are used (a reordered or re-preprocessed file).", MoveintWarning)
        return own
    if ranged is not None:
        return ranged
    raise DataError(f"{where}: expected {ends[-1]} trajectories (PROTOCOL.md §1), found {n}, "
                    "and no usable labels (one action id per trajectory, or per-frame one-hot "
                    "arrays) to tell their actions. For a subset, add its labels to the file "
                    f"(train_labels / test_labels: one id 0..{len(ends) - 1} per trajectory); "
                    "otherwise, is this the right file for this dataset?")


def _key(arrays: dict[str, np.ndarray], key: str, path: Path) -> np.ndarray:
    if key not in arrays:
        raise DataError(f"{path}: missing array '{key}' (found {sorted(arrays)}); "
                        "is this an upstream traj_data.npz?")
    return arrays[key]


def kept_frames(n: int, factor: float | None = None, stride: int | None = None) -> int:
    """Frames left of ``n`` recorded ones: ``floor(factor n)`` after resampling by ``factor``
    (PROTOCOL.md §2), ``ceil(n / stride)`` when every ``stride``-th frame is kept."""
    if stride is not None:
        return -(-n // stride)
    return n if factor is None else int(np.floor(factor * n))


def min_frames(w: int = WINDOW, factor: float | None = None, stride: int | None = None) -> int:
    """Fewest recorded frames that still give one sample (``2w`` kept frames, ``kept_frames``),
    e.g. 50 frames of a 100 Hz recording resampled to 20 Hz, 37 of 120 Hz taken every 4th."""
    if stride is not None:
        return stride * (2 * w - 1) + 1
    if factor is None:
        return 2 * w
    t = int(np.ceil(2 * w / factor))
    while int(np.floor(factor * (t - 1))) >= 2 * w:  # float rounding of 2w / factor
        t -= 1
    while int(np.floor(factor * t)) < 2 * w:
        t += 1
    return t


MAX_POSITION = 10.0  # m: a tracked joint farther from the origin is another unit (mm, cm)


def check_trajectory(x: np.ndarray, where: str, columns: int | tuple[int, ...],
                     w: int = WINDOW, factor: float | None = None,
                     stride: int | None = None, metres: int = 0) -> np.ndarray:
    """Validate one raw trajectory: numeric, expected trailing shape, finite, long enough for
    one sample (``2w`` frames, counted after resampling by ``factor`` or taking every
    ``stride``-th frame when given); its first ``metres`` columns are positions in metres,
    within ``MAX_POSITION`` of the origin."""
    try:
        x = np.asarray(x)
        if x.dtype == object:  # equal-length trajectories saved as one (N, T, D) object array
            x = x.astype(np.float64)
    except (TypeError, ValueError) as exc:  # ragged rows, strings, None
        raise DataError(f"{where}: not a numeric (T, ...) array ({exc})") from None
    if x.dtype.kind not in "biuf":
        raise DataError(f"{where}: dtype {x.dtype} is not numeric")
    x = x.astype(np.float64, copy=False)
    want = (columns,) if isinstance(columns, int) else columns
    if x.ndim != 1 + len(want) or tuple(x.shape[1:]) != want:
        raise DataError(f"{where}: shape {x.shape}, expected (T, {', '.join(map(str, want))}); "
                        "check that the file matches the dataset's layout (`moveint data info`)")
    flat = x.reshape(len(x), int(np.prod(want)))  # (T, D); T may be 0
    bad = ~np.isfinite(flat)
    if bad.any():
        frame, col = np.argwhere(bad)[0]
        raise DataError(f"{where}: non-finite value ({flat[frame, col]}) at "
                        f"frame {frame}, column {col} ({int(bad.any(1).sum())} bad frames); "
                        "interpolate or drop those frames before training")
    if metres and len(x) and (far := float(np.abs(flat[:, :metres]).max())) > MAX_POSITION:
        raise DataError(f"{where}: a position is {far:.4g} from the origin; the file's positions "
                        f"are metres, and more than {MAX_POSITION:g} m is another unit "
                        "(millimetres?). Convert the file to metres, or use the upstream file "
                        "(`moveint data download`)")
    need = min_frames(w, factor, stride)
    if len(x) < need:
        after = ("" if factor is None and stride is None
                 else f" ({kept_frames(len(x), factor, stride)} after resampling)")
        raise DataError(f"{where}: {len(x)} frames{after}, shorter than two windows "
                        f"(2 x {w}); it gives no (input, target) sample; remove it or record "
                        f"at least {need} frames")
    return x


def _split_list(arrays: dict[str, np.ndarray], split: str, path: Path) -> list[np.ndarray]:
    data = _key(arrays, f"{split}_data", path)
    return list(data) if data.dtype == object else [data[i] for i in range(len(data))]


def nuisi_like(path: Path, arrays: dict[str, np.ndarray], split: str,
               robot: Callable[[np.ndarray], np.ndarray], rate_factor: float | None = None,
               ranges: tuple[int, ...] | None = None, columns: int = 18,
               published: bool = False) -> list[Trajectory]:
    """Two-person skeleton files (NuiSI, Bütepage HHI): columns 0-8 person 1, 9-17 person 2.

    ``robot`` maps person 2's (T, 9) resampled positions to robot features. With
    ``rate_factor`` the positions are resampled first and velocities taken afterwards.
    """
    trajs = _split_list(arrays, split, path)
    if ranges is None:
        raw = _key(arrays, f"{split}_labels", path)
        try:  # per-frame label arrays (Bütepage's one-hot) do not convert: another dataset's file
            labels = np.asarray(raw, dtype=np.float64).ravel()
        except (TypeError, ValueError):
            raise DataError(f"{path}[{split}_labels]: expected one action id per trajectory "
                            f"(NuiSI layout), found {len(raw)} per-frame or non-numeric arrays; "
                            "is this the right file for this dataset?") from None
        if len(labels) != len(trajs):
            raise DataError(f"{path}: {len(trajs)} trajectories but {len(labels)} labels")
        if not np.array_equal(labels, np.round(labels)):
            k = int(np.flatnonzero(labels != np.round(labels))[0])
            raise DataError(f"{path}[{split}_labels][{k}] = {labels[k]}: an action id must be a "
                            "whole number")
        actions = labels.astype(int)
    else:
        actions = _actions(ranges, len(trajs), f"{path}[{split}_data]",
                           arrays.get(f"{split}_labels"), published)
    out = []
    for i, (x, a) in enumerate(zip(trajs, actions, strict=True)):
        rec = check_trajectory(x, f"{path}[{split}_data][{i}]", columns, factor=rate_factor,
                               metres=columns)
        x = rec if rate_factor is None else resample(rec, rate_factor)
        # raw: the recording at its own rate (what `moveint play --feed source` streams)
        out.append(Trajectory(human=with_velocity(x[:, :9]), robot=robot(x[:, 9:18]),
                              action=int(a), index=i, raw=rec))
    return out


def partner_cartesian(p2: np.ndarray) -> np.ndarray:
    """Person 2 as the generated agent: ``[pos(9), vel(9)]``."""
    return with_velocity(p2)


def partner_pepper(p2: np.ndarray) -> np.ndarray:
    """Person 2 retargeted to Pepper's 4 right-arm angles (PROTOCOL.md §4)."""
    return pepper_right_arm(p2[:, 0:3], p2[:, 3:6], p2[:, 6:9])


def buetepage_yumi(path: Path, arrays: dict[str, np.ndarray], split: str,
                   published: bool = False) -> list[Trajectory]:
    """HRI-Yumi: human velocity at 100 Hz, then [pos, vel] and the 7 angles resampled together."""
    trajs = _split_list(arrays, split, path)
    actions = _actions(RANGES["buetepage_hr"][split], len(trajs), f"{path}[{split}_data]",
                       arrays.get(f"{split}_labels"), published)
    out = []
    for i, (x, a) in enumerate(zip(trajs, actions, strict=True)):
        x = check_trajectory(x, f"{path}[{split}_data][{i}]", 16, factor=0.2, metres=9)
        both = resample(np.concatenate([with_velocity(x[:, :9]), x[:, 9:16]], axis=1), 0.2)
        out.append(Trajectory(human=both[:, :18], robot=both[:, 18:], action=int(a), index=i,
                              raw=x))
    return out


def handovers(path: Path, arrays: dict[str, np.ndarray], split: str,
              published: bool = False) -> list[Trajectory]:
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
    actions = _actions(RANGES["alap"][split], data.shape[1], f"{path}[{split}_data]",
                       arrays.get(f"{split}_labels"), published)  # a subset may add one id each
    out = []
    for i in range(data.shape[1]):
        where = f"{path}[{split}_data][:, {i}]"
        giver = check_trajectory(data[0, i], where + " (giver)", (len(names), 3), stride=4,
                                 metres=3 * len(names))
        receiver = check_trajectory(data[1, i], where + " (receiver)", (len(names), 3), stride=4,
                                    metres=3 * len(names))
        if len(giver) != len(receiver):
            raise DataError(f"{where}: giver has {len(giver)} frames, receiver {len(receiver)}")
        g = giver[::4, cols].reshape(-1, 18)
        r = receiver[::4, cols].reshape(-1, 18)
        out.append(Trajectory(human=with_velocity(r), robot=with_velocity(g),
                              action=int(actions[i]), index=i))
    return out
