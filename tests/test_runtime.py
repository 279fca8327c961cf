"""ReactivePolicy: online = offline on real data, rate conventions, robustness, options, CLI."""

from __future__ import annotations

import argparse
import subprocess
import sys

import numpy as np
import pytest
import torch

from moveint import activations as acts
from moveint.datasets import load, registry
from moveint.datasets.transforms import resample, with_velocity
from moveint.errors import ConfigError, MoveintError, MoveintWarning
from moveint.models.moveint import MoVEInt, MoVEIntConfig
from moveint.runtime import (
    PEPPER_RIGHT_ARM_LIMITS,
    BodyFrame,
    ConventionWarning,
    ObservationError,
    PolicyOptions,
    ReactivePolicy,
    TimingWarning,
    offline_resample_step,
    rate_convention,
)
from moveint.runtime.commands import add_commands
from moveint.runtime.features import FeatureStream
from moveint.runtime.kernels import HAVE_NUMBA
from moveint.training import TrainConfig, train
from moveint.training import checkpoint as ck
from moveint.training.moveint_method import load_model

FAST = ["numba", "numpy"] if HAVE_NUMBA else ["numpy"]
_RUNS: dict[str, object] = {}


def trained_run(name: str, data_dir, tmp_path_factory):  # noqa: ANN001, ANN201
    """A few epochs on the real data, once per session (a couple of seconds)."""
    if name not in _RUNS:
        cfg = TrainConfig(epochs=3, refit=False, seed=0)
        _RUNS[name] = train(name, tmp_path_factory.mktemp(name), config=cfg, data_dir=data_dir,
                            progress=False, tensorboard=False)
    return _RUNS[name]


@pytest.fixture
def pepper_run(data_dir, tmp_path_factory):
    return trained_run("nuisi-pepper", data_dir, tmp_path_factory)


@pytest.fixture
def yumi_run(data_dir, tmp_path_factory):
    return trained_run("buetepage-yumi", data_dir, tmp_path_factory)


def random_run(tmp_path, dataset: str = "nuisi-pepper", seed: int = 0, **overrides):
    """A run directory with freshly initialised weights (behaviour tests need no training)."""
    info = registry.info(dataset)
    torch.manual_seed(seed)
    model = MoVEInt(MoVEIntConfig.for_dataset(info, **overrides))
    run = tmp_path / f"{dataset}-{seed}"
    ck.save_weights(run / ck.BEST, model.state_dict())
    ck.save_json(run / ck.CONFIG, {"method": "moveint", "dataset": dataset,
                                   "dims": [info.input_dim, info.target_dim],
                                   "model": model.cfg.to_dict()})
    return run


def arm_motion(T: int = 80, seed: int = 0) -> np.ndarray:
    """A smooth arm trajectory (T, 9) in the NuiSI body frame (m)."""
    rng = np.random.default_rng(seed)
    base = np.array([0.0, -0.17, 0.0, 0.0, -0.22, -0.28, 0.1, -0.24, -0.52])
    return base + np.cumsum(rng.normal(0, 0.004, (T, 9)), axis=0)


def batch(run, traj, info) -> dict[str, np.ndarray]:
    model, _ = load_model(run)
    x, _ = traj.samples(info.window)
    out = model.predict(torch.as_tensor(x, dtype=torch.float32), components=True)
    return {k: v.numpy() for k, v in out.items()}


def streamed(policy: ReactivePolicy, frames) -> list:
    policy.reset()
    return [r for r in policy.run(frames) if r.updated]


# -- online == offline on real data ------------------------------------------------------------
@pytest.mark.parametrize("backend", [*FAST, "torch"])
def test_stream_matches_batch_nuisi_pepper(pepper_run, data_dir, backend):
    ds = load("nuisi-pepper", "test", data_dir)
    policy = ReactivePolicy.from_run(pepper_run, backend)
    worst, held = 0.0, None
    for i in (0, 4, 7, 10):  # one trajectory of every action
        traj = ds[i]
        ref = batch(pepper_run, traj, ds.info)
        policy.reset()
        results = policy.run(traj.human[:, :9])
        # after frame t >= 4 the policy's window is batch window t - 4
        assert [r.updated for r in results[:5]] == [False] * 4 + [True]
        # warming up: no command at first, then the last one sent is held across the reset
        assert all(r.warming_up and (r.command is None if held is None else
                                     np.array_equal(r.command, held)) for r in results[:4])
        held = results[-1].command
        got = [r for r in results if r.updated][: len(ref["robot"])]
        assert len(got) == len(ref["robot"])
        pred = np.stack([r.window.reshape(-1) for r in got])
        worst = max(worst, float(np.abs(pred - ref["robot"]).max()))
        np.testing.assert_allclose(pred, ref["robot"], atol=1e-5, rtol=0)
        np.testing.assert_allclose(np.stack([r.alpha for r in got]), ref["alpha"], atol=1e-5)
        np.testing.assert_allclose(np.stack([r.component_windows.reshape(3, -1) for r in got]),
                                   ref["components"], atol=1e-5)
        np.testing.assert_allclose(np.stack([r.raw_command for r in got]), ref["robot"][:, :4],
                                   atol=1e-5)
    assert worst < 1e-5


def test_stream_matches_batch_yumi_replayed_at_100hz(yumi_run, data_dir):
    """HRI-Yumi: feed the 100 Hz recording; online velocity + resampling = the batch features."""
    ds = load("buetepage-yumi", "test", data_dir)
    for traj in ds:
        ref = batch(yumi_run, traj, ds.info)["robot"]
        policy = ReactivePolicy.from_run(yumi_run, FAST[0], input_rate=100.0,
                                         resample_step=offline_resample_step(len(traj.raw), 0.2))
        got = streamed(policy, traj.raw[:, :9])[: len(ref)]
        pred = np.stack([r.window.reshape(-1) for r in got])
        np.testing.assert_allclose(pred, ref, atol=1e-5, rtol=0)


