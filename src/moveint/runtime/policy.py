"""``ReactivePolicy``: MoVEInt as a per-frame robot controller.

>>> policy = ReactivePolicy.from_run("runs/nuisi-pepper", backend="numba")   # doctest: +SKIP
>>> for obs in tracker:               # 9 values: right shoulder, elbow, wrist xyz (body frame)
...     res = policy.step(obs)        # None / NaN frames are held, never crash
...     if res.command is not None:
...         robot.send(res.command)   # 4 Pepper angles, clamped to the joint limits

Per frame ``step`` computes the velocity (first difference, 0 on the first frame, in the
training data's per-frame units; see ``conventions.RateConvention``), keeps the last w = 5
frames ``[pos, vel]``, carries the GRU state and decodes the predicted next w robot frames. The
command is the first predicted frame. The stream, its rates, gaps and options are described in
``docs/runtime.md``.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from moveint.datasets import registry
from moveint.datasets.base import DatasetInfo
from moveint.datasets.formats import MAX_POSITION
from moveint.errors import CheckpointError, ConfigError, MoveintWarning, warn
from moveint.runtime.conventions import (
    LIMITS_FILE,
    SAME_RATE,
    ObservationError,
    RateConvention,
    is_default,
    parse_limits,
    position_layout,
    rate_convention,
    run_limits,
)
from moveint.runtime.fastops import all_finite, max_joint_step, post_command
from moveint.runtime.features import FeatureStream
from moveint.runtime.plausibility import (
    CHECK_FRAMES,
    ConventionWarning,
    convention_mismatch,
    usable_stats,
)
from moveint.runtime.skeleton import BodyFrame, default_origin, numbers, skeleton_array

BACKENDS = ("auto", "numba", "numpy", "torch", "onnx")
CLOCK_GAIN = 0.05  # share of each stamp's offset from the frame clock that the clock follows
STALE_FRAMES = 3  # frames in a row stamped before the previous frame: the clock stepped back
RATE_FRAMES = 30  # stamped intervals per interaction whose median is compared with input_rate
# median interval * input_rate outside this: TimingWarning. Wide, because a median of 30
# jittered intervals is only good to a few per cent; between about 2.5 % and 10 % off, the frame
# clock slips now and then (a refused frame or a filled one) without a warning
RATE_TOLERANCE = (0.9, 1.1)


class TimingWarning(MoveintWarning):
    """Frame stamps do not fit ``input_rate`` (another rate, or not seconds)."""


class StepFunction(Protocol):
    """window (I,) float64, h (H,) float64 -> out (D + N D + N + H,) float64, a new array:
    [robot (D), components (N, D), alpha (N), h_new (H)] (read by ``StepResult``)."""

    name: str
    hidden_size: int

    def __call__(self, x: np.ndarray, h: np.ndarray) -> np.ndarray: ...


@dataclass(slots=True)
class StepResult:
    """What one ``step`` returns. Arrays are float64 and read-only; ``R`` robot features per
    frame, ``w`` frames, ``N`` mixture components. The prediction arrays (``window``, ``alpha``,
    ...) are views of the latest model output, made when accessed; they are None before the
    first prediction and repeat the last prediction on frames without a new one."""

    command: np.ndarray | None  # (R,) to send: first predicted frame after smoothing/rate/clamp
    status: str  # "waiting" | "warming_up" | "ok" | "held"
    started: bool  # the interaction started (start detection passed)
    warming_up: bool  # fewer than w model frames seen since the start
    held: bool  # this frame was missing / not finite (or the model output was): command held
    updated: bool  # a new prediction was made on this frame
    frame: int  # 0-based index of this observation since reset() (frame 59 is the 60th)
    steps: int  # model steps since reset(); the latest prediction is window steps - 1
    filled: int = 0  # missing frames filled by interpolation before this one
    restarted: bool = False  # a gap longer than max_gap restarted the window on this frame
    clamped: bool = False  # the command hit a joint limit
    rate_limited: bool = False  # the command change was limited by max_delta
    reason: str = ""  # why it was held: "missing", "non-finite", "jump", "rejected",
    # "dropped (stamp)", "model output non-finite"
    out: np.ndarray | None = field(default=None, repr=False)  # raw model output (see StepFunction)
    dims: tuple[int, ...] = field(default=(), repr=False)  # w, R, N, then split offsets

    @property
    def window(self) -> np.ndarray | None:
        """(w, R) the predicted next w robot frames (model output)."""
        return None if self.out is None else self.out[:self.dims[3]].reshape(self.dims[:2])

    @property
    def raw_command(self) -> np.ndarray | None:
        """(R,) the model's first predicted frame (before smoothing / rate limit / clamping)."""
        return None if self.out is None else self.out[:self.dims[1]]

    @property
    def alpha(self) -> np.ndarray | None:
        """(N,) mixture weights."""
        return None if self.out is None else self.out[self.dims[4]:self.dims[5]]

    @property
    def component_windows(self) -> np.ndarray | None:
        """(N, w, R) each mixture component's decoded window."""
        if self.out is None:
            return None
        w, r, n, a, b, _ = self.dims
        return self.out[a:b].reshape(n, w, r)

    @property
    def components(self) -> np.ndarray | None:
        """(N, R) each mixture component's decoded command (its first frame)."""
        cw = self.component_windows
        return None if cw is None else cw[:, 0]


