"""Your own demonstrations: one pickle-free ``.npz`` that every command takes as ``--dataset``.

You record, per demonstration, the tracked 3D positions of the human's joints and the robot's
side frame by frame with it: joint angles (``robot_kind="joints"``) or 3D points
(``"cartesian"``, e.g. a second person). moveint then builds the features exactly as for the
registered datasets: human ``[positions, velocities]`` with the velocity taken as the first
difference per frame (so the runtime can rebuild it from a live tracker), the robot's angles as
they are, or its points as ``[positions, velocities]``.

File layout (format ``moveint-demos/1``; every entry is a plain numeric or string array):

* ``__meta__``: a JSON string: format, name, action names, human joint names, robot joint
  names, robot kind, sample rate, units;
* ``{split}/actions``: (n,) int, the action id of each trajectory of ``split`` (train, test);
* ``{split}/{i}/human``: (T_i, 3 Jh) positions, ``{split}/{i}/robot``: (T_i, Jr) angles or
  (T_i, 3 Jr) positions, frame-aligned.

The Table II measure follows the robot kind: for ``joints`` the squared error is averaged over
the angles (as for Pepper and YuMi); for ``cartesian`` each window is viewed as points
(positions and velocities) whose squared distances are averaged and reported x100, as for the
human-human rows.
"""

from __future__ import annotations

import json
import math
import numbers
import os
from collections.abc import Sequence
from dataclasses import asdict
from pathlib import Path

import numpy as np

from moveint.datasets.base import DatasetInfo, Trajectory
from moveint.datasets.formats import MAX_POSITION, check_trajectory
from moveint.datasets.transforms import with_velocity
from moveint.datasets.windowing import WINDOW
from moveint.errors import DataError, MoveintWarning, warn

FORMAT = "moveint-demos/1"
SPLITS = ("train", "test")
ROBOT_KINDS = ("joints", "cartesian")

Demo = tuple[np.ndarray, np.ndarray, int | str]  # (human (T, 3 Jh), robot (T, Dr), action)


def is_demos_path(name: str | os.PathLike) -> bool:
    """True for a path to a ``.npz`` file (as opposed to a registered dataset name)."""
    return str(name).lower().endswith(".npz")


def _points(agent: str, joints: Sequence[str]) -> tuple[str, ...]:
    """``agent.joint.c`` names of ``[positions, velocities]`` (the registered datasets' scheme)."""
    pos = [f"{agent}.{j}.{c}" for j in joints for c in "xyz"]
    return tuple(pos + [f"{agent}.{j}.v{c}" for j in joints for c in "xyz"])


def _raw_columns(meta: dict) -> tuple[int, int]:
    """Columns of the recorded human and robot arrays."""
    n_r = len(meta["robot_joints"]) * (3 if meta["robot_kind"] == "cartesian" else 1)
    return 3 * len(meta["human_joints"]), n_r


def _info(meta: dict, path: Path | None) -> DatasetInfo:
    if meta.get("human_units") in ("mm", "cm"):  # written before save_demos converted them
        warn(f"{path}: human positions are labelled {meta['human_units']!r} and stored "
             "unconverted (a file written before moveint converted them to metres); "
             "the runtime takes metres. Re-write it with save_demos(..., human_units="
             f"{meta['human_units']!r}) (or `moveint data from-csv --human-units "
             f"{meta['human_units']}`) to convert.", MoveintWarning)
    if meta["robot_kind"] == "joints":
        robot_layout = tuple(f"robot.{j}" for j in meta["robot_joints"])
        err = dict(error_groups=len(robot_layout), error_coords=1, error_scale=1.0,
                   error_unit=f"({meta['robot_units']})^2", robot_is_cartesian=False)
    else:
        robot_layout = _points("robot", meta["robot_joints"])
        err = dict(error_groups=len(robot_layout) // 3, error_coords=3, error_scale=100.0,
                   error_unit=f"x100 ({meta['robot_units']})^2", robot_is_cartesian=True)
    return DatasetInfo(
        name=meta["name"], description=meta.get("description") or "own demonstrations",
        action_names=tuple(meta["action_names"]), sample_rate=float(meta["sample_rate"]),
        source_rate=float(meta["sample_rate"]), human_layout=_points("human", meta["human_joints"]),
        robot_layout=robot_layout, human_units=f"{meta['human_units']} (pos), per frame (vel)",
        robot_units=meta["robot_units"], file=None if path is None else str(path),
        source=f"own demonstrations ({FORMAT})", window=int(meta.get("window", WINDOW)), **err)