def test_yumi_at_20hz_scales_velocity_to_100hz_units(yumi_run, data_dir):
    """At the model's 20 Hz, velocity = 20 Hz difference x 0.2 (per-100 Hz-frame units)."""
    ds = load("buetepage-yumi", "test", data_dir)
    traj = ds[2]
    policy = ReactivePolicy.from_run(yumi_run, FAST[0])  # input_rate defaults to 20 Hz
    assert policy.convention.velocity_scale == pytest.approx(0.2)
    windows = []
    policy.reset()
    orig = policy._consume  # record the windows the model sees
    policy._consume = lambda w: (windows.append(w.copy()), orig(w))[1]  # type: ignore[method-assign]
    policy.run(traj.human[:, :9])
    seen = np.stack(windows).reshape(len(windows), 5, 18)[:, -1]  # newest frame of each window
    pos = traj.human[:, :9]
    np.testing.assert_allclose(seen[:, :9], pos[4:], atol=0)
    np.testing.assert_allclose(seen[:, 9:], 0.2 * np.diff(pos, axis=0)[3:], rtol=1e-12, atol=1e-15)
    # the training velocities were 100 Hz differences: the scaled 20 Hz ones match in scale
    true_vel = traj.human[4:, 9:]
    slope = float((seen[:, 9:] * true_vel).sum() / (true_vel**2).sum())
    assert 0.8 < slope < 1.2  # unscaled differences would give ~5
    # and the streamed predictions are as good as the batch ones
    ref = batch(yumi_run, traj, ds.info)["robot"]
    y = traj.samples()[1]
    got = np.stack([r.window.reshape(-1) for r in streamed(policy, pos)])[: len(ref)]
    err_stream, err_batch = ((got - y) ** 2).mean(), ((ref - y) ** 2).mean()
    assert abs(err_stream - err_batch) < 0.1 * err_batch


def test_live_100hz_yumi_takes_every_fifth_frame(tmp_path):
    """Live 100 Hz input, step 5: model frames are [pos, 100 Hz velocity] of frames 0, 5, 10..."""
    conv = rate_convention(registry.info("buetepage-yumi"), 100.0)
    assert (conv.step, conv.velocity_scale, conv.velocity_stage) == (5.0, 1.0, "input")
    raw = arm_motion(101)
    fs = FeatureStream(conv, 9, 5)
    seen: list[np.ndarray] = []
    for f in raw:
        fs.push(f, lambda w: seen.append(w.copy()))
    feats = with_velocity(raw)[::5]  # (21, 18)
    assert len(seen) == len(feats) - 4
    np.testing.assert_array_equal(np.stack(seen), np.stack(
        [feats[k:k + 5].reshape(-1) for k in range(len(seen))]))


@pytest.mark.parametrize("stage", ["model", "input"])
def test_online_resampling_is_bit_identical_to_offline(stage):
    name = "buetepage-yumi" if stage == "input" else "buetepage-pepper"
    info = registry.info(name)
    for T in (97, 123, 250):
        raw = arm_motion(T, seed=T)
        conv = rate_convention(info, 100.0, offline_resample_step(T, 0.2))
        fs = FeatureStream(conv, 9, 5)
        seen: list[np.ndarray] = []
        keep = seen.append
        for f in raw:
            fs.push(f, lambda w, keep=keep: keep(w.copy()))
        feats = (resample(with_velocity(raw), 0.2) if stage == "input"
                 else with_velocity(resample(raw, 0.2)))  # PROTOCOL §2, both orders
        want = np.stack([feats[k:k + 5].reshape(-1) for k in range(len(feats) - 4)])
        np.testing.assert_array_equal(np.stack(seen), want)


def test_rate_conventions():
    pep, yumi = registry.info("nuisi-pepper"), registry.info("buetepage-yumi")
    c = rate_convention(pep)
    assert (c.input_rate, c.step, c.velocity_scale, c.resampling) == (30.0, 1.0, 1.0, False)
    assert rate_convention(pep, 60.0).step == 2.0
    assert rate_convention(yumi).velocity_scale == pytest.approx(0.2)
    assert rate_convention(yumi, 50.0).velocity_scale == pytest.approx(0.5)
    with pytest.raises(ValueError, match="slower than the model"):
        rate_convention(pep, 15.0)


@pytest.mark.parametrize("over", [{}, *({"activation": a, "head_activation": True,
                                       "decoder_output_activation": True}
                                      for a in acts.NAMES if a != "leaky_relu"),
                                  {"head_activation": True, "decoder_output_activation": True},
                                  {"hidden": (80, 40), "latent_dim": 10, "num_components": 4},
                                  {"hidden": (30, 25, 12), "num_components": 2}])
def test_kernels_match_torch_for_every_architecture(tmp_path, over):
    from moveint.runtime.kernels import NumbaStep, NumpyStep
    from moveint.runtime.torch_step import TorchStep
    from moveint.runtime.weights import load_policy_weights

    dataset = "handover-hhi" if over.get("hidden") == (80, 40) else "nuisi-hhi"
    run = random_run(tmp_path, dataset, seed=7, **over)
    w, _ = load_policy_weights(run)
    model, _ = load_model(run)
    steps = [NumpyStep(w)] + ([NumbaStep(w)] if HAVE_NUMBA else [])
    ref = TorchStep(model)
    rng = np.random.default_rng(1)
    for _ in range(5):
        x, h = rng.normal(0, 0.5, w.input_dim), np.tanh(rng.normal(0, 1, w.hidden_size))
        want = ref(x, h)
        for step in steps:
            np.testing.assert_allclose(step(x, h), want, atol=2e-6, rtol=1e-5)


@pytest.mark.parametrize("name", acts.NAMES)
def test_each_activation_matches_torch_elementwise(name):
    """Runtime activations (numba scalar, numpy) = torch.nn's module, including the tails."""
    from moveint.models.blocks import activation
    from moveint.runtime import kernels

    s = np.concatenate([np.linspace(-40, 40, 801), [-800.0, -25.0, 19.99, 20.01, 25.0, 800.0]])
    want = activation(name)(torch.as_tensor(s, dtype=torch.float64)).numpy()
    np.testing.assert_allclose(kernels._NP_ACT[name](s), want, rtol=1e-12, atol=1e-12)
    if HAVE_NUMBA:
        code = kernels.ACTIVATION_CODES[name]
        got = np.array([kernels._act(float(v), code) for v in s])
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)
    assert activation(acts.TORCH_NAMES[name]).__class__ is activation(name).__class__


def test_unknown_and_parametric_activations_are_refused_with_the_choices():
    from moveint.models.blocks import activation

    with pytest.raises(ValueError, match="learns its negative slope"):
        activation("PReLU")
    with pytest.raises(ValueError, match=r"choose one of .*leaky_relu \(LeakyReLU\)"):
        activation("swish2")