@dataclass
class PolicyOptions:
    """Optional behaviour of ``ReactivePolicy``, given to ``from_run`` as keywords.

    On by default: the joint limits, the unit and convention checks, gap handling
    (``max_gap``) and the glitch guard (``max_speed``); off: start detection, smoothing, the rate
    limit. See docs/runtime.md for each.

    Checked on creation: a value of the wrong kind (NaN, negative, non-integer count) raises
    ``ConfigError`` naming the option and the expected form.
    """

    input_rate: float | None = None  # Hz of the frames fed to step(); default: the model's rate
    resample_step: float | tuple[int, int] | None = None  # input frames per model frame override
    start_threshold: float | None = None  # m: wait until a joint moved this far from frame 0
    smoothing: float = 0.0  # exponential smoothing of the command: c = s c_prev + (1 - s) raw
    # "default": in from_run the run's stored limits (save_limits / export --limits), else the
    # dataset's table (Pepper's for Pepper); None; {joint: (lo, hi)}; (lo, hi)
    limits: Any = "default"
    max_delta: float | Sequence[float] | None = None  # max command change per model step
    # the same limit per second (command units / s, e.g. a joint's rad/s): max_delta =
    # max_velocity / model rate, since the command changes once per model step (for HRI-Yumi's
    # 20 Hz model fed at 100 Hz, every 5th frame); give one of the two
    max_velocity: float | Sequence[float] | None = None
    max_gap: int = 5  # missing input frames filled by interpolation; longer gaps restart
    # m/s: a frame whose joint moved faster than this since the last good frame is a tracker
    # glitch (sentinel, unit slip) and is held like a missing one; None: no check. The recorded
    # NuiSI partners reach 20 m/s in tracker spikes the model was trained with, so the default
    # only catches gross glitches.
    max_speed: float | None = 50.0
    initial_command: Sequence[float] | None = None  # command before the first prediction
    body_frame: BodyFrame | None = None  # for step_skeleton (default: the dataset's convention)
    check_units: bool = True  # refuse a first frame farther than 10 m from the origin (mm?)
    # warn (ConventionWarning) when an interaction's first frames sit far from the training
    # positions (axes, mirror, joint order, units, origin; runtime.plausibility)
    check_convention: bool = True

    def __post_init__(self) -> None:
        """Refuse a value that would silently misbehave (NaN passes every comparison)."""
        if self.input_rate is not None and not _positive(self.input_rate):
            raise ConfigError(f"input_rate={self.input_rate!r}: must be a finite frame rate > 0 Hz "
                              "(or None for the model's rate)")
        rs = self.resample_step
        if isinstance(rs, tuple):
            if (len(rs) != 2 or not all(_integer(v) for v in rs) or rs[1] <= 0
                    or rs[0] < rs[1]):
                raise ConfigError(f"resample_step={rs!r}: a tuple must be two integers (num, den) "
                                  "with num >= den > 0 input frames per model frame, e.g. "
                                  "offline_resample_step(T, 0.2)")
        elif rs is not None and not (_positive(rs) and rs >= 1):
            raise ConfigError(f"resample_step={rs!r}: must be a finite number >= 1 of input frames "
                              "per model frame, a tuple (num, den), or None")
        if self.start_threshold is not None and not (_finite(self.start_threshold)
                                                     and self.start_threshold >= 0):
            raise ConfigError(f"start_threshold={self.start_threshold!r}: must be a finite "
                              "distance >= 0 m, or None to start on the first frame")
        if not (_finite(self.smoothing) and 0.0 <= self.smoothing < 1.0):
            raise ConfigError(f"smoothing={self.smoothing!r}: must be a number in [0, 1) "
                              "(0 = off)")
        if self.max_delta is not None and self.max_velocity is not None:
            raise ConfigError(f"max_delta={self.max_delta!r} and max_velocity="
                              f"{self.max_velocity!r}: give one (max_delta per model step, "
                              "max_velocity per second)")
        for name, per in (("max_delta", "model step"), ("max_velocity", "second")):
            value = getattr(self, name)
            if value is None:
                continue
            try:
                md = numbers(value)
            except (TypeError, ValueError):
                md = np.full(1, np.nan)
            # 0 would freeze the command; +inf lifts the limit for that joint
            if md.ndim > 1 or md.size == 0 or not (md > 0).all():
                raise ConfigError(f"{name}={value!r}: must be > 0 (a number or one per joint, "
                                  f"command units per {per}; inf = no limit for that joint), or "
                                  "None to switch the rate limit off")
        if self.max_speed is not None and not _positive(self.max_speed):
            raise ConfigError(f"max_speed={self.max_speed!r}: must be a finite speed > 0 m/s, or "
                              "None to accept any jump between frames")
        if not _integer(self.max_gap) or self.max_gap < 0:
            raise ConfigError(f"max_gap={self.max_gap!r}: must be a whole number >= 0 of missing "
                              "input frames (0 restarts the window on every gap)")
        if self.body_frame is not None and not isinstance(self.body_frame, BodyFrame):
            raise ConfigError(f"body_frame={self.body_frame!r}: must be a "
                              "moveint.runtime.BodyFrame or None")
        for name in ("check_units", "check_convention"):
            if not isinstance(getattr(self, name), bool | np.bool_):
                raise ConfigError(f"{name}={getattr(self, name)!r}: must be True or False")