def _check_meta(meta: dict, where: str) -> None:
    from moveint.datasets.registry import names  # the registry imports this module

    if meta.get("format") != FORMAT:
        raise DataError(f"{where}: format {meta.get('format')!r}, expected '{FORMAT}' (write the "
                        "file with moveint.datasets.save_demos)")
    if not str(meta.get("name", "")).strip():
        raise DataError(f"{where}: the dataset needs a name")
    if meta["name"] in names():
        raise DataError(f"{where}: name '{meta['name']}' is a registered dataset; give your "
                        "demonstrations their own name")
    if meta.get("robot_kind") not in ROBOT_KINDS:
        raise DataError(f"{where}: robot_kind {meta.get('robot_kind')!r}; use one of {ROBOT_KINDS}")
    for key in ("action_names", "human_joints", "robot_joints"):
        value = meta.get(key)
        if isinstance(value, str) or not isinstance(value, (list, tuple)):
            raise DataError(f"{where}: '{key}' must be a list of names, not {value!r} (e.g. "
                            f"{key}=[{value!r}] for a single one)")
        if not value:
            raise DataError(f"{where}: '{key}' is empty")
        if not all(isinstance(v, str) and v.strip() for v in value):
            raise DataError(f"{where}: '{key}' must hold non-empty strings, got {value!r}")
        if len(set(value)) != len(value):
            dup = sorted({v for v in value if value.count(v) > 1})
            raise DataError(f"{where}: '{key}' names {dup} more than once")
    window = meta.get("window", WINDOW)
    if isinstance(window, bool) or not isinstance(window, int) or window < 1:
        raise DataError(f"{where}: window must be a whole number of frames >= 1, not {window!r}")
    rate = float(meta.get("sample_rate", 0))
    if not (math.isfinite(rate) and rate > 0):
        raise DataError(f"{where}: sample_rate must be a finite number of Hz > 0, not "
                        f"{meta.get('sample_rate')}")


# position units save_demos converts to metres (human joints; a cartesian robot's points)
HUMAN_SCALE = {"m": 1.0, "cm": 0.01, "mm": 0.001}
ANGLE_SCALE = {"rad": 1.0, "deg": math.pi / 180}  # a joint robot's angles -> radians
_UNIT_NAMES = {"meter": "m", "metre": "m", "centimeter": "cm", "centimetre": "cm",
               "millimeter": "mm", "millimetre": "mm", "degree": "deg", "radian": "rad", "°": "deg"}


def _unit(name: str) -> str:
    """"metres", "Degrees", "rads", ... as the short names the tables above use (others unchanged)."""
    key = str(name).strip().lower()
    for k in (key, key.removesuffix("s")):  # a plural: "degs", "cms"
        if k in HUMAN_SCALE or k in ANGLE_SCALE:
            return k
        if k in _UNIT_NAMES:
            return _UNIT_NAMES[k]
    return name
MAX_ANGLE = 2 * math.pi  # rad: beyond a full turn a demonstration is likely in degrees