def test_fast_ops_agree_with_their_numpy_fallbacks():
    from moveint.runtime import fastops as fo

    rng = np.random.default_rng(0)
    for trial in range(50):
        raw, prev = rng.normal(0, 1, 4), rng.normal(0, 1, 4)
        md = np.abs(rng.normal(0, 0.3, 4)) if trial % 2 else np.zeros(0)
        lo, hi = (np.zeros(0), np.zeros(0)) if trial % 3 == 0 else (-np.full(4, 0.5), np.full(4, 0.5))
        s = [0.0, 0.7][trial % 2]
        has_prev = trial % 5 != 0
        outs = []
        for f in (fo.post_command, fo.post_command_py, fo.post_command_np):
            cmd = np.empty(4)
            outs.append((f(raw, prev, has_prev, s, md, lo, hi, cmd), cmd))
        for flags, cmd in outs[1:]:
            assert flags == outs[0][0]
            np.testing.assert_allclose(cmd, outs[0][1], atol=1e-15)
        win = rng.normal(0, 1, 90)
        wins = [win.copy() for _ in range(3)]
        vel = bool(trial % 2)  # value: positions (9,) with velocity, else a whole frame (18,)
        value = raw[:3].repeat(3) if vel else rng.normal(0, 1, 18)
        for w_, f in zip(wins, (fo.shift_in, fo.shift_in_py, fo.shift_in_np), strict=True):
            f(w_, 18, value, prev[:3].repeat(3), vel)
        np.testing.assert_array_equal(wins[0], wins[1])
        np.testing.assert_array_equal(wins[0], wins[2])
        steps = [f(value[:9], raw[:3].repeat(3) + trial) for f in
                 (fo.max_joint_step, fo.max_joint_step_py, fo.max_joint_step_np)]
        assert steps[0] > 0 and np.allclose(steps, steps[0], rtol=1e-14)
    for a in (np.ones(5), np.array([1.0, np.nan]), np.array([np.inf]), np.zeros(0)):
        assert fo.all_finite(a) == fo.all_finite_py(a) == fo.all_finite_np(a)


# -- robustness ---------------------------------------------------------------------------------
@pytest.mark.parametrize("backend", FAST)
def test_missing_and_nonfinite_frames_are_held_and_filled(tmp_path, backend):
    run = random_run(tmp_path)
    frames = arm_motion(60)
    policy = ReactivePolicy.from_run(run, backend)
    clean = policy.run(frames)
    policy.reset()
    bad = {20: None, 21: [np.nan] * 9, 33: np.r_[frames[33][:8], np.inf]}
    out = [policy.step(bad.get(t, f)) for t, f in enumerate(frames)]
    for t in bad:
        assert out[t].held and out[t].status == "held" and not out[t].updated
        np.testing.assert_array_equal(out[t].command, out[t - 1].command)
    assert {out[20].reason, out[21].reason, out[33].reason} == {"missing", "non-finite"}
    assert out[22].filled == 2 and out[34].filled == 1
    # the gaps were filled by linear interpolation: same as a stream fed those values
    filled = frames.copy()
    filled[20] = frames[19] + (frames[22] - frames[19]) / 3
    filled[21] = frames[19] + 2 * (frames[22] - frames[19]) / 3
    filled[33] = (frames[32] + frames[34]) / 2
    policy.reset()
    ref = policy.run(filled)
    for t in range(4, len(frames)):
        if t not in bad:
            np.testing.assert_allclose(out[t].window, ref[t].window, atol=1e-12)
            assert np.isfinite(out[t].command).all()
    assert out[19].window is not None and np.array_equal(out[19].window, clean[19].window)
    assert np.isfinite(policy.hidden_state).all()


@pytest.mark.filterwarnings("ignore:the matrix subclass:PendingDeprecationWarning")
def test_reused_observation_buffer_and_read_only_results(tmp_path):
    """Robot loops reuse one array for every frame: the policy must not alias it."""
    run = random_run(tmp_path)
    frames = arm_motion(20)
    ref = ReactivePolicy.from_run(run, FAST[0], limits=None).run(frames)
    pol = ReactivePolicy.from_run(run, FAST[0], limits=None)
    buf = np.empty(9)
    out = []
    for f in frames:
        buf[:] = f
        out.append(pol.step(buf))
    np.testing.assert_array_equal(out[-1].window, ref[-1].window)
    # the same through buffer views (ROS float64[] fields are array.array) and a subclass
    import array

    for wrap in (memoryview, lambda b: array.array("d", b.tobytes()), np.matrix):
        pol.reset()
        shared = array.array("d", [0.0] * 9)
        got = []
        for f in frames:
            buf[:] = f
            obs = wrap(buf)
            if isinstance(obs, array.array):  # one array.array reused, as a message field
                shared[:] = obs
                obs = shared
            got.append(pol.step(obs))
        np.testing.assert_array_equal(got[-1].window, ref[-1].window)
    with pytest.raises(ValueError, match="read-only"):
        out[-1].command[0] = 1.0
    with pytest.raises(ValueError, match="read-only"):
        out[-1].window[0, 0] = 1.0


def test_long_gap_restarts_the_window(tmp_path):
    run = random_run(tmp_path)
    policy = ReactivePolicy.from_run(run, FAST[0], max_gap=3)
    frames = arm_motion(30)
    out = [policy.step(None if 10 <= t < 15 else f) for t, f in enumerate(frames)]
    assert out[15].restarted and out[15].warming_up and not out[15].updated
    assert [r.updated for r in out[15:20]] == [False] * 4 + [True]
    assert out[16].command is not None  # the last command is still held meanwhile


def test_wrong_length_observation_names_the_layout(tmp_path):
    policy = ReactivePolicy.from_run(random_run(tmp_path), FAST[0])
    with pytest.raises(ObservationError, match=r"expects 9 values.*human\.shoulder\.x") as exc:
        policy.step(np.zeros(18))
    assert "human.wrist.z" in str(exc.value) and isinstance(exc.value, MoveintError)
    with pytest.raises(ObservationError, match="not numeric"):
        policy.step(["a"] * 9)
    # text that numpy would parse, and booleans numpy would read as 1.0, are not positions
    for bad in (["0.1"] * 9, np.array(["0.1"] * 9), [True] * 9, np.array([0.1] * 8 + ["0.1"], object),
                [True] + [0.1] * 8, [[0.1, 0.2, np.True_]] * 3,
                [np.full(3, 0.1), np.full(3, 0.2), np.ones(3, bool)],  # rows as arrays
                [np.array(0.1)] * 8 + [np.array(True)]):  # 0-d arrays
        with pytest.raises(ObservationError, match="not numeric"):
            policy.step(bad)
    masked = np.ma.masked_array(np.full(9, 0.2), mask=[True] + [False] * 8)  # untracked joint
    assert policy.step(masked).reason == "non-finite"  # not its hidden value
    quiet = ReactivePolicy.from_run(random_run(tmp_path / "q"), FAST[0], max_delta=np.inf)
    quiet.run(arm_motion(8))  # max_delta = inf limits nothing: no first-command warning
    with pytest.raises(ObservationError, match="numbers"):
        policy.step_skeleton({"right_shoulder": ["0.1", "0", "0"], "right_elbow": [0, 0, 0.2],
                              "right_wrist": [0, 0, 0.4], "left_shoulder": [0.3, 0, 0]})
    with pytest.raises(ObservationError, match="metres"):
        policy.step(np.full(9, 250.0))  # millimetres
    assert policy.step(np.zeros((3, 3))).status == "warming_up"  # (joints, xyz) is accepted