def _same_limits(a: tuple[np.ndarray, np.ndarray] | None,
                 b: tuple[np.ndarray, np.ndarray] | None) -> bool:
    if a is None or b is None:
        return a is b
    return all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))


def _finite(v: object) -> bool:
    return isinstance(v, int | float | np.integer | np.floating) and not isinstance(v, bool) \
        and math.isfinite(v)


def _positive(v: object) -> bool:
    return _finite(v) and v > 0  # type: ignore[operator]


def _integer(v: object) -> bool:
    return isinstance(v, int | np.integer) and not isinstance(v, bool)


def _make_backend(name: str, run: Path, weights: str, onnx_path: str | os.PathLike | None
                  ) -> tuple[StepFunction, dict[str, Any]]:
    from moveint.runtime import kernels
    from moveint.runtime.weights import load_policy_weights

    if name not in BACKENDS:
        raise ValueError(f"unknown backend '{name}'; choose one of {', '.join(BACKENDS)}")
    if name == "auto":
        name = "numba" if kernels.HAVE_NUMBA else "numpy"
    if name == "torch":
        from moveint.runtime.torch_step import TorchStep
        from moveint.training.moveint_method import load_model

        model, cfg = load_model(run, weights)
        return TorchStep(model), cfg
    if name == "onnx":
        from moveint.runtime.export import ONNX_FILE, OnnxStep, check_onnx_for_run

        path = Path(onnx_path) if onnx_path is not None else run / ONNX_FILE
        step = OnnxStep(path, run=run)
        return step, check_onnx_for_run(step, run, path)
    w, cfg = load_policy_weights(run, weights)
    return (kernels.NumbaStep(w) if name == "numba" else kernels.NumpyStep(w)), cfg