def save_demos(path: str | os.PathLike, name: str, train: Sequence[Demo], test: Sequence[Demo], *,
               action_names: Sequence[str], human_joints: Sequence[str],
               robot_joints: Sequence[str], sample_rate: float, robot_kind: str = "joints",
               human_units: str = "m", robot_units: str | None = None, description: str = "",
               window: int = WINDOW, sources: dict[str, Sequence[str]] | None = None) -> Path:
    """Write demonstrations as a ``moveint-demos/1`` file; returns its path.

    Each demo is ``(human, robot, action)``: ``human`` (T, 3 len(human_joints)) the tracked x, y, z
    of each human joint in order; ``robot`` (T, len(robot_joints)) angles, or for
    ``robot_kind="cartesian"`` (T, 3 len(robot_joints)) points; ``action`` a name or an id.
    Both agents are sampled together at ``sample_rate``. ``human_units`` "mm" or "cm" are
    converted to metres (what the model and the runtime take); positions farther than 10 m
    from the origin are refused as another unit. ``robot_units`` defaults to "rad" for
    joints and "m" for cartesian robots. Every demo is checked here (numeric,
    finite, the declared columns, equal lengths, at least two windows), so a bad recording is
    reported when it is saved, not in the middle of training. The test split is what
    ``moveint evaluate`` scores; training never reads it. ``sources`` (split -> one name per
    demo, e.g. the recording's file) names a bad demo in the error instead of its index.
    """
    path = Path(path)
    if not is_demos_path(path):
        raise DataError(f"{path}: the file name must end in .npz")
    if path.is_dir():
        raise DataError(f"{path}: is a directory; give a file name ending in .npz")
    if robot_units is None:
        robot_units = "m" if robot_kind == "cartesian" else "rad"
    human_units, robot_units = _unit(human_units), _unit(robot_units)
    # a cartesian robot's points are positions like the human's (the measure is x100 m^2); a
    # joint robot's angles in degrees are converted to radians; other units are kept as given
    r_scales = HUMAN_SCALE if robot_kind == "cartesian" else ANGLE_SCALE
    if robot_kind == "cartesian" and robot_units not in HUMAN_SCALE:
        raise DataError(f"{path}: robot_units={robot_units!r} for a cartesian robot; its points "
                        f"must be one of {', '.join(HUMAN_SCALE)} (stored in metres)")
    r_given = robot_units
    if robot_units in r_scales:
        r_scale, robot_units = r_scales[robot_units], "m" if robot_kind == "cartesian" else "rad"
    else:  # e.g. a prismatic axis in m: kept, but not checked
        r_scale = 1.0
        warn(f"{path}: robot_units={robot_units!r} is not one of {', '.join(r_scales)}; the robot "
             "values are stored as given, unconverted and without the degrees check",
             MoveintWarning)
    if human_units not in HUMAN_SCALE:
        raise DataError(f"{path}: human_units={human_units!r}; the human joints' positions must "
                        f"be one of {', '.join(HUMAN_SCALE)} (stored in metres, which the model "
                        "and the runtime take)")
    scale, given = HUMAN_SCALE[human_units], human_units
    human_units = "m"
    meta = {"format": FORMAT, "name": name, "description": description,
            "action_names": _names(action_names), "human_joints": _names(human_joints),
            "robot_joints": _names(robot_joints), "robot_kind": robot_kind,
            "sample_rate": float(sample_rate), "human_units": human_units,
            "robot_units": robot_units,
            "window": int(window) if isinstance(window, numbers.Integral) else window,
            **({"human_units_given": given} if given != "m" else {}),
            **({"robot_units_given": r_given} if r_given != robot_units else {})}
    _check_meta(meta, str(path))
    # at save time only: files written before this check still load
    nm = str(name)
    if any(c in nm for c in "/\\:") or nm.startswith(".") or any(ord(c) < 32 for c in nm):
        raise DataError(f"{path}: name {name!r} cannot name a folder (it names the run "
                        "directories of reproduce / compare): no '/', '\\', ':', control "
                        "characters or leading '.'")
    n_h, n_r = _raw_columns(meta)
    arrays: dict[str, np.ndarray] = {"__meta__": np.array(json.dumps(meta))}
    for split, split_demos in (("train", train), ("test", test)):
        if isinstance(split_demos, np.ndarray) and split_demos.dtype != object:
            raise DataError(f"{path}: {split} must be a list of (human, robot, action) "
                            f"demonstrations, not one array of shape {split_demos.shape}")
        if len(split_demos) == 0:
            raise DataError(f"{path}: the {split} split is empty; give at least one demonstration")
        actions = []
        for i, demo in enumerate(split_demos):
            where = (str(sources[split][i]) if sources and split in sources
                     else f"{path}: {split} demonstration {i}")
            if isinstance(demo, (str, bytes)) or len(demo) != 3:
                raise DataError(f"{where}: expected a (human, robot, action) triple, got "
                                f"{type(demo).__name__} of length {len(demo)}")
            human, robot, action = demo
            h, r = _check_pair(human, robot, n_h, n_r, window, where)
            h = h * scale if scale != 1.0 else h
            _check_positions(h, "a human position", "positions", "human_units", given, where)
            r = r * r_scale if r_scale != 1.0 else r
            _check_robot_range(r, robot_kind, robot_units, r_given, where)
            actions.append(_action_id(action, meta["action_names"], where))
            arrays[f"{split}/{i}/human"], arrays[f"{split}/{i}/robot"] = h, r
        arrays[f"{split}/actions"] = np.asarray(actions, dtype=np.int64)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp.npz")  # written whole, then renamed: never half a file
    try:
        np.savez_compressed(tmp, **arrays)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path


def _check_positions(x: np.ndarray, what: str, plural: str, option: str, given: str,
                     where: str) -> None:
    """Refuse positions farther than MAX_POSITION from the origin: another unit than ``given``."""
    if (far := float(np.abs(x).max())) > MAX_POSITION:
        raise DataError(f"{where}: {what} is {far:.4g} m from the origin (more than "
                        f"{MAX_POSITION:g} m), read as {given}: are the {plural} millimetres or "
                        f"centimetres? Pass {option}='mm' / 'cm' (--{option.replace('_', '-')}) "
                        f"to convert them{' to metres' if option == 'human_units' else ''}")