def test_start_detection_waits_for_motion(tmp_path):
    run = random_run(tmp_path)
    motion = arm_motion(40)
    still = np.repeat(motion[:1], 10, axis=0) + 1e-4  # tracker noise only
    frames = np.concatenate([still, motion - motion[0] + still[-1]])
    policy = ReactivePolicy.from_run(run, FAST[0], start_threshold=0.01)
    out = policy.run(frames)
    first = next(t for t, r in enumerate(out) if r.started)
    assert all(r.status == "waiting" and r.command is None for r in out[:first])
    moved = np.linalg.norm((frames - frames[0]).reshape(len(frames), 3, 3), axis=-1).max(-1)
    assert moved[first] > 0.01 >= moved[first - 1]
    # the stream starts at the last still frame: same as a plain policy fed from there
    plain = ReactivePolicy.from_run(run, FAST[0]).run(frames[first - 1:])
    np.testing.assert_allclose(out[-1].window, plain[-1].window, atol=1e-12)
    policy.reset()
    assert policy.step(frames[0]).status == "waiting"


def test_command_smoothing_rate_limit_and_pepper_limits(tmp_path):
    run = random_run(tmp_path, seed=3)
    frames = arm_motion(60, seed=1) * 3.0
    raw = ReactivePolicy.from_run(run, FAST[0], limits=None).run(frames)
    for r in raw:
        if r.updated:
            np.testing.assert_array_equal(r.command, r.raw_command)
    lo = np.array([v[0] for v in PEPPER_RIGHT_ARM_LIMITS.values()])
    hi = np.array([v[1] for v in PEPPER_RIGHT_ARM_LIMITS.values()])
    s, d = 0.6, 0.002
    pol = ReactivePolicy.from_run(run, FAST[0], smoothing=s, max_delta=d)  # default: Pepper limits
    with pytest.warns(MoveintWarning, match="this first command has none"):  # nothing to limit from
        out = pol.run(frames)
    cmds = [r.command for r in out if r.command is not None]
    assert all(((c >= lo) & (c <= hi)).all() for c in cmds)
    assert any(r.clamped for r in out) == any(((r.raw_command < lo) | (r.raw_command > hi)).any()
                                              for r in raw if r.updated)
    steps = np.abs(np.diff(np.stack(cmds), axis=0))
    assert steps.max() <= d + 1e-12 and any(r.rate_limited for r in out)
    # smoothing alone: c_t = s c_{t-1} + (1 - s) raw_t
    pol = ReactivePolicy.from_run(run, FAST[0], smoothing=s, limits=None)
    out = [r for r in pol.run(frames) if r.updated]
    for a, b in zip(out, out[1:], strict=False):
        np.testing.assert_allclose(b.command, s * a.command + (1 - s) * b.raw_command, atol=1e-12)
    custom = ReactivePolicy.from_run(run, FAST[0], limits={"RElbowRoll": (0.1, 0.2)})
    assert all(0.1 <= r.command[3] <= 0.2 for r in custom.run(frames) if r.command is not None)
    with pytest.raises(ValueError, match="unknown joint"):
        ReactivePolicy.from_run(run, FAST[0], limits={"elbow": (0, 1)})


@pytest.mark.parametrize("origin", ["shoulder_midpoint", "right_shoulder"])
def test_skeleton_body_frame(tmp_path, origin):
    """A rotated, shifted, y-up tracker skeleton gives the body-frame stream's predictions."""
    run = random_run(tmp_path)
    body = arm_motion(30)  # (T, 9) in a body frame (x fwd, y left, z up)
    left = body[:, 0:3] + np.array([0.0, 0.34, 0.0])  # left shoulder beside the right one
    offset = body[0, 0:3] + (np.array([0.0, 0.17, 0.0]) if origin == "shoulder_midpoint" else 0.0)
    expected = (body.reshape(-1, 3, 3) - offset).reshape(-1, 9)
    yaw = 0.7  # tracker frame: rotated about the vertical, y up, shifted, in millimetres
    c, s = np.cos(yaw), np.sin(yaw)
    turn = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    swap = np.array([[1, 0, 0], [0, 0, 1], [0, -1, 0]])  # body z -> tracker y (y-up camera)
    R = swap @ turn
    shift = np.array([1.2, 0.9, 3.1])

    def tracker(p: np.ndarray) -> np.ndarray:
        return (p @ R.T + shift) * 1000.0

    pol = ReactivePolicy.from_run(run, FAST[0], body_frame=BodyFrame(origin, up=(0, 1, 0),
                                                                    scale=1e-3))
    skel = [{"right_shoulder": tracker(b[0:3]), "right_elbow": tracker(b[3:6]),
             "right_wrist": tracker(b[6:9]), "left_shoulder": tracker(ls), "head": None}
            for b, ls in zip(body, left, strict=True)]
    got = [pol.step_skeleton(k) for k in skel]
    ref = ReactivePolicy.from_run(run, FAST[0]).run(expected)
    np.testing.assert_allclose(got[-1].window, ref[-1].window, atol=1e-9)
    assert pol.step_skeleton({**skel[0], "right_wrist": None}).held
    with pytest.raises(ObservationError, match="lacks joints"):
        pol.step_skeleton({"right_shoulder": [0, 0, 0]})


def assert_steps_without_torch(run, backend: str, check: str) -> None:  # noqa: ANN001
    """Six steps of ``backend`` in a fresh interpreter where importing torch fails; ``check`` is
    an expression on the last result ``r``."""
    code = ("import sys; sys.modules['torch'] = None\n"
            "import numpy as np\nfrom moveint.runtime import ReactivePolicy\n"
            f"p = ReactivePolicy.from_run({str(run)!r}, {backend!r})\n"
            "r = [p.step(np.full(9, 0.1) + i * 1e-3) for i in range(6)][-1]\n"
            f"assert r.updated and {check}, r\nprint('ok')\n")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0 and "ok" in res.stdout, res.stderr


def test_fast_backends_need_no_torch(tmp_path):
    assert_steps_without_torch(random_run(tmp_path), "numpy", "r.command.shape == (4,)")


# -- CLI -----------------------------------------------------------------------------------------
def run_cli(argv: list[str]) -> int:
    """The runtime's subcommands behind a parser built like moveint.cli's."""
    p = argparse.ArgumentParser(prog="moveint")
    sub = p.add_subparsers(dest="command", required=True)
    data_dir = argparse.ArgumentParser(add_help=False)
    data_dir.add_argument("--data-dir", default=None)
    add_commands(sub, data_dir)
    args = p.parse_args(argv)
    try:
        args.func(args)
    except MoveintError as exc:
        print(f"moveint: error: {exc}", file=sys.stderr)
        return 2
    return 0


