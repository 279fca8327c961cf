"""What a stream of observations must look like for a dataset: layout, rates, velocity units.

Training features (PROTOCOL.md §2) use velocity = first difference in *per-frame* units of one
specific rate, which is not always the model's rate:

=================  ==========  ==============  ================================================
dataset            model rate  velocity rate   how the training velocity was made
=================  ==========  ==============  ================================================
nuisi-*            30 Hz       30 Hz           difference of consecutive 30 Hz frames
buetepage-hhi /    20 Hz       20 Hz           positions resampled 100 -> 20 Hz, then differenced
buetepage-pepper
buetepage-yumi     20 Hz       100 Hz          differenced at 100 Hz, then [pos, vel] resampled
handover-hhi       30 Hz       30 Hz           every 4th 120 Hz frame, then differenced
synthetic          30 Hz       30 Hz           as NuiSI
=================  ==========  ==============  ================================================

``RateConvention`` turns this into what the runtime does for a given input rate (see
``docs/runtime.md``).
"""

from __future__ import annotations

import json
import math
import os
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path

import numpy as np

from moveint.datasets.base import DatasetInfo
from moveint.datasets.retarget import PEPPER_JOINTS
from moveint.errors import ConfigError, DataError, MoveintWarning, warn

# Pepper's right-arm joint limits (rad), in the order of PEPPER_JOINTS (Aldebaran/SoftBank
# Pepper joint table): RShoulderPitch, RShoulderRoll, RElbowYaw, RElbowRoll.
PEPPER_RIGHT_ARM_LIMITS: dict[str, tuple[float, float]] = {
    "RShoulderPitch": (-2.0857, 2.0857),
    "RShoulderRoll": (-1.5620, -0.0087),
    "RElbowYaw": (-2.0857, 2.0857),
    "RElbowRoll": (0.0087, 1.5620),
}


# input rates within 1 % of the model's are taken frame for frame (no resampling)
SAME_RATE = 0.01


class ObservationError(DataError):
    """An observation does not have the layout the policy was trained on."""


@dataclass(frozen=True)
class RateConvention:
    """How frames fed at ``input_rate`` become the model's ``[pos, vel]`` frames.

    * ``velocity_stage == "model"``: positions are resampled to ``model_rate`` (identity when the
      rates are equal), velocity is their first difference there (the training features' recipe).
    * ``velocity_stage == "input"`` (HRI-Yumi): velocity is the first difference at
      ``input_rate`` times ``velocity_scale = input_rate / velocity_rate`` (per-frame units of
      the 100 Hz recording), then ``[pos, vel]`` are resampled to ``model_rate``; at 20 Hz the
      scaled 20 Hz difference approximates it.

    Training resampled each whole recording of T frames with the step (T-1)/(floor(0.2 T)-1)
    (about 5.06 input frames, PROTOCOL.md §2); a live stream cannot know T and uses the nominal
    step (5 at 100 -> 20 Hz). Only a replay with ``offline_resample_step(T, ...)`` reproduces the
    training features bit for bit (docs/runtime.md has the measured difference).
    """

    model_rate: float
    velocity_rate: float
    velocity_stage: str  # "model" | "input"
    input_rate: float
    # Resampling step in input frames per model frame: model frame i sits at input time
    # i * num / den (linear interpolation between input frames, as transforms.resample).
    step_num: int
    step_den: int

    @property
    def step(self) -> float:
        return self.step_num / self.step_den

    @property
    def velocity_scale(self) -> float:
        """Factor applied to a first difference taken at the velocity stage's rate."""
        rate = self.input_rate if self.velocity_stage == "input" else self.model_rate
        return rate / self.velocity_rate

    @property
    def resampling(self) -> bool:
        return self.step_num != self.step_den

    def describe(self) -> str:
        rs = self.resampling
        if self.velocity_stage == "input":
            stage = (f"velocity = first difference at the input rate x {self.velocity_scale:g} "
                     f"({self.velocity_rate:g} Hz per-frame units)"
                     + (", then [pos, vel] resampled" if rs else ""))
        else:
            stage = ("positions resampled, then " if rs else "") + \
                "velocity = first difference at the model rate"
        return (f"input {self.input_rate:g} Hz -> model {self.model_rate:g} Hz (step "
                f"{self.step:g} input frames); {stage}")


def velocity_rate(info: DatasetInfo) -> float:
    """The rate whose per-frame differences the training velocities are (table above)."""
    return info.source_rate if info.velocity_before_resampling else info.sample_rate