def _check_robot_range(r: np.ndarray, kind: str, units: str, given: str, where: str) -> None:
    """Refuse a cartesian robot farther than MAX_POSITION; warn about angles beyond a turn."""
    if kind == "cartesian":
        _check_positions(r, "a robot point", "points", "robot_units", given, where)
    if kind == "joints" and units == "rad" and (far := float(np.abs(r).max())) > MAX_ANGLE:
        warn(f"{where}: a robot angle is {far:.4g} rad (more than a full turn), read as "
             f"{given}: if the angles are degrees, pass robot_units='deg' "
             "(--robot-units deg) to convert them", MoveintWarning)


def _names(v: Sequence[str]) -> Sequence[str]:
    """A list of the names; a bare string stays as it is, for _check_meta to refuse."""
    return v if isinstance(v, str) else list(v)


def _check_pair(human: np.ndarray, robot: np.ndarray, n_h: int, n_r: int, window: int,
                where: str) -> tuple[np.ndarray, np.ndarray]:
    h = check_trajectory(human, f"{where} (human, x y z per joint)", n_h, window)
    r = check_trajectory(robot, f"{where} (robot)", n_r, window)
    if len(h) != len(r):
        raise DataError(f"{where}: human has {len(h)} frames but robot {len(r)}; the two agents "
                        "must be sampled together, frame by frame")
    return h, r


def _action_id(action: int | str, names: list[str], where: str) -> int:
    if isinstance(action, str):
        if action not in names:
            raise DataError(f"{where}: action '{action}' is not one of {names}")
        return names.index(action)
    number = np.asarray(action)
    if number.shape != () or number.dtype.kind not in "biuf" or number.dtype.kind == "b" \
            or not np.isfinite(number) or number != np.round(number):
        raise DataError(f"{where}: action {action!r} is neither one of {names} nor a whole "
                        f"number 0..{len(names) - 1}")
    a = int(number)
    if not 0 <= a < len(names):
        raise DataError(f"{where}: action id {a} outside 0..{len(names) - 1} ({names})")
    return a


def _entry(arrays: dict[str, np.ndarray], key: str, path: Path) -> np.ndarray:
    if key not in arrays:
        raise DataError(f"{path}: missing entry '{key}'; the file is incomplete (write it again "
                        "with moveint.datasets.save_demos)")
    return arrays[key]


def parse_info(arrays: dict[str, np.ndarray], path: Path) -> DatasetInfo:
    """The ``DatasetInfo`` of a demos file's arrays (its ``__meta__``; no trajectory is built)."""
    if "__meta__" not in arrays:
        raise DataError(f"{path}: not a moveint demonstrations file (no '__meta__' entry); "
                        "registered datasets are passed by name (`moveint data list`)")
    meta = json.loads(str(arrays["__meta__"]))
    _check_meta(meta, str(path))
    return _info(meta, path)


def trajectories(arrays: dict[str, np.ndarray], info: DatasetInfo, split: str, path: Path
                 ) -> list[Trajectory]:
    """One split of a demos file's arrays, checked, with the features built."""
    if split not in SPLITS:
        raise DataError(f"unknown split '{split}' for '{path}'; use one of {SPLITS}")
    n_h = len(info.human_layout) // 2  # the stored human arrays are the positions only
    n_r = len(info.robot_layout) // (2 if info.robot_is_cartesian else 1)
    out = []
    for i, a in enumerate(np.asarray(_entry(arrays, f"{split}/actions", path)).ravel()):
        where = f"{path}[{split}/{i}]"
        h, r = _check_pair(_entry(arrays, f"{split}/{i}/human", path),
                           _entry(arrays, f"{split}/{i}/robot", path), n_h, n_r, info.window, where)
        robot = with_velocity(r) if info.robot_is_cartesian else r.copy()  # r may be the cached array
        out.append(Trajectory(human=with_velocity(h), robot=robot,
                              action=_action_id(int(a), list(info.action_names), where), index=i,
                              raw=np.concatenate([h, r], axis=1)))
    return out


def info_to_dict(info: DatasetInfo) -> dict:
    """JSON-able ``DatasetInfo`` (stored next to runs trained on own demonstrations)."""
    return asdict(info)


def info_from_dict(d: dict) -> DatasetInfo:
    tuples = ("action_names", "human_layout", "robot_layout")
    return DatasetInfo(**{k: tuple(v) if k in tuples else v for k, v in d.items()})