def test_play_cli_reports_latency_error_and_agreement(pepper_run, yumi_run, data_dir, capsys):
    assert run_cli(["play", str(pepper_run), "--dataset", "nuisi-pepper", "--trajectory", "3",
                    "--data-dir", str(data_dir)]) == 0
    out = capsys.readouterr().out
    assert "median" in out and "p99" in out and "Table II window measure (rad^2)" in out
    diff = float(out.split("max |streamed - batch| = ")[1].split()[0])
    assert diff < 1e-5
    assert run_cli(["play", str(yumi_run), "--trajectory", "1", "--data-dir", str(data_dir)]) == 0
    out = capsys.readouterr().out
    assert "fed at 100 Hz" in out and float(out.split("batch| = ")[1].split()[0]) < 1e-5
    assert run_cli(["play", str(pepper_run), "--trajectory", "99", "--data-dir",
                    str(data_dir)]) == 2
    assert "trajectories 0..10" in capsys.readouterr().err


# -- review fixes: option validation, rejected frames, unit hints, README example ---------------
@pytest.mark.parametrize("bad", [
    {"max_delta": -0.1}, {"max_delta": float("nan")}, {"max_delta": 0.0},
    {"max_delta": [0.1, float("nan"), 0.1, 0.1]}, {"max_delta": "fast"},
    {"max_gap": 2.5}, {"max_gap": -1}, {"max_gap": True},
    {"smoothing": float("nan")}, {"start_threshold": float("nan")}, {"start_threshold": -1.0},
    {"input_rate": float("nan")}, {"input_rate": 0.0}, {"resample_step": (2.5, 1)},
    {"resample_step": float("inf")}, {"body_frame": "shoulder_midpoint"}, {"check_units": "no"}])
def test_policy_options_refuse_bad_values(bad):
    from moveint.errors import ConfigError

    (name, value), = bad.items()
    with pytest.raises(ConfigError, match=f"{name}=") as exc:
        PolicyOptions(**bad)
    assert "must be" in str(exc.value) and isinstance(exc.value, ValueError)


def test_policy_options_checked_against_the_dataset(tmp_path):
    from moveint.errors import ConfigError

    run = random_run(tmp_path)
    with pytest.raises(ConfigError, match="max_delta has 2 values.*RShoulderPitch"):
        ReactivePolicy.from_run(run, FAST[0], max_delta=[0.1, 0.2])
    with pytest.raises(ConfigError, match="initial_command"):
        ReactivePolicy.from_run(run, FAST[0], initial_command=[0.0, np.nan, 0.0, 0.5])
    with pytest.raises(ConfigError, match="NaN"):
        ReactivePolicy.from_run(run, FAST[0], limits=(np.nan, 1.0))
    # accepted: numpy scalars, per-joint values, inf = no rate limit on that joint
    pol = ReactivePolicy.from_run(run, FAST[0], max_gap=np.int64(3), limits=None,
                                  max_delta=[0.01, np.inf, np.float64(0.01), 0.01])
    with pytest.warns(MoveintWarning, match="this first command has none"):
        cmds = np.stack([r.command for r in pol.run(arm_motion(40) * 3.0) if r.command is not None])
    assert np.abs(np.diff(cmds[:, [0, 2, 3]], axis=0)).max() <= 0.01 + 1e-12


@pytest.mark.parametrize("bad", [np.zeros(8), ["a"] * 9])
def test_rejected_frame_keeps_its_time_slot(tmp_path, bad):
    """A frame refused with ObservationError counts as missing, exactly as None does."""
    run = random_run(tmp_path)
    frames = arm_motion(40)
    pol = ReactivePolicy.from_run(run, FAST[0])
    ref = [pol.step(None if t == 20 else f) for t, f in enumerate(frames)]
    pol.reset()
    out = []
    for t, f in enumerate(frames):
        try:
            out.append(pol.step(bad if t == 20 else f))
        except ObservationError as exc:
            assert "counted as a missing frame" in str(exc)
            out.append(None)
    assert out[21].filled == ref[21].filled == 1 and out[21].frame == 21
    for a, b in zip(out[21:], ref[21:], strict=True):
        np.testing.assert_array_equal(a.window, b.window)


def test_skeleton_lacking_joints_keeps_its_time_slot(tmp_path):
    run = random_run(tmp_path)
    body = arm_motion(30)
    skel = [{"right_shoulder": b[0:3], "right_elbow": b[3:6], "right_wrist": b[6:9],
             "left_shoulder": b[0:3] + [0.0, 0.34, 0.0]} for b in body]
    pol = ReactivePolicy.from_run(run, FAST[0])
    for k in skel[:10]:
        pol.step_skeleton(k)
    with pytest.raises(ObservationError, match="lacks joints.*missing frame"):
        pol.step_skeleton({"right_shoulder": [0, 0, 0]})
    assert pol.step_skeleton(skel[11]).filled == 1


def test_torch_tensor_observations_are_accepted(tmp_path):
    run = random_run(tmp_path)
    frames = arm_motion(20)
    ref = ReactivePolicy.from_run(run, FAST[0]).run(frames)
    pol = ReactivePolicy.from_run(run, FAST[0])
    got = [pol.step(torch.tensor(f, requires_grad=True)) for f in frames]
    np.testing.assert_array_equal(got[-1].window, ref[-1].window)
    got = [pol.step(torch.tensor(f, dtype=torch.float32)) for f in frames]
    assert got[-1].updated


def test_millimetre_hint_names_what_works(tmp_path):
    run = random_run(tmp_path)
    pol = ReactivePolicy.from_run(run, FAST[0])
    mm = arm_motion(3) * 1000.0
    with pytest.raises(ObservationError, match="divide the positions by 1000") as exc:
        pol.step(mm[0])
    assert "applies only to step_skeleton" in str(exc.value)
    with pytest.raises(ObservationError, match="10 m"):  # still checked: not yet started
        pol.step(mm[1])
    assert pol.step(mm[2] / 1000.0).status == "warming_up"
    pol.reset()
    left = np.array([0.0, 340.0, 0.0])
    skel = {"right_shoulder": mm[0][0:3], "right_elbow": mm[0][3:6] + 400.0,
            "right_wrist": mm[0][6:9] + 800.0, "left_shoulder": mm[0][0:3] + left}
    with pytest.raises(ObservationError, match=r"body_frame=BodyFrame\(\.\.\., scale=0\.001 or 0\.01\)"):
        pol.step_skeleton(skel)
    assert not pol.body_frame.fixed  # a rejected frame does not fix the body frame