def rate_convention(info: DatasetInfo, input_rate: float | None = None,
                    resample_step: float | tuple[int, int] | None = None) -> RateConvention:
    """The convention for frames fed at ``input_rate`` Hz (default: the model's rate).

    ``resample_step`` overrides the input frames per model frame; ``(T - 1, floor(f T) - 1)``
    reproduces the offline resampling of a recorded trajectory of T frames exactly (see
    ``offline_resample_step``).
    """
    model_rate = float(info.sample_rate)
    rate = model_rate if input_rate is None else float(input_rate)
    if not math.isfinite(rate) or rate <= 0:
        raise ConfigError(f"input_rate must be a positive frame rate in Hz, got {input_rate!r}")
    if resample_step is None and abs(rate / model_rate - 1) <= SAME_RATE:
        num = den = 1  # e.g. a 29.97 Hz (NTSC) camera for a 30 Hz model: one frame per frame
    elif resample_step is None:
        frac = Fraction(rate / model_rate).limit_denominator(10_000)
        num, den = frac.numerator, frac.denominator
    elif isinstance(resample_step, tuple):
        num, den = int(resample_step[0]), int(resample_step[1])
    else:
        frac = Fraction(float(resample_step)).limit_denominator(1_000_000)
        num, den = frac.numerator, frac.denominator
    if den <= 0 or num < den:
        raise ConfigError(
            f"{info.name}: input at {rate:g} Hz is slower than the model's {model_rate:g} Hz "
            f"(step {num}/{den} < 1); feed frames at {model_rate:g} Hz or faster (e.g. "
            f"{info.source_rate:g} Hz, the recording rate), or, if the tracker cannot, train on "
            f"demonstrations recorded (or resampled) at {rate:g} Hz")
    stage = "input" if info.velocity_before_resampling else "model"
    return RateConvention(model_rate, velocity_rate(info), stage, rate, num, den)


def offline_resample_step(source_frames: int, factor: float) -> tuple[int, int]:
    """Resampling step of ``transforms.resample`` for a ``source_frames`` recording: (T-1, n-1)."""
    n = int(np.floor(factor * source_frames))
    if n < 2:
        raise ValueError(f"{source_frames} frames resample to {n} < 2 frames")
    return source_frames - 1, n - 1


def position_layout(info: DatasetInfo) -> tuple[str, ...]:
    """The observation layout: the position columns of the human's per-frame features."""
    half = len(info.human_layout) // 2
    pos = info.human_layout[:half]
    if any(".v" in name for name in pos) or len(info.human_layout) != 2 * half:
        raise DataError(f"{info.name}: human layout {info.human_layout} is not [pos, vel]")
    return pos


def default_limits(info: DatasetInfo) -> tuple[np.ndarray, np.ndarray] | None:
    """Joint limits (lower, upper) per robot feature: Pepper's table for Pepper datasets."""
    if tuple(info.robot_layout) == PEPPER_JOINTS:
        lo = np.array([PEPPER_RIGHT_ARM_LIMITS[j][0] for j in PEPPER_JOINTS])
        hi = np.array([PEPPER_RIGHT_ARM_LIMITS[j][1] for j in PEPPER_JOINTS])
        return lo, hi
    return None


# The run's own joint limits (written by ``save_limits`` / ``moveint export --limits``): the
# default of every backend of ``ReactivePolicy.from_run`` and of the export.
LIMITS_FILE = "limits.json"


def limits_json(names: tuple[str, ...], lims: tuple[np.ndarray, np.ndarray] | None) -> str:
    """{joint: [lo, hi]} with null for an unbounded side (JSON has no infinity); "null" without
    limits, so the text is always valid JSON."""
    if lims is None:
        return "null"
    lo, hi = ([float(v) if np.isfinite(v) else None for v in a] for a in lims)
    return json.dumps({n: [a, b] for n, a, b in zip(names, lo, hi, strict=True)})


def is_default(limits: object) -> bool:
    """Whether ``limits`` asks for the default ("default"; an array never does)."""
    return isinstance(limits, str) and limits == "default"


def run_limits(run_dir: str | os.PathLike, info: DatasetInfo | None = None) -> object:
    """The limits stored with the run (``LIMITS_FILE``; None: stored as 'no limits'), or
    "default" (the dataset's table, e.g. Pepper's) when the run stores none. With ``info`` the
    contents are checked too: a hand-edited file's errors name it."""
    path = Path(run_dir) / LIMITS_FILE
    if not path.is_file():
        return "default"
    try:
        value = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise ConfigError(f"{path}: not readable JSON ({exc}); write it again with "
                          "moveint.runtime.save_limits(run, limits), or delete it") from exc
    if value is not None and not isinstance(value, dict):
        raise ConfigError(f"{path}: expected {{joint: [lo, hi]}} or null, found {value!r}; "
                          "write it again with moveint.runtime.save_limits(run, limits)")
    if value is not None:
        value = {k: tuple(v) if isinstance(v, list) else v for k, v in value.items()}
    if info is not None:
        try:
            with warnings.catch_warnings():  # a doubtful bound is said where the limits are used
                warnings.simplefilter("ignore", MoveintWarning)
                parse_limits(value, info)
        except ConfigError as exc:
            raise ConfigError(f"{path}: {exc}. Write it again with "
                              "moveint.runtime.save_limits(run, limits) (JSON has no inf: null "
                              "leaves a side unbounded)") from None
    return value


