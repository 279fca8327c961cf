"""From a tracker skeleton to the dataset's body-frame arm positions, frame fixed at the start.

Convention (matching the training data, PROTOCOL.md §1):

* axes: y = horizontal direction from the right to the left shoulder, z = ``up`` (the tracker's
  vertical, default +z; use (0, 1, 0) for y-up cameras such as Kinect / Nuitrack), x = y × z
  (forward, out of the chest). Right-handed, metres.
* origin: ``"shoulder_midpoint"`` (NuiSI, synthetic: the body midline at shoulder height, so the
  right shoulder rests near (0, -0.17, 0)) or ``"right_shoulder"`` (Bütepage data: positions
  relative to the right shoulder).
* the frame is computed once, from the first frame that enters the stream after ``reset()``
  (after start detection, the last still frame), and then held fixed for the interaction, as
  the upstream preprocessing does.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from moveint.runtime.conventions import ObservationError

JOINTS = ("right_shoulder", "right_elbow", "right_wrist", "left_shoulder")


def default_origin(dataset: str) -> str:
    return "right_shoulder" if dataset.startswith("buetepage") else "shoulder_midpoint"


@dataclass
class BodyFrame:
    """Body-frame normalisation of a tracker skeleton (see the module docstring)."""

    origin: str = "shoulder_midpoint"  # or "right_shoulder"
    up: tuple[float, float, float] = (0.0, 0.0, 1.0)  # tracker vertical
    scale: float = 1.0  # tracker units -> metres (e.g. 0.001 for millimetres)

    def __post_init__(self) -> None:
        if self.origin not in ("shoulder_midpoint", "right_shoulder"):
            raise ValueError(f"origin '{self.origin}': use 'shoulder_midpoint' or 'right_shoulder'")
        up = np.asarray(self.up, np.float64)
        if up.shape != (3,) or not np.linalg.norm(up) > 0:
            raise ValueError(f"up must be a non-zero 3-vector, got {self.up!r}")
        self._up = up / np.linalg.norm(up)
        self.reset()

    def reset(self) -> None:
        self.rotation: np.ndarray | None = None  # (3, 3) rows = body x, y, z in tracker coords
        self.offset: np.ndarray | None = None  # (3,) origin in tracker coords

    @property
    def fixed(self) -> bool:
        return self.rotation is not None

    def fix(self, joints: np.ndarray) -> None:
        """Compute the frame from ``joints`` (4, 3): right shoulder, elbow, wrist, left shoulder."""
        rs, ls = joints[0] * self.scale, joints[3] * self.scale
        across = ls - rs
        y = across - (across @ self._up) * self._up  # horizontal right -> left
        if np.linalg.norm(y) < 1e-6:
            raise ObservationError("skeleton: the shoulders are vertically aligned or coincide; "
                                   "cannot fix a body frame (check `up` and the joint names)")
        y /= np.linalg.norm(y)
        z = self._up
        x = np.cross(y, z)
        self.rotation = np.stack([x, y, z])
        self.offset = rs if self.origin == "right_shoulder" else 0.5 * (rs + ls)

    def apply(self, joints: np.ndarray) -> np.ndarray:
        """(4, 3) tracker joints -> (9,) right shoulder, elbow, wrist in the body frame."""
        assert self.rotation is not None and self.offset is not None
        return ((joints[:3] * self.scale - self.offset) @ self.rotation.T).ravel()


_NOT_NUMBERS = frozenset({bool, np.bool_, str, bytes})
_NESTED = frozenset({list, tuple, np.ndarray})  # rows given as lists or arrays (a bool array too)


def numbers(v: object) -> np.ndarray:
    """``v`` as a new float64 ndarray (always a copy: a caller's buffer, memoryview or
    ``array.array`` is reused for the next frame). Text and booleans are refused with
    ``TypeError``: numpy would parse ``"0.1"`` and read ``True`` as 1.0, and neither is a
    tracked position."""
    if type(v) is np.ndarray and v.dtype.kind in "fiu":  # the streaming fast path
        return v.astype(np.float64)
    if isinstance(v, str | bytes):
        raise TypeError(f"{v!r:.40} is text")
    if isinstance(v, np.ma.MaskedArray):  # masked (untracked) entries: NaN, a held frame
        return np.ma.filled(v.astype(np.float64), np.nan)
    if isinstance(v, list | tuple):  # numpy turns [True, 0.1] into [1.0, 0.1]
        kinds = set(map(type, v))
        if kinds & _NESTED:  # (joints, 3) as rows: look at the elements
            items = np.asarray(v, dtype=object).reshape(-1)
            kinds = set(map(type, items))
            if np.ndarray in kinds and any(isinstance(x, np.ndarray) and x.dtype.kind in "USb"
                                           for x in items):  # 0-d or ragged arrays as elements
                raise TypeError(f"{v!r:.40} holds text or booleans, not numbers")
        if kinds & _NOT_NUMBERS:
            raise TypeError(f"{v!r:.40} holds text or booleans, not numbers")
    raw = np.asarray(v)
    if raw.dtype.kind in "USb" or (raw.dtype.kind == "O" and any(
            isinstance(x, str | bytes | bool | np.bool_) for x in raw.reshape(-1))):
        raise TypeError(f"{v!r:.40} holds text or booleans, not numbers")
    if isinstance(v, list | tuple):  # converted into new memory already
        return raw.astype(np.float64, copy=False)
    return np.array(raw, dtype=np.float64)  # a copy, and a plain ndarray (not a subclass)


def skeleton_array(joints: Mapping[str, Sequence[float]] | np.ndarray | None,
                   names: Sequence[str] = JOINTS) -> np.ndarray | None:
    """A skeleton as (4, 3) float64 in ``JOINTS`` order; None when any joint is missing.

    ``joints`` is a mapping joint name -> (x, y, z) or None (untracked; extra joints are
    ignored) or an array (4, 3) already in ``JOINTS`` order.
    """
    if joints is None:
        return None
    if isinstance(joints, Mapping):
        missing = [n for n in names if n not in joints]
        if missing:
            raise ObservationError(f"skeleton lacks joints {missing} (needs {list(names)}; got "
                                   f"{sorted(joints)[:8]}); map your tracker's joint names, and "
                                   "pass None as a joint's value when it is not tracked")
        if any(joints[n] is None for n in names):
            return None
        try:
            arr = np.array([numbers(joints[n]).reshape(-1) for n in names])
        except (TypeError, ValueError) as exc:
            raise ObservationError(f"skeleton joints must be (x, y, z) numbers: {exc}") from None
    else:
        try:
            arr = numbers(joints)
        except (TypeError, ValueError) as exc:
            raise ObservationError(f"skeleton must be numbers: {exc}") from None
    if arr.shape != (len(names), 3):
        raise ObservationError(f"skeleton must give (x, y, z) for {list(names)}; got shape "
                               f"{arr.shape}")
    return arr