def test_readme_robot_example_runs(tmp_path, caplog):
    """The README's "On a robot" loop, verbatim, with a robot that refuses a None command."""
    import logging
    from pathlib import Path

    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    section = readme.split("## On a robot", 1)[1]
    code = section.split("```python", 1)[1].split("```", 1)[0]
    sent: list[np.ndarray] = []

    class Robot:
        def joint_angles(self) -> np.ndarray:
            return np.array([1.0, -0.2, 1.0, 0.3])

        def send(self, cmd: np.ndarray) -> None:
            assert cmd is not None and np.isfinite(cmd).all()
            sent.append(cmd)

    run = random_run(tmp_path)
    frames = [None if t == 12 else [0.0] * 8 if t == 15 else f  # a NaN-free gap, a bad frame
              for t, f in enumerate(arm_motion(24))]
    tracker = [(f, 10.0 + t / 30) for t, f in enumerate(frames) if t != 18]  # 18: dropped
    with caplog.at_level(logging.WARNING):
        exec(code.replace('"runs/pepper-s0"', repr(str(run))),  # noqa: S102
             {"tracker": tracker, "robot": Robot()})
    assert len(sent) >= 16
    said = [r.getMessage() for r in caplog.records]
    assert len(said) == 1 and "expects 9 values" in said[0]


def test_stamps_find_frames_the_tracker_dropped_silently(tmp_path):
    """With capture times, a silently dropped frame (or two) counts as missing, exactly as None;
    capture jitter up to a third of a period changes nothing (gaps are counted against a frame
    clock, not the previous stamp: a late frame then an early one are two frames); a repeated
    or out-of-order frame is refused; a clock that steps back restarts the window."""
    run = random_run(tmp_path)
    frames = arm_motion(60)
    pol = ReactivePolicy.from_run(run, FAST[0])
    rate = pol.convention.input_rate
    dropped = {20, 35, 36}
    ref = [pol.step(None if t in dropped else f) for t, f in enumerate(frames)]
    pol.reset()
    rng = np.random.default_rng(0)
    got = {t: pol.step(f, stamp=100.0 + (t + rng.uniform(-0.2, 0.2)) / rate)
           for t, f in enumerate(frames) if t not in dropped}
    for t, r in got.items():
        assert r.frame == ref[t].frame == t and r.filled == ref[t].filled
        np.testing.assert_array_equal(r.window, ref[t].window)
    assert got[21].filled == 1 and got[37].filled == 2
    pol.reset()
    plain = [pol.step(f) for f in frames]  # no stamps: as before
    pol.reset()
    # +-1/3 period: the old previous-stamp rule counted a late-then-early pair as a dropped frame
    # plus an extra one (8 extra frames over these 60)
    stamps = (np.arange(60) + rng.uniform(-1 / 3, 1 / 3, 60)) / rate
    jitter = [pol.step(f, stamp=t) for t, f in zip(stamps, frames, strict=True)]
    for a, b in zip(plain, jitter, strict=True):
        assert a.frame == b.frame and not b.filled
        np.testing.assert_array_equal(a.window, b.window)
    with pytest.raises(ObservationError, match="of its slot: a repeated frame"):
        pol.step(frames[0], stamp=stamps[-1])  # the same stamp again: dropped, not counted
    with pytest.raises(ObservationError, match=r"is 66.7 ms before the previous frame's .*: an "
                                               "out-of-order frame"):
        pol.step(frames[0], stamp=stamps[-1] - 2 / rate)  # it used to say "ms after"
    assert pol.step(frames[0], stamp=stamps[-1] + 1 / rate).frame == 60
    with pytest.raises(ObservationError, match="stamp=None after stamped frames"):
        pol.step(frames[0])
    other = ReactivePolicy.from_run(run, FAST[0])
    other.step(frames[0])
    with pytest.raises(ObservationError, match="a stamp after unstamped frames"):
        other.step(frames[1], stamp=1.0)  # it was taken silently
    # one stale frame (seconds old) is dropped; the stream goes on in step, not restarted
    with pytest.raises(ObservationError, match="a stale frame, dropped"):
        pol.step(frames[1], stamp=1.0)
    r = pol.step(frames[1], stamp=stamps[-1] + 2 / rate)
    assert r.frame == 61 and not r.restarted and r.status == "ok"
    # the clock steps back by seconds: after 3 such frames a new time base, the window restarts
    for k in range(2):
        with pytest.raises(ObservationError, match="restarts after 3 such frames"):
            pol.step(frames[k], stamp=k / rate)
    with pytest.warns(TimingWarning, match="the clock stepped back"):
        r = pol.step(frames[2], stamp=2 / rate)
    assert r.restarted and r.status == "warming_up"
    assert pol.step(frames[3], stamp=3 / rate).status == "warming_up"
    pol.reset()
    with pytest.raises(ObservationError, match="finite time"):
        pol.step(frames[0], stamp=float("nan"))


def _stream_quietly(pol, frames):  # noqa: ANN001, ANN202
    """reset, stream ``frames``; the ConventionWarning messages raised."""
    import warnings as w

    pol.reset()
    with w.catch_warnings(record=True) as caught:
        w.simplefilter("always")
        pol.run(frames)
    return [str(c.message) for c in caught if issubclass(c.category, ConventionWarning)]


