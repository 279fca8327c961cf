"""Online features: per-frame ``[pos, vel]`` made as the training features, a w-frame window.

Exactly the training features for frames at the model's rate, and for a replayed recording
with its offline step (``offline_resample_step``); a live stream at another rate uses the
nominal step (e.g. 5 for HRI-Yumi at 100 Hz, where training used (T - 1)/(floor(0.2 T) - 1)),
so its model frames differ slightly (docs/runtime.md gives the measured effect).

``FeatureStream.push(pos, consume)`` takes one frame of positions at the input rate and calls
``consume(window)`` for each model window that became ready (usually 0 or 1 per frame).
Velocity, resampling and windowing follow ``RateConvention`` (see ``conventions.py``); linear
interpolation uses the same arithmetic as ``numpy.interp`` in ``datasets.transforms.resample``,
so a replayed recording gives bit-identical features.

Missing frames: ``miss()`` records an input slot without data. When the next frame arrives
after at most ``max_gap`` missing slots, the missing positions are filled by linear
interpolation and processed in order (the time base stays intact); after a longer gap the stream
restarts (new first frame, velocity 0, window empty) and the policy warms up again.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from moveint.runtime.conventions import RateConvention
from moveint.runtime.fastops import shift_in

Consumer = Callable[[np.ndarray], None]


class FeatureStream:
    """Velocity history, online resampler and the window of the last ``w`` model frames."""

    def __init__(self, conv: RateConvention, n_pos: int, window: int, max_gap: int = 5) -> None:
        self.conv, self.n_pos, self.w, self.max_gap = conv, n_pos, window, max_gap
        self.frame_dim = 2 * n_pos  # [pos, vel]
        # no resampling, velocity at the model rate: a frame goes straight into the window
        self._direct = not conv.resampling and conv.velocity_stage == "model"
        self._win = np.zeros(window * self.frame_dim)  # (w * F,) frames in time order
        self.reset()

    def reset(self) -> None:
        self._win[:] = 0.0
        self.model_frames = 0  # model frames since the stream (re)started
        self._j = -1  # input index of the last processed frame (time origin 0 = first frame)
        self._next = 0  # index of the next model frame to emit
        self._prev_in: np.ndarray | None = None  # last input-rate value (pos or [pos, vel])
        self._prev_pos: np.ndarray | None = None  # last position (input rate)
        self._prev_model_pos: np.ndarray | None = None  # last model-frame position
        self.missing = 0  # input slots without data since the last processed frame
        self.last_filled = 0
        self.last_restarted = False

    @property
    def ready(self) -> bool:
        return self.model_frames >= self.w

    @property
    def window(self) -> np.ndarray:
        """The current window (w * F,), frames in time order (a view: copy to keep)."""
        return self._win

    @property
    def last_position(self) -> np.ndarray | None:
        """The last processed input frame's positions (n_pos,); None after a (re)start, and when
        the gap since exceeds max_gap (the next frame restarts the window)."""
        return None if self.missing > self.max_gap else self._prev_pos

    def interrupt(self) -> None:
        """The time base is lost (e.g. the clock stepped back): the next frame restarts."""
        if self._prev_pos is not None:
            self.missing = self.max_gap + 1

    def miss(self) -> None:
        """An input slot passed without a usable frame."""
        if self._prev_pos is not None:
            self.missing += 1

    def push(self, pos: np.ndarray, consume: Consumer) -> int:
        """One valid frame of positions (n_pos,) float64; ``consume(window (w F,))`` is called for
        each window that became ready (the array is reused: copy it to keep it). Returns their
        number."""
        g = self.missing
        if not g and self._direct and self._prev_pos is not None:  # the common case, inlined
            self._j += 1
            shift_in(self._win, self.frame_dim, pos, self._prev_pos, True)
            self._prev_pos = self._prev_in = self._prev_model_pos = pos
            self.model_frames += 1
            self.last_filled, self.last_restarted = 0, False
            if self.model_frames >= self.w:
                consume(self._win)
                return 1
            return 0
        self._ready = 0
        self._consume = consume
        self.last_filled, self.last_restarted = 0, False
        self.missing = 0
        if g and self._prev_pos is not None:
            if g > self.max_gap:
                self.reset()
                self.last_restarted = True
            else:
                last = self._prev_pos
                for k in range(1, g + 1):  # linear fill of the missing slots
                    self._frame(last + (pos - last) * (k / (g + 1)))
                self.last_filled = g
        self._frame(pos)
        return self._ready

    # -- internals ---------------------------------------------------------------------------
    def _frame(self, pos: np.ndarray) -> None:
        conv = self.conv
        self._j += 1
        if conv.velocity_stage == "input":
            prev = self._prev_pos
            vel = (pos - prev) * conv.velocity_scale if prev is not None else np.zeros_like(pos)
            value = np.concatenate([pos, vel])  # (F,)
        else:
            value = pos
        self._prev_pos = pos
        if not conv.resampling:
            self._emit(value)
            self._prev_in = value
            return
        j, num, den = self._j, conv.step_num, conv.step_den
        while self._next * num <= j * den:  # model frame time t = next * num / den <= j
            t = self._next * num / den
            if t == j or self._prev_in is None:
                v = value
            else:  # j - 1 < t < j: numpy.interp's slope * (t - x0) + f0 with unit spacing
                f0 = self._prev_in
                v = (value - f0) / 1.0 * (t - (j - 1)) + f0
            self._emit(v)
            self._next += 1
        self._prev_in = value

    def _emit(self, value: np.ndarray) -> None:
        """Append one model frame (pos or [pos, vel]) to the window."""
        win = self._win
        if self.conv.velocity_stage == "input":
            shift_in(win, self.frame_dim, value, value, False)
        else:  # velocity after resampling; its scale is 1 (the model rate is the velocity rate)
            prev = self._prev_model_pos
            shift_in(win, self.frame_dim, value, value if prev is None else prev, True)
            self._prev_model_pos = value
        self.model_frames += 1
        if self.model_frames >= self.w:
            self._ready += 1
            self._consume(win)