class ReactivePolicy:
    """Streaming MoVEInt controller for one robot; not thread-safe (one loop drives it)."""

    def __init__(self, model: StepFunction, info: DatasetInfo, model_cfg: Mapping[str, Any],
                 options: PolicyOptions | None = None,
                 observation_stats: Mapping[str, Any] | None = None) -> None:
        self.model, self.info = model, info
        # training positions' mean / std (config.json "observation_stats"); None: no check
        self.observation_stats = observation_stats
        self.convention_note: str | None = None  # set when the convention check fires
        self.options = opts = options or PolicyOptions()
        self.window = int(model_cfg.get("window", info.window))
        if (model_cfg["input_dim"], model_cfg["target_dim"]) != (info.input_dim, info.target_dim):
            raise CheckpointError(f"model {model_cfg['input_dim']}->{model_cfg['target_dim']} does "
                                  f"not fit '{info.name}' ({info.input_dim}->{info.target_dim})")
        self.layout: tuple[str, ...] = position_layout(info)  # what step() takes
        self.robot_layout: tuple[str, ...] = tuple(info.robot_layout)  # what a command holds
        self.n_pos, self.frame_dim = len(self.layout), len(self.robot_layout)
        self.convention: RateConvention = rate_convention(info, opts.input_rate, opts.resample_step)
        self.limits = parse_limits(opts.limits, info)
        self.max_delta: np.ndarray | None = None
        if opts.max_delta is not None:
            self.max_delta = self._vector(opts.max_delta, "max_delta", scalar_ok=True)
        elif opts.max_velocity is not None:  # per second -> per model step
            self.max_delta = (self._vector(opts.max_velocity, "max_velocity", scalar_ok=True)
                              / self.convention.model_rate)
        self.initial_command, initial_clamped = (
            (None, False) if opts.initial_command is None else
            self._command_arg(opts.initial_command, "initial_command", " (it is sent before the "
                              "first prediction)"))
        # a caller-given command that clamping changed: flagged while it is the one held
        self._clamped_given = self.initial_command if initial_clamped else None
        self.body_frame = (dataclasses.replace(opts.body_frame) if opts.body_frame is not None
                           else BodyFrame(origin=default_origin(info.name)))  # own copy: state
        # own demonstrations: no default BodyFrame is theirs (step_skeleton refuses without one)
        self._skeleton_frame_unknown = (opts.body_frame is None
                                        and info.name not in registry.names())
        self._stream = FeatureStream(self.convention, self.n_pos, self.window, opts.max_gap)
        # the largest joint displacement of one input frame that is not a glitch
        self._guard = opts.max_speed is not None
        self._max_jump = (math.inf if opts.max_speed is None else
                          opts.max_speed / self.convention.input_rate)
        self._period = 1.0 / self.convention.input_rate  # s between input frames
        self._cmd: np.ndarray | None = None  # the command sent (held), read-only
        self._h0 = np.zeros(model.hidden_size)
        self._h0.flags.writeable = False
        d, self.num_components = info.target_dim, int(model_cfg["num_components"])
        n = self.num_components
        out = model(np.zeros(info.input_dim), self._h0)  # compile / warm the backend now
        if out.shape != (d + n * d + n + model.hidden_size,):
            raise CheckpointError(f"backend {model.name} returned {out.shape} values, expected "
                                  f"{d + n * d + n + model.hidden_size} for {info.name}")
        empty = np.zeros(0)
        self._max_delta = empty if self.max_delta is None else self.max_delta
        self._warned_first = False  # the unlimited-first-command warning (once)
        self._lo, self._hi = (empty, empty) if self.limits is None else self.limits
        self._post = bool(opts.smoothing or self.max_delta is not None or self.limits is not None)
        self._warm_helpers(out)
        self._split = (d, d + n * d, d + n * d + n)
        self._dims = (self.window, self.frame_dim, n, *self._split)
        self._shape = (self.n_pos,)
        if observation_stats is not None and opts.check_convention:
            why = usable_stats(observation_stats, self.n_pos)
            if why is not None:  # say so now, not on frame 30 of the first interaction
                warn(f"{info.name}: the run's observation_stats cannot be used ({why}); "
                     "the convention check is off", ConventionWarning)
                self.observation_stats = None
        self.reset()

    @classmethod
    def from_run(cls, run_dir: str | os.PathLike, backend: str = "auto", *,
                 weights: str = "model.safetensors", onnx_path: str | os.PathLike | None = None,
                 **options: Any) -> ReactivePolicy:
        """A policy from a run directory; ``options`` are ``PolicyOptions`` fields.

        ``backend``: "auto" (numba, else numpy), "numba", "numpy" (no PyTorch needed for either),
        "torch" (eager PyTorch, float32) or "onnx" (onnxruntime on ``RUN_DIR/model.onnx`` or
        ``onnx_path``, made by ``moveint export``).
        """
        known = {f.name for f in dataclasses.fields(PolicyOptions)}
        unknown = sorted(set(options) - known)
        if unknown:
            raise ConfigError(f"unknown ReactivePolicy option(s) {unknown}; options: "
                              f"{', '.join(sorted(known))}")
        run = Path(run_dir)
        opts = PolicyOptions(**options)
        step, cfg = _make_backend(backend, run, weights, onnx_path)
        info = registry.info_for_run(cfg)
        exported = getattr(step, "metadata", {}).get("moveint.limits")  # an ONNX file's
        given = not is_default(opts.limits)
        # save_limits / export --limits; "default" when none stored (not read when given)
        stored = "default" if given else run_limits(run, info)
        if not given:  # the run's stored limits, else those the ONNX file was exported with,
            # else the dataset's table
            use = stored if stored != "default" or exported is None else json.loads(exported)
            opts = dataclasses.replace(opts, limits=use)
        policy = cls(step, info, cfg["model"], opts, cfg.get("observation_stats"))
        if exported is not None and (given or stored != "default"):
            with warnings.catch_warnings():  # the file's limits were checked when exported
                warnings.simplefilter("ignore", MoveintWarning)
                file_limits = parse_limits(json.loads(exported), info)
            if not _same_limits(policy.limits, file_limits):
                source = (f"limits={opts.limits!r} was given" if given else
                          f"the run stores {opts.limits!r} ({run / LIMITS_FILE})")
                warn(f"{onnx_path or run}: exported with limits {exported}, but {source}: the "
                     "policy clamps to those (it post-processes robot[0], not the file's "
                     "command); export again for a file whose command agrees", MoveintWarning)
        return policy

    # -- state ---------------------------------------------------------------------------------
    def reset(self, command: Sequence[float] | None = None) -> None:
        """Start a new interaction: empty window, zero GRU state, start detection re-armed.

        The command is held across the reset: until the new interaction's first prediction
        ``command`` stays the last command sent (``initial_command`` before any), and with
        ``max_delta`` or ``smoothing`` the first new command moves from it. ``command``: the
        robot's current command (e.g. its joint angles now) to hold and move from instead.
        """
        if command is not None:
            self._cmd, clamped = self._command_arg(command, "reset(command=...)")
            self._clamped_given = self._cmd if clamped else None
        elif self._cmd is None:
            self._cmd = self.initial_command
        self._stream.reset()
        self.body_frame.reset()
        self._h = self._h0
        self._frame = -1
        self._steps = 0
        self._started = self.options.start_threshold is None
        self._ref: np.ndarray | None = None  # start detection: first frame's joint positions
        self._pre: np.ndarray | None = None  # the last frame before the start
        self._fresh = True  # the next frame is the stream's first (units check, body frame)
        self._last: np.ndarray | None = None  # the latest model output (read-only)
        self._held_reason = ""
        self._stamp: float | None = None  # the previous frame's capture time (step(stamp=))
        self._received: float | None = None  # the previous stamp given (also of a dropped frame)
        self._stale = 0  # frames in a row stamped well before the previous frame
        self._intervals: list[float] | None = []  # stamped intervals for the rate check
        self.timing_note: str | None = None  # set when the stamps do not fit input_rate
        self.convention_note = None
        check = self.options.check_convention and self.observation_stats is not None
        self._seen: list[np.ndarray] | None = [] if check else None  # frames for the check

    @property
    def hidden_state(self) -> np.ndarray:
        """The GRU state (H,) (read-only; zeros after reset)."""
        return self._h

    @property
    def backend(self) -> str:
        return self.model.name

    # -- per frame -----------------------------------------------------------------------------
    def step(self, obs: Sequence[float] | np.ndarray | None, stamp: float | None = None
             ) -> StepResult:
        """One observation: ``len(self.layout)`` positions (m, dataset body frame) or None.

        Accepts a sequence, a numpy array (also ``(joints, 3)``) or a torch tensor (detached).
        A frame that raises ``ObservationError`` for its shape or content has already been
        counted as a missing frame, like None: a loop that catches the error and goes on keeps
        its time base (the gap is filled from the next good frame). A first frame refused as
        millimetres (``check_units``) starts nothing; the next frame is checked again.

        ``stamp``: the frame's capture time in seconds (any monotonic clock; give it for every
        frame or for none). Frames a tracker dropped without sending None are then found: an
        interval of k frame periods at ``input_rate`` (rounded: an interval within half a
        period of nominal counts as one frame) counts k - 1 missing frames before this one,
        exactly as if None had been sent.
        """
        self._catch_up(stamp)
        self._frame += 1
        if obs is None:
            return self._missing("missing")
        if not isinstance(obs, np.ndarray) and hasattr(obs, "detach") and hasattr(obs, "cpu"):
            obs = obs.detach().cpu().numpy()  # a torch tensor (maybe requiring grad / on a GPU)
        try:
            pos = numbers(obs)  # a copy: callers may reuse their buffer
        except (TypeError, ValueError, RuntimeError) as exc:
            raise self._reject(f"observation {obs!r:.60} is not numeric; {self._expect()}"
                               ) from exc
        if pos.shape != self._shape:
            if pos.size != self.n_pos or pos.ndim > 2:
                raise self._reject(f"observation has shape {pos.shape}; {self._expect()}")
            pos = pos.reshape(self.n_pos)
        if not all_finite(pos):
            return self._missing("non-finite")
        return self._ingest(pos, pos, None)

    def step_skeleton(self, joints: Mapping[str, Sequence[float] | None] | np.ndarray | None,
                      stamp: float | None = None) -> StepResult:
        """One tracker skeleton (``skeleton.JOINTS`` -> xyz) normalised by ``body_frame``.

        As in ``step``, a skeleton that raises ``ObservationError`` counts as a missing frame,
        and ``stamp`` (seconds) finds frames the tracker dropped silently.
        """
        if self.n_pos != 9:
            raise ObservationError(f"{self.info.name}: step_skeleton supports the right-arm "
                                   f"layout (9 positions); this dataset takes {self.n_pos}")
        if self._skeleton_frame_unknown:
            # own demonstrations are in the frame they were recorded in, with their own joints:
            # a NuiSI-like body frame by default would feed the model another convention
            raise ConfigError(
                f"{self.info.name}: step_skeleton normalises a tracker skeleton with a BodyFrame "
                "(NuiSI's by default), but own demonstrations are in the frame they were "
                f"recorded in, with the joints "
                f"{', '.join(dict.fromkeys(n.rsplit('.', 1)[0] for n in self.layout))}. Use step() with "
                "positions in that frame; or, if the demonstrations were made through a "
                "BodyFrame, pass that one: from_run(run, body_frame=BodyFrame(...)).")
        self._catch_up(stamp)
        self._frame += 1
        try:
            arr = skeleton_array(joints)
        except ObservationError as exc:
            raise self._reject(str(exc)) from exc
        if arr is None:
            return self._missing("missing")
        if not np.isfinite(arr).all():
            return self._missing("non-finite")
        return self._ingest(arr[:3].ravel() * self.body_frame.scale, arr, self.body_frame)

    def _catch_up(self, stamp: float | None) -> None:
        """Count the frames missed since the previous stamp (see ``step``) as missing.

        Gaps are counted against a frame clock, not against the previous stamp, so capture
        jitter averages out (a late frame followed by an early one is two frames): the clock
        advances one period of ``input_rate`` per frame and follows each stamp by
        ``CLOCK_GAIN``. A camera up to about 2.5 % off ``input_rate`` stays in step; more than
        10 % off, ``_check_rate`` warns; in between the clock slips now and then.
        """
        if stamp is None:
            if self._stamp is not None:
                raise ObservationError("stamp=None after stamped frames; give every frame its "
                                       "capture time, or none (reset() starts over)")
            return
        try:
            t = float(stamp)
        except (TypeError, ValueError):
            t = math.nan
        if not math.isfinite(t):
            raise ObservationError(f"stamp={stamp!r}: must be a finite time in seconds")
        rate, gap, period = self.convention.input_rate, self.options.max_gap, self._period
        if self._stamp is None:
            if self._frame >= 0:  # frames of this interaction came without stamps
                raise ObservationError("a stamp after unstamped frames; give every frame its "
                                       "capture time, or none (reset() starts over)")
            self._stamp = self._received = t
            self._clock = t
            return
        self._check_rate(t - self._received)  # type: ignore[operator]
        self._received = t
        slots = round((t - self._clock) / period)  # frame periods since the previous frame
        if slots <= 0:
            if t >= self._stamp - (gap + 1) / rate:
                self._stale = 0
                where = (f"{1e3 * (self._stamp - t):.1f} ms before the previous frame's "
                         f"{self._stamp!r} s: an out-of-order frame" if t < self._stamp else
                         f"{1e3 * (t - self._stamp):.1f} ms after the previous frame's "
                         f"{self._stamp!r} s, within half a frame period ({1e3 / rate:.1f} ms at "
                         f"input_rate {rate:g} Hz) of its slot: a repeated frame")
                raise ObservationError(
                    f"stamp {t!r} s is {where}, or frames faster than input_rate. It was dropped "
                    "(not counted as a missing frame: its slot is taken)")
            self._stale += 1
            if self._stale < STALE_FRAMES:
                raise ObservationError(
                    f"stamp {t!r} s is {self._stamp - t:.4g} s before the previous frame's "
                    f"{self._stamp!r} s: a stale frame, dropped. If the clock stepped back, the "
                    f"window restarts after {STALE_FRAMES} such frames in a row")
            # the clock stepped back (several frames agree): a new time base from here
            warn(f"{self.info.name}: stamps are {self._stamp - t:.4g} s before the "
                 f"previous frame's {self._stamp!r} s for {STALE_FRAMES} frames: the "
                 "clock stepped back, so the window restarts on this frame (reset() at "
                 "the start of every interaction avoids this)", TimingWarning)
            self._stream.interrupt()
            self._stamp = t
            self._clock = t
            return
        self._stale = 0
        missed = slots - 1
        # past max_gap + 1 missed frames the window restarts anyway: no need to loop on
        counted = min(missed, gap + 1)
        for _ in range(counted):
            self._frame += 1
            self._missing("dropped (stamp)")
        self._frame += max(0, missed - counted)
        self._stamp = t
        if missed > gap:
            self._clock = t  # the window restarts: a new time base
        else:
            self._clock += slots * period
            self._clock += CLOCK_GAIN * (t - self._clock)

    def _check_rate(self, interval: float) -> None:
        """Once per interaction: warn when the median of its first stamped intervals does not
        fit ``input_rate`` (another rate, or stamps in milliseconds / nanoseconds)."""
        seen = self._intervals
        if seen is None:
            return
        seen.append(interval)
        if len(seen) < RATE_FRAMES:
            return
        self._intervals = None
        rate = self.convention.input_rate
        median = float(np.median(seen))
        if RATE_TOLERANCE[0] <= median * rate <= RATE_TOLERANCE[1]:
            return
        model = self.convention.model_rate
        if median * rate > 100:
            fix = (" Stamps must be seconds: divide milliseconds by 1e3, microseconds by 1e6, "
                   "nanoseconds by 1e9.")
        elif 1 / median < model * (1 - SAME_RATE):  # input_rate cannot be below the model's
            fix = (f" {1 / median:.4g} Hz is slower than the model's {model:g} Hz: are frames "
                   "being dropped before step(), or is the camera set to a lower rate?")
        else:
            fix = f" If the frames do come at {1 / median:.4g} Hz, pass input_rate={1 / median:.4g}."
        self.timing_note = (
            f"{self.info.name}: frames are stamped {median:.4g} s apart (median of the first "
            f"{RATE_FRAMES}), but input_rate is {rate:g} Hz ({1 / rate:.4g} s): gaps and "
            f"velocities are counted at the wrong rate.{fix}")
        warn(self.timing_note, TimingWarning)

    def _reject(self, msg: str) -> ObservationError:
        """Count the rejected frame as missing (its time slot stays) and return the error."""
        self._missing("rejected")
        return ObservationError(f"{msg}. This frame was counted as a missing frame (as None "
                                "is), so the stream's time base is kept")

    def _expect(self) -> str:
        return (f"{self.info.name} expects {self.n_pos} values in this order: "
                f"{', '.join(self.layout)} ({self.info.human_units.split(' (')[0]}, the dataset's "
                "body frame); velocities are computed by the policy")

    def _command_arg(self, v: Sequence[float], what: str, why: str = ""
                     ) -> tuple[np.ndarray, bool]:
        """A command given by the caller, finite and clamped to the limits (the limits hold for
        every command sent), read-only; and whether clamping changed it."""
        c = self._vector(v, what)
        if not np.isfinite(c).all():
            raise ConfigError(f"{what} {v!r}: must be finite{why}")
        inside = c if self.limits is None else np.clip(c, *self.limits)
        return self._readonly(inside), bool((inside != c).any())

    def _vector(self, v: float | Sequence[float], what: str, scalar_ok: bool = False
                ) -> np.ndarray:
        try:
            a = numbers(v).reshape(-1)
        except (TypeError, ValueError):
            raise ConfigError(f"{what}={v!r}: must be numbers, {self.frame_dim} in the order "
                              f"{', '.join(self.robot_layout)}") from None
        if scalar_ok and a.size == 1:
            return np.full(self.frame_dim, a[0])
        if a.size != self.frame_dim:
            raise ConfigError(f"{what} has {a.size} values; {self.info.name} commands "
                              f"{self.frame_dim}: {', '.join(self.robot_layout)}"
                              f"{' (or give one number for all)' if scalar_ok else ''}")
        return a

    def _ingest(self, motion: np.ndarray, raw: np.ndarray, frame: BodyFrame | None
                ) -> StepResult:
        if not self._started:  # start detection on joint displacements (frame-invariant)
            if self._ref is None:
                self._ref, self._pre = motion.copy(), raw.copy()
                self._pre_motion, self._pre_frame = self._ref, self._frame
                return self._result("waiting")
            # a glitch must not start the interaction: held like a missing frame
            if self._glitch(motion, self._pre_motion, self._frame - self._pre_frame):
                return self._missing("jump")
            self._pre_motion, self._pre_frame = motion, self._frame  # motion is a fresh array
            moved = max_joint_step(motion, self._ref)
            if moved <= self.options.start_threshold:  # type: ignore[operator]
                self._pre = raw.copy()
                return self._result("waiting")
            self._started = True
            self._push(self._pre, frame)  # type: ignore[arg-type]  # stream starts still
        return self._push(raw, frame)

    def _push(self, raw: np.ndarray, frame: BodyFrame | None) -> StepResult:
        if frame is not None:
            if not frame.fixed:
                frame.fix(raw)
            pos = frame.apply(raw)
        else:
            pos = raw
        if self._fresh:
            if self.options.check_units and np.abs(pos).max() > MAX_POSITION:
                fix = ("pass body_frame=BodyFrame(..., scale=0.001 or 0.01) to from_run"
                       if frame is not None else "divide the positions by 1000 (or 100 for "
                       "centimetres) before step(); BodyFrame(scale=...) applies only to "
                       "step_skeleton")
                if frame is not None:
                    frame.reset()  # do not keep a body frame fixed from a rejected frame
                raise ObservationError(f"first frame {np.round(pos, 3).tolist()} lies more than "
                                       f"{MAX_POSITION:g} m from the origin; positions must be metres in the "
                                       f"dataset's body frame (millimetres or centimetres? {fix}). "
                                       "Nothing was fed to the model; the next frame is checked "
                                       "again")
            self._fresh = False  # only a frame that passed the check starts the stream
        last = self._stream.last_position  # None when this frame (re)starts the window
        # a tracker glitch (sentinel value, unit slip) is held like a missing frame
        if last is not None and self._glitch(pos, last, self._stream.missing + 1):
            return self._missing("jump")
        if self._seen is not None:
            self._check_convention(pos)
        self._held_reason = ""
        n = self._stream.push(pos, self._consume)
        held = bool(self._held_reason)
        updated = n > 0 and not held
        clamped = limited = False
        if updated:
            clamped, limited = self._command(self._last[:self.frame_dim])  # type: ignore[index]
        if held:
            return self._result("held", held=True, reason=self._held_reason)
        status = "ok" if self._stream.ready else "warming_up"
        return self._result(status, updated=updated, clamped=clamped, rate_limited=limited,
                            filled=self._stream.last_filled,
                            restarted=self._stream.last_restarted)

    def _glitch(self, pos: np.ndarray, last: np.ndarray, frames: int) -> bool:
        """A joint moved faster than max_speed over ``frames`` input frames since ``last``."""
        return self._guard and max_joint_step(pos, last) > self._max_jump * frames

    def _warm_helpers(self, out: np.ndarray) -> None:
        """Compile the small numba helpers now, on the array types step() passes them (read-only
        model output and commands): with a cold numba cache they cost ~1 s of stalls on an
        interaction's first frames otherwise. Cheap when the cache is warm."""
        d = self.frame_dim
        ro = np.zeros(d)
        ro.flags.writeable = False
        # one call per signature (numba specialises on types, not values)
        post_command(ro, ro, True, self.options.smoothing, self._max_delta, self._lo, self._hi,
                     np.empty(d))
        all_finite(out)
        max_joint_step(np.zeros(self.n_pos), np.zeros(self.n_pos))
        stream = FeatureStream(self.convention, self.n_pos, self.window, self.options.max_gap)
        for k in range(self.window + 2):  # the direct path, the first frame and a filled gap
            if k == self.window:
                stream.miss()
            stream.push(np.zeros(self.n_pos), lambda _w: None)

    def _check_convention(self, pos: np.ndarray) -> None:
        """Collect an interaction's first frames; then compare them once with the training."""
        assert self._seen is not None
        self._seen.append(pos.copy())
        if len(self._seen) < CHECK_FRAMES:
            return
        frames, self._seen = np.stack(self._seen), None  # once per interaction
        note = convention_mismatch(frames, self.observation_stats, self.layout)  # type: ignore[arg-type]
        if note is not None:
            self.convention_note = f"{self.info.name}: {note}"
            warn(self.convention_note + " (PolicyOptions(check_convention=False) "
                 "silences this)", ConventionWarning)

    def _consume(self, win: np.ndarray) -> None:
        """Run the model on one ready window (w F,) and keep the state and prediction."""
        out = self.model(win, self._h)
        if not all_finite(out):
            self._held_reason = "model output non-finite"  # the state stays at the last good one
            return
        out.flags.writeable = False  # every view handed out is read-only
        self._h = out[self._split[2]:]
        self._steps += 1
        self._last = out

    @staticmethod
    def _readonly(a: np.ndarray) -> np.ndarray:
        a.flags.writeable = False
        return a

    def _command(self, raw: np.ndarray) -> tuple[bool, bool]:
        """Post-process the raw command into ``self._cmd``: smoothing, rate limit, clamping."""
        prev = self._cmd
        if not self._post:
            self._cmd = raw  # read-only view of the model output
            return False, False
        if prev is None and not self._warned_first and np.isfinite(self._max_delta).any():
            self._warned_first = True  # once per policy: the loop's first command
            warn(f"{self.info.name}: max_delta limits each command's change from the "
                 "previous one, but this first command has none: it is sent as "
                 "predicted. Give the robot's pose: initial_command=... in from_run, "
                 "or reset(command=pose) at the start of each interaction",
                 MoveintWarning)
        cmd = np.empty(self.frame_dim)
        flags = post_command(raw, raw if prev is None else prev, prev is not None,
                             self.options.smoothing, self._max_delta, self._lo, self._hi, cmd)
        self._cmd = self._readonly(cmd)
        return bool(flags & 1), bool(flags & 2)

    def _missing(self, reason: str) -> StepResult:
        if self._started:
            self._stream.miss()
        return self._result("held", held=True, reason=reason)

    def _result(self, status: str, held: bool = False, updated: bool = False,
                clamped: bool = False, rate_limited: bool = False, reason: str = "",
                filled: int = 0, restarted: bool = False) -> StepResult:
        if self._cmd is not None and self._cmd is self._clamped_given:  # nothing predicted yet
            clamped = True  # the command given (initial / reset) was clamped to the limits
        return StepResult(self._cmd, status, self._started,
                          self._started and self._stream.model_frames < self.window, held,
                          updated, self._frame, self._steps, filled, restarted, clamped,
                          rate_limited, reason, self._last, self._dims)

    # -- convenience ---------------------------------------------------------------------------
    def run(self, frames: np.ndarray | Sequence[Any]) -> list[StepResult]:
        """Step through ``frames`` (T, n_pos) in order (no reset); one result per frame."""
        return [self.step(f) for f in frames]

    def describe(self) -> str:
        lim = ("none" if self.limits is None else
               ", ".join(f"{n} [{lo:g}, {hi:g}]" for n, lo, hi in
                         zip(self.robot_layout, *self.limits, strict=True)))
        return (f"ReactivePolicy({self.info.name}, backend={self.backend}): observation "
                f"{self.n_pos} = {', '.join(self.layout)}; command {self.frame_dim} = "
                f"{', '.join(self.robot_layout)}; window {self.window}; "
                f"{self.convention.describe()}; limits: {lim}"
                + ("" if self.max_delta is None else
                   f"; max change per model step: {np.array2string(self.max_delta, precision=4)}"
                   f" ({np.array2string(self.max_delta * self.convention.model_rate, precision=4)}"
                   " per s)"))