def test_convention_check_is_quiet_on_real_frames_and_names_the_fix(pepper_run, data_dir):
    """Mirrored, swapped, rotated, reversed, centimetre and shifted frames are reported with an
    instruction that, applied, brings the frames back; recorded partners are not reported."""
    from moveint.runtime.plausibility import explanations

    cfg = ck.load_json(pepper_run / ck.CONFIG)
    stats = cfg["observation_stats"]
    assert stats["mean"] == pytest.approx(load("nuisi-pepper", "train", data_dir).position_stats()["mean"])
    pol = ReactivePolicy.from_run(pepper_run, "numpy")
    for traj in load("nuisi-pepper", "test", data_dir):  # every recorded test partner: quiet
        assert _stream_quietly(pol, traj.human[:, :9]) == [] and pol.convention_note is None
    arm = load("nuisi-pepper", "test", data_dir)[3].human[:, :9].reshape(-1, 3, 3)
    x, y, z = arm[..., 0], arm[..., 1], arm[..., 2]
    # (given frames, expected instruction, the instruction applied to the given frames)
    cases = {
        "mirrored": (np.stack([x, -y, z], -1), "use your -y as y", lambda a: a * [1, -1, 1]),
        "swapped": (np.stack([x, z, y], -1), "use your z as y, use your y as z",
                    lambda a: a[..., [0, 2, 1]]),
        "rotated": (np.stack([y, -x, z], -1), "use your -y as x, use your x as y",
                    lambda a: np.stack([-a[..., 1], a[..., 0], a[..., 2]], -1)),
        "reversed": (arm[:, ::-1], "give the joints in the other order", lambda a: a[:, ::-1]),
        "centimetres": (arm * 100, "multiply by 0.01 (the positions look like centimetres)",
                        lambda a: a * 0.01),
        "shifted": (arm + [0, 0.3, 0], "subtract (", None),
    }
    unchecked = ReactivePolicy.from_run(pepper_run, "numpy", check_units=False)  # cm trip it
    for name, (frames, fix, apply) in cases.items():
        use = unchecked if name == "centimetres" else pol
        got = _stream_quietly(use, frames.reshape(-1, 9))
        assert len(got) == 1, name  # once per interaction, after the first frames
        assert fix in got[0] and "left/right, the joint order (human.shoulder, human.elbow, " \
            "human.wrist)" in got[0], (name, got[0])
        assert use.convention_note is not None and use.convention_note in got[0]
        if apply is not None:  # following the instruction gives frames the check accepts
            assert _stream_quietly(pol, apply(frames).reshape(-1, 9)) == [], name
    # the shift is named with its size; the fix list is the fewest-change explanations
    shifted = (arm + [0, 0.3, 0]).reshape(-1, 9)[:30].mean(0)
    mean, std = np.array(stats["mean"]), np.maximum(np.array(stats["std"]), 0.03)
    fixes = explanations(shifted, mean, std)
    assert any(f.startswith("subtract (") and ", 0.3" in f for f in fixes), fixes
    # switched off, or a run without stats (written before this check existed): no check
    quiet = ReactivePolicy.from_run(pepper_run, "numpy", check_convention=False)
    assert _stream_quietly(quiet, arm[:, ::-1].reshape(-1, 9)) == []
    old = ReactivePolicy(pol.model, pol.info, cfg["model"])
    assert _stream_quietly(old, arm[:, ::-1].reshape(-1, 9)) == []
    # unusable stats are reported when the policy is built, and the check is off
    with pytest.warns(ConventionWarning, match="observation_stats cannot be used .*holds"):
        broken = ReactivePolicy(pol.model, pol.info, cfg["model"],
                                observation_stats={"mean": [0.0] * 6, "std": [1.0] * 6})
    assert broken.observation_stats is None


def test_stamps_that_do_not_fit_input_rate_are_named(tmp_path):
    """Millisecond stamps (every frame a "gap" of seconds: no command ever) and frames faster
    than input_rate warn once per interaction with the fix; a too-fast stream's extra frames
    are refused, so the kept ones are one period apart."""
    run = random_run(tmp_path)
    frames = arm_motion(80)
    pol = ReactivePolicy.from_run(run, FAST[0])
    rate = pol.convention.input_rate
    with pytest.warns(TimingWarning, match="divide milliseconds by 1e3") as w:
        res = [pol.step(f, stamp=1e3 * t / rate) for t, f in enumerate(frames)]
    assert len(w) == 1 and pol.timing_note is not None and all(r.command is None for r in res)
    pol.reset()
    assert pol.timing_note is None
    errors = 0
    with pytest.warns(TimingWarning, match="pass input_rate=60") as w:
        for t, f in enumerate(arm_motion(160)):
            try:
                pol.step(f, stamp=t / (2 * rate))
            except ObservationError:
                errors += 1
    assert len(w) == 1 and 75 <= errors <= 80  # about every other frame (0.5 periods: ties)
    pol.reset()  # every other frame dropped: not "pass input_rate=15" (below the model's 30 Hz)
    with pytest.warns(TimingWarning, match="slower than the model's 30 Hz: are frames being dropped"):
        [pol.step(f, stamp=2 * t / rate) for t, f in enumerate(arm_motion(40))]
    fast = ReactivePolicy.from_run(run, FAST[0], input_rate=2 * rate)  # told the right rate
    [fast.step(f, stamp=t / (2 * rate)) for t, f in enumerate(arm_motion(160))]  # no warning
    assert fast.timing_note is None


def test_glitch_frames_are_held_and_a_relocated_partner_restarts(tmp_path):
    """A frame whose joint jumps faster than max_speed (a tracker sentinel, a unit slip) is held
    like a missing frame and filled from the next good one; a partner re-acquired elsewhere
    restarts the window after max_gap held frames. The default passes NuiSI's own tracker
    spikes (up to 20 m/s, in the training data)."""
    run = random_run(tmp_path)
    frames = arm_motion(60)
    ref = ReactivePolicy.from_run(run, FAST[0]).run(frames)
    pol = ReactivePolicy.from_run(run, FAST[0])
    bad = frames.copy()
    bad[30] += 1e3
    res = pol.run(bad)
    assert res[30].held and res[30].reason == "jump" and res[31].filled == 1
    assert np.abs(res[31].window - ref[31].window).max() < 0.05
    np.testing.assert_array_equal(res[29].window, ref[29].window)
    pol.reset()
    moved = frames.copy()
    moved[30:, 0] += 2.0  # the shoulder 2 m away at once, then staying there: held once, then
    res = pol.run(moved)  # accepted (2 m in 2 frames is within max_speed), the gap filled
    assert res[30].reason == "jump" and not res[31].held and res[31].filled == 1
    pol.reset()
    moved[30:, 0] += 18.0  # 20 m: held for max_gap + 1 frames, then the window restarts there
    res = pol.run(moved)
    assert [r.reason for r in res[30:36]] == ["jump"] * 6 and res[36].restarted
    assert not any(r.held for r in res[37:])
    off = ReactivePolicy.from_run(run, FAST[0], max_speed=None).run(bad)
    assert not off[30].held
    spike = frames.copy()
    spike[30] += np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.65, 0.0])  # 19.5 m/s at 30 Hz
    pol.reset()
    assert not any(r.held for r in pol.run(spike))
    with pytest.raises(ConfigError, match="max_speed"):
        ReactivePolicy.from_run(run, FAST[0], max_speed=0)
    # while waiting for the start, a glitch does not start the interaction
    still = np.repeat(frames[:1], 30, axis=0)
    still[10] += 1e3
    waiting = ReactivePolicy.from_run(run, FAST[0], start_threshold=0.05).run(still)
    assert waiting[10].reason == "jump" and not any(r.started for r in waiting)


