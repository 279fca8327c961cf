"""A generated two-agent interaction dataset in the NuiSI upstream layout.

The embedded default dataset: small, deterministic, generated in milliseconds, with no licence
or download attached. ``generate()`` returns the same structure as the upstream NuiSI
``traj_data.npz``: keys ``train_data``, ``train_labels``, ``test_data``, ``test_labels``;
``*_data`` a 1-D object array of float64 ``(T_i, 18)`` trajectories, ``*_labels`` float64
action ids, trajectories sorted by action. Columns 0-8 are person 1's right shoulder, elbow,
wrist (x, y, z each), columns 9-17 the same joints of person 2. Metres, 30 Hz, each person
in their own body frame (x forward, y left, z up), as upstream: the origin is the body midline
at shoulder height, so the right shoulder rests near (0, -0.17, 0) and the arm hangs down.

Person 1 leads. Person 2 reacts: their arm angles are a smoothed, rescaled copy of person 1's
angles delayed by a reaction lag of 4-8 frames, so person 1's recent past predicts person 2's
next frames. Joint positions come from forward kinematics of four arm angles (see
``_forward_kinematics``) with per-person segment lengths, so the segment lengths are constant
up to the sensor noise. Every demonstration draws its own timing, lag, amplitudes, offsets,
segment lengths and noise from a generator seeded by ``(seed, split, action, index)``.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

SAMPLE_RATE = 30.0
ACTION_NAMES: tuple[str, ...] = ("wave", "handshake", "rocket-fistbump", "parachute-fistbump")

# Arm angles, one column each (radians, except the lean in metres):
# elevation of the upper arm from hanging down (0) towards forward/up, its azimuth about z
# (0 = forward, + = towards the body's left), the rotation of the elbow's bending plane about
# the upper arm, the elbow flexion (0 = straight), and a forward torso lean of the shoulder.
_REST = np.array([0.20, -0.60, 0.55, 0.30, 0.0])
_SHOULDER = np.array([0.0, -0.17, 0.0])
_UPPER_ARM, _FOREARM = 0.28, 0.26


def _smoothstep(x: np.ndarray) -> np.ndarray:
    """0 below 0, 1 above 1, a cosine ramp in between."""
    return 0.5 - 0.5 * np.cos(np.pi * np.clip(x, 0.0, 1.0))


def _bump(s: np.ndarray, centre: float, width: float) -> np.ndarray:
    """A Gaussian pulse of height 1 over the interaction progress ``s``."""
    return np.exp(-0.5 * ((s - centre) / width) ** 2)


def _wave(env: np.ndarray, s: np.ndarray, t: np.ndarray, p: dict[str, float]) -> np.ndarray:
    """Hand wave: the arm raised to the side, forearm up, swinging left-right about the upper
    arm (rotation of the elbow plane) at 1.2-2 Hz for the whole interaction phase."""
    pose = np.array([0.85, -0.90, 0.0, 2.0, 0.02])
    q = _REST + env[:, None] * (pose - _REST)
    q[:, 2] += p["amp"] * 0.45 * np.sin(2 * np.pi * p["freq"] * 1.6 * t) * _smoothstep(4 * s)
    return q


def _handshake(env: np.ndarray, s: np.ndarray, t: np.ndarray, p: dict[str, float]) -> np.ndarray:
    """Handshake: reach forward and slightly across the body, then pump the hand up and down
    (shoulder elevation with a little elbow counter-motion) at about 2 Hz."""
    pose = np.array([0.85, 0.30, 0.30, 0.70, 0.08])
    q = _REST + env[:, None] * (pose - _REST)
    pump = p["amp"] * np.sin(2 * np.pi * p["freq"] * 2.0 * t) * np.sin(np.pi * s)
    q[:, 0] += 0.14 * pump
    q[:, 3] -= 0.06 * pump
    return q


def _rocket(env: np.ndarray, s: np.ndarray, t: np.ndarray, p: dict[str, float]) -> np.ndarray:
    """Rocket fistbump: reach forward, punch the fist out to touch (elbow extends), then both
    fists fly up together (shoulder elevation rises, fist above the shoulder) before the retreat."""
    pose = np.array([0.95, 0.30, 0.30, 0.90, 0.08])
    q = _REST + env[:, None] * (pose - _REST)
    q[:, 3] -= 0.45 * p["amp"] * _bump(s, 0.15, 0.07)
    rise = _smoothstep((s - 0.35) / 0.45) * env
    q[:, 0] += 0.65 * p["amp"] * rise
    q[:, 3] -= 0.30 * rise
    return q


def _parachute(env: np.ndarray, s: np.ndarray, t: np.ndarray, p: dict[str, float]) -> np.ndarray:
    """Parachute fistbump: reach forward, punch the fist out to touch, then the hand floats
    down swaying left-right (shoulder azimuth oscillation at about 1 Hz) like a parachute."""
    pose = np.array([1.00, 0.30, 0.30, 0.90, 0.08])
    q = _REST + env[:, None] * (pose - _REST)
    q[:, 3] -= 0.45 * p["amp"] * _bump(s, 0.15, 0.07)
    glide = _smoothstep((s - 0.30) / 0.15) * env
    q[:, 1] += 0.40 * p["amp"] * np.sin(2 * np.pi * p["freq"] * 1.0 * t) * glide
    q[:, 0] -= 0.35 * _smoothstep((s - 0.30) / 0.70) * env
    return q


_ACTIONS: tuple[Callable[..., np.ndarray], ...] = (_wave, _handshake, _rocket, _parachute)
_INTERACTION_FRAMES = ((36, 66), (30, 56), (36, 60), (40, 66))  # per action, [low, high)


def _forward_kinematics(q: np.ndarray, shoulder: np.ndarray, l_upper: float,
                        l_fore: float) -> np.ndarray:
    """Shoulder, elbow, wrist ``(T, 9)`` from arm angles ``q`` ``(T, 5)`` (see ``_REST``)."""
    a, b, r, e, lean = q.T
    upper = np.stack([np.sin(a) * np.cos(b), np.sin(a) * np.sin(b), -np.cos(a)], axis=1)
    raise_dir = np.stack([np.cos(a) * np.cos(b), np.cos(a) * np.sin(b), np.sin(a)], axis=1)
    side_dir = np.stack([-np.sin(b), np.cos(b), np.zeros_like(b)], axis=1)
    bend = np.cos(r)[:, None] * raise_dir + np.sin(r)[:, None] * side_dir
    fore = np.cos(e)[:, None] * upper + np.sin(e)[:, None] * bend
    sh = shoulder + lean[:, None] * np.array([1.0, 0.0, 0.0])
    elbow = sh + l_upper * upper
    return np.concatenate([sh, elbow, elbow + l_fore * fore], axis=1)


def _react(q1: np.ndarray, lag: int, alpha: float, gain: np.ndarray) -> np.ndarray:
    """Person 2's angles: person 1's, delayed by ``lag`` frames, rescaled about rest by ``gain``
    and low-passed (exponential smoothing with factor ``alpha``); a function of the past only."""
    delayed = np.concatenate([np.repeat(q1[:1], lag, axis=0), q1[:-lag]]) - _REST
    out = np.empty_like(delayed)
    out[0] = delayed[0]
    for i in range(1, len(delayed)):
        out[i] = out[i - 1] + alpha * (delayed[i] - out[i - 1])
    return _REST + gain * out


def _demonstration(action: int, rng: np.random.Generator) -> np.ndarray:
    """One ``(T, 18)`` trajectory of ``action``: rest, approach, interaction, retreat, rest."""
    lag = int(rng.integers(4, 9))
    pre, approach, retreat = rng.integers(6, 14), rng.integers(14, 24), rng.integers(14, 24)
    inter = rng.integers(*_INTERACTION_FRAMES[action])
    post = lag + rng.integers(4, 10)
    n = int(pre + approach + inter + retreat + post)
    f = np.arange(n, dtype=float)
    env = _smoothstep((f - pre) / approach) - _smoothstep((f - pre - approach - inter) / retreat)
    s = np.clip((f - pre - approach) / inter, 0.0, 1.0)
    t = np.maximum(f - pre - approach, 0.0) / SAMPLE_RATE
    params = {"amp": rng.uniform(0.8, 1.2), "freq": rng.uniform(0.8, 1.25)}
    q1 = _ACTIONS[action](env, s, t, params) + rng.normal(0.0, 0.03, 5) * [1, 1, 1, 1, 0.3]
    q2 = _react(q1, lag, rng.uniform(0.45, 0.8), rng.uniform(0.9, 1.1, 5))
    noise = rng.uniform(0.002, 0.005)
    people = []
    for q in (q1, q2):
        shoulder = _SHOULDER + rng.normal(0.0, 0.01, 3)
        lengths = rng.uniform(0.9, 1.1, 2) * (_UPPER_ARM, _FOREARM)
        people.append(_forward_kinematics(q, shoulder, *lengths) + rng.normal(0.0, noise, (n, 9)))
    return np.concatenate(people, axis=1)


def _split(seed: int, split: int, n_per_action: int) -> tuple[np.ndarray, np.ndarray]:
    data = np.empty(len(_ACTIONS) * n_per_action, dtype=object)
    labels = np.repeat(np.arange(len(_ACTIONS), dtype=np.float64), n_per_action)
    for i in range(len(data)):
        action, index = divmod(i, n_per_action)
        data[i] = _demonstration(action, np.random.default_rng([seed, split, action, index]))
    return data, labels


def generate(seed: int = 0, n_train_per_action: int = 8,
             n_test_per_action: int = 3) -> dict[str, np.ndarray]:
    """The synthetic dataset in the upstream ``traj_data.npz`` structure (see the module doc).

    Deterministic in ``seed``. Every demonstration has its own generator, so the test split
    does not depend on ``n_train_per_action``, and raising a count only appends demonstrations.
    """
    if seed < 0 or n_train_per_action < 1 or n_test_per_action < 1:
        raise ValueError("seed must be >= 0 and the per-action counts >= 1, got "
                         f"{seed}, {n_train_per_action}, {n_test_per_action}")
    train_data, train_labels = _split(seed, 0, n_train_per_action)
    test_data, test_labels = _split(seed, 1, n_test_per_action)
    return {"train_data": train_data, "train_labels": train_labels,
            "test_data": test_data, "test_labels": test_labels}