def save_limits(run_dir: str | os.PathLike, limits: object,
                info: DatasetInfo | None = None) -> Path:
    """Store ``limits`` (any ``PolicyOptions.limits`` form, checked against the run's robot
    layout) with the run: the default of every backend of ``ReactivePolicy.from_run`` and of
    ``moveint export`` from then on. None stores "no limits"; returns the file."""
    if info is None:
        from moveint.datasets import registry
        from moveint.runtime.weights import read_config

        info = registry.info_for_run(read_config(run_dir))
    return write_limits(run_dir, info, parse_limits(limits, info))


def write_limits(run_dir: str | os.PathLike, info: DatasetInfo,
                 lims: tuple[np.ndarray, np.ndarray] | None) -> Path:
    """``save_limits`` for limits already parsed (``parse_limits``)."""
    table = default_limits(info)
    if table is not None and lims is not None:  # e.g. one Pepper joint given: the rest free
        freed = [n for n, lo, hi, tlo, thi in zip(info.robot_layout, *lims, *table, strict=True)
                 if (np.isinf(lo) and np.isfinite(tlo)) or (np.isinf(hi) and np.isfinite(thi))]
        if freed:
            warn(f"{info.name}: the stored limits leave {', '.join(freed)} unbounded on a side "
                 "the robot's table bounds (a joint not given is unbounded); give them too, "
                 "e.g. from PEPPER_RIGHT_ARM_LIMITS", MoveintWarning)
    path = Path(run_dir) / LIMITS_FILE
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(limits_json(tuple(info.robot_layout), lims) + "\n")
    os.replace(tmp, path)
    return path


def parse_limits(limits: object, info: DatasetInfo) -> tuple[np.ndarray, np.ndarray] | None:
    """``None`` / ``"default"`` / ``{joint: (lo, hi)}`` / ``(lo, hi)`` (numbers or one per joint)
    -> (lo, hi) arrays; anything else, NaN or lo > hi raises ``ConfigError`` naming the fix.

    -inf / inf (or None in a dict entry) leave a side unbounded.
    """
    names = tuple(info.robot_layout)
    form = (f"give 'default', None, {{joint: (lo, hi)}} with joints of {', '.join(names)}, or "
            f"(lo, hi) with a number or {len(names)} numbers each (-inf / inf: unbounded)")
    if limits is None:
        return None
    if isinstance(limits, str):
        if limits != "default":
            raise ConfigError(f"limits={limits!r}: {form}")
        return default_limits(info)
    if isinstance(limits, Mapping):
        unknown = sorted(set(limits) - set(names), key=str)
        if unknown:
            raise ConfigError(f"limits for unknown joint(s) {unknown}: {info.name} commands "
                              f"{', '.join(names)}")
        pairs = []
        for n in names:
            pair = limits.get(n, (None, None))
            if isinstance(pair, str) or not isinstance(pair, Sequence | np.ndarray) or len(pair) != 2:
                raise ConfigError(f"limits[{n!r}] = {pair!r}: must be a pair (lo, hi)")
            pairs.append([_bound(pair[0], -np.inf, f"limits[{n!r}][0]"),
                          _bound(pair[1], np.inf, f"limits[{n!r}][1]")])
        lo, hi = np.array(pairs, dtype=np.float64).T.copy()
    else:
        try:
            lo_, hi_ = limits  # type: ignore[misc]
            scalar = np.size(lo_) == 1 and np.size(hi_) == 1  # one box for every entry
            lo = np.broadcast_to(np.asarray(lo_, np.float64), (len(names),)).copy()
            hi = np.broadcast_to(np.asarray(hi_, np.float64), (len(names),)).copy()
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"limits={limits!r}: {form}") from exc
        if scalar and info.robot_is_cartesian:  # a workspace box bounds the points, not the
            vel = np.array([n.rsplit(".", 1)[-1] in ("vx", "vy", "vz") for n in names])
            lo[vel], hi[vel] = -np.inf, np.inf  # velocities that are part of the command
    if np.isnan(lo).any() or np.isnan(hi).any():
        raise ConfigError(f"limits={limits!r} contain NaN; {form}")
    if np.any(lo > hi):
        bad = [n for n, a, b in zip(names, lo, hi, strict=True) if a > b]
        raise ConfigError(f"limits={limits!r}: lower > upper for {bad}")
    bounds = np.abs(np.concatenate([lo, hi]))
    # 10 rad: more than a turn and a half (a UR arm's +-2 pi is real; degrees are >= 90 or so)
    if info.robot_units == "rad" and (far := bounds[np.isfinite(bounds)]).size and far.max() > 10:
        warn(f"limits={limits!r}: bounds up to {far.max():g} for {info.name}, whose "
             "commands are radians (more than a turn and a half): degrees? Convert them "
             "with np.radians", MoveintWarning)
    return lo, hi


def _bound(v: object, default: float, where: str) -> float:
    if v is None:
        return default
    try:
        if isinstance(v, str | bool):
            raise TypeError
        return float(v)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise ConfigError(f"{where} = {v!r}: must be a number (or None / inf for no bound)") from None