def test_initial_and_reset_commands_respect_limits_and_rate_limit(tmp_path):
    """initial_command is clamped like every command; after reset() the rate limit moves the
    first command from the last one sent (or from reset(command=...), the robot's pose)."""
    run = random_run(tmp_path)
    pol = ReactivePolicy.from_run(run, FAST[0], initial_command=[0, 0, 0, 0])
    r = pol.step(arm_motion(1)[0])
    lo, hi = pol.limits
    assert r.clamped and (r.command >= lo).all() and (r.command <= hi).all()
    assert r.command[1] == PEPPER_RIGHT_ARM_LIMITS["RShoulderRoll"][1]
    pol.reset(command=[0, 0, 0, 0])  # a reset pose outside the limits: clamped, and flagged so
    assert pol.step(arm_motion(1)[0]).clamped
    pol.reset(command=[0.5, -0.5, 0.5, 0.5])  # inside: not flagged
    assert not pol.step(arm_motion(1)[0]).clamped
    pol = ReactivePolicy.from_run(run, FAST[0], max_delta=0.005)
    with pytest.warns(MoveintWarning, match="this first command has none"):  # once per policy
        pol.run(arm_motion(40))
    last = pol.step(arm_motion(41)[-1]).command
    pol.reset()
    first = next(r for r in pol.run(arm_motion(40, seed=3) + 0.3) if r.updated)
    assert np.abs(first.command - last).max() <= 0.005 + 1e-12
    pose = np.array([0.5, -0.5, 0.5, 0.5])
    for init in (None, [0.0, -0.5, 0.0, 0.5]):  # with initial_command too (it was ignored then)
        pol = ReactivePolicy.from_run(run, FAST[0], max_delta=0.005, initial_command=init)
        pol.reset(command=pose)  # before the first prediction too: nothing to warn about
        pol.run(arm_motion(40))
        pol.reset(command=pose)
        res = pol.run(arm_motion(40))
        first = next(r for r in res if r.updated)
        assert all(np.array_equal(r.command, pose) for r in res[:first.frame])  # held, no jump
        assert np.abs(first.command - pose).max() <= 0.005 + 1e-12
        last = res[-1].command
        pol.reset()
        res = pol.run(arm_motion(40, seed=5))
        assert np.array_equal(res[0].command, last)  # the last command is held across reset
    with pytest.raises(ConfigError, match=r"reset\(command=...\) has 3 values"):
        pol.reset(command=[0, 0, 0])


def test_bad_limits_and_rates_raise_config_errors(tmp_path):
    run = random_run(tmp_path)
    with pytest.warns(MoveintWarning, match=r"bounds up to 166 .* radians .*degrees\?") as rec:
        ReactivePolicy.from_run(run, FAST[0], limits={"RElbowRoll": (-166, 166)})
    assert rec[0].filename == __file__  # the user's call, not a line inside moveint
    for limits, match in [({"RElbowRoll": (0.1,)}, "must be a pair"),
                          (([0, 0, 0], [1, 1, 1]), "a number or 4 numbers"),
                          ({"Foo": (0, 1)}, "unknown joint"), ("pepper", "give 'default'"),
                          ((1, 0), "lower > upper"), ({"RElbowRoll": ("a", 2)}, "must be a number"),
                          ({"RElbowRoll": (np.nan, 2)}, "NaN")]:
        with pytest.raises(ConfigError, match=match):
            ReactivePolicy.from_run(run, FAST[0], limits=limits)
    with pytest.raises(ConfigError, match="slower than the model"):
        ReactivePolicy.from_run(run, FAST[0], input_rate=15)
    with pytest.raises(ConfigError, match="initial_command='abcd'"):
        ReactivePolicy.from_run(run, FAST[0], initial_command="abcd")
    with pytest.raises(ConfigError, match="max_delta"):
        ReactivePolicy.from_run(run, FAST[0], max_delta="0.1")
    # a 29.97 Hz (NTSC) camera for the 30 Hz model: frame for frame, its own clock
    ntsc = ReactivePolicy.from_run(run, FAST[0], input_rate=29.97)
    assert not ntsc.convention.resampling and ntsc.convention.input_rate == 29.97
    frames = arm_motion(40)
    ref = ReactivePolicy.from_run(run, FAST[0]).run(frames)
    got = [ntsc.step(f, stamp=t / 29.97) for t, f in enumerate(frames)]
    np.testing.assert_array_equal(got[-1].window, ref[-1].window)
def test_from_run_compiles_the_numba_helpers_so_step_compiles_nothing(tmp_path):
    """With a cold numba cache the helpers compiled on the first frames (300 ms stalls)."""
    from moveint.runtime import fastops

    helpers = [fastops.all_finite, fastops.shift_in, fastops.post_command, fastops.max_joint_step]
    if not all(hasattr(f, "signatures") for f in helpers):
        pytest.skip("numba is not installed")
    run = random_run(tmp_path)
    for opts in ({}, {"smoothing": 0.3, "max_delta": 0.05, "initial_command": [1, -0.2, 1, 0.3]},
                 {"limits": None}):
        pol = ReactivePolicy.from_run(run, "numba", **opts)
        before = [len(f.signatures) for f in helpers]
        frames = [None if t == 7 else f for t, f in enumerate(arm_motion(20))]
        pol.run(frames)
        pol.reset(command=[1.0, -0.2, 1.0, 0.3])
        pol.run(arm_motion(10))
        assert [len(f.signatures) for f in helpers] == before, opts


def test_max_velocity_is_max_delta_per_second_of_model_steps(tmp_path):
    """max_velocity (units/s) limits each command change to max_velocity / model rate, the
    same as the max_delta it stands for; both at once are refused."""
    run = random_run(tmp_path)
    rate = ReactivePolicy.from_run(run, FAST[0]).convention.model_rate
    frames = arm_motion(60)
    pose = [0.5, -0.5, 0.5, 0.5]  # the robot's pose: the first command moves from it
    by_delta = ReactivePolicy.from_run(run, FAST[0], max_delta=0.3 / rate,
                                       initial_command=pose).run(frames)
    by_speed = ReactivePolicy.from_run(run, FAST[0], max_velocity=0.3, initial_command=pose)
    out = by_speed.run(frames)
    assert [r.command is None for r in out] == [r.command is None for r in by_delta]
    for a, b in zip(out, by_delta, strict=True):
        if a.command is not None:
            np.testing.assert_allclose(a.command, b.command, rtol=0, atol=1e-12)
    cmds = np.array([pose] + [r.command for r in out if r.updated])
    assert np.abs(np.diff(cmds, axis=0)).max() <= 0.3 / rate + 1e-12
    assert any(r.rate_limited for r in out)
    assert "per s" in by_speed.describe()
    with pytest.raises(ConfigError, match="give one"):
        ReactivePolicy.from_run(run, FAST[0], max_delta=0.01, max_velocity=0.3)
    with pytest.raises(ConfigError, match=r"max_velocity=-1: must be > 0 .* per second"):
        ReactivePolicy.from_run(run, FAST[0], max_velocity=-1)
