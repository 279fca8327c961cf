"""ONNX export of one reactive step: parity with PyTorch on real data, runtime backend, no torch."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
import torch
from test_runtime import arm_motion, assert_steps_without_torch, batch, random_run, run_cli, trained_run

from moveint.datasets import load
from moveint.errors import CheckpointError, ConfigError, MoveintWarning
from moveint.runtime import PEPPER_RIGHT_ARM_LIMITS, ReactivePolicy
from moveint.runtime.export import ONNX_FILE, onnx_metadata
from moveint.runtime.torch_step import StepModule
from moveint.training import checkpoint as ck
from moveint.training.moveint_method import load_model

ort = pytest.importorskip("onnxruntime")
pytest.importorskip("onnxscript")
_EXPORTED: dict[str, object] = {}


@pytest.fixture
def exported(data_dir, tmp_path_factory, capsys):
    """The trained nuisi-pepper run, exported once with `moveint export RUN --format onnx`."""
    run = trained_run("nuisi-pepper", data_dir, tmp_path_factory)
    if "run" not in _EXPORTED:
        assert run_cli(["export", str(run), "--format", "onnx"]) == 0
        assert "onnxruntime matches PyTorch" in capsys.readouterr().out
        _EXPORTED["run"] = run
    return run


def test_onnxruntime_matches_pytorch_on_real_windows(exported, data_dir):
    model, _ = load_model(exported)
    step = StepModule(model).eval()
    sess = ort.InferenceSession(str(exported / ONNX_FILE), providers=["CPUExecutionProvider"])
    assert [i.name for i in sess.get_inputs()] == ["window", "h"]
    traj = load("nuisi-pepper", "test", data_dir)[2]
    x, _ = traj.samples()
    h_t = torch.zeros(15)
    h_o = np.zeros(15, np.float32)
    worst = 0.0
    for k in range(len(x)):  # recurrent: each side carries its own state
        xt = torch.as_tensor(x[k], dtype=torch.float32)
        with torch.no_grad():
            ref = [t.numpy() for t in step(xt, h_t)]
        got = sess.run(None, {"window": xt.numpy(), "h": h_o})
        for g, r in zip(got, ref, strict=True):
            assert g.shape == r.shape
            worst = max(worst, float(np.abs(g - r).max()))
        h_t, h_o = torch.as_tensor(ref[-1]), got[-1]
    assert worst < 1e-5
    command, robot, alpha, comps, _ = got
    assert command.shape == (4,) and robot.shape == (5, 4) and comps.shape == (3, 5, 4)
    np.testing.assert_allclose(alpha.sum(), 1.0, atol=1e-6)
    meta = onnx_metadata(exported / ONNX_FILE)
    assert meta["moveint.dataset"] == "nuisi-pepper" and meta["moveint.model_rate_hz"] == "30"


def test_onnx_backend_streams_like_the_batch_evaluation(exported, data_dir):
    ds = load("nuisi-pepper", "test", data_dir)
    policy = ReactivePolicy.from_run(exported, "onnx")
    for i in (1, 9):
        ref = batch(exported, ds[i], ds.info)["robot"]
        policy.reset()
        got = [r.window.reshape(-1) for r in policy.run(ds[i].human[:, :9]) if r.updated]
        np.testing.assert_allclose(np.stack(got)[: len(ref)], ref, atol=1e-5, rtol=0)


def test_onnx_backend_runs_without_torch(exported):
    assert_steps_without_torch(exported, "onnx", "r.alpha.shape == (3,)")


def test_stale_or_missing_export_is_refused(exported, tmp_path):
    other = random_run(tmp_path, seed=5)
    with pytest.raises(CheckpointError, match=rf"run `moveint export {other} --format onnx` first"):
        ReactivePolicy.from_run(other, "onnx")  # no model.onnx yet
    elsewhere = tmp_path / "elsewhere" / "p.onnx"  # the run is named, not the file's folder
    with pytest.raises(CheckpointError, match=rf"moveint export {other} --format onnx --out {elsewhere}"):
        ReactivePolicy.from_run(other, "onnx", onnx_path=elsewhere)
    shutil.copy(exported / ONNX_FILE, other / ONNX_FILE)  # exported from other weights
    with pytest.raises(CheckpointError, match="stale export"):
        ReactivePolicy.from_run(other, "onnx")
    yumi = random_run(tmp_path, "buetepage-yumi")
    with pytest.raises(CheckpointError, match="exported for 'nuisi-pepper'"):
        ReactivePolicy.from_run(yumi, "onnx", onnx_path=exported / ONNX_FILE)
    assert ck.load_json(exported / ck.CONFIG)["dataset"] == "nuisi-pepper"


def _windows_seen(policy: ReactivePolicy, frames: np.ndarray) -> list[np.ndarray]:
    """The windows the policy feeds its model while streaming ``frames``."""
    seen: list[np.ndarray] = []
    orig = policy._consume
    policy._consume = lambda w: (seen.append(w.copy()), orig(w))[1]  # type: ignore[method-assign]
    policy.reset()
    policy.run(frames)
    policy._consume = orig  # type: ignore[method-assign]
    return seen


def test_exported_command_is_clamped_and_self_describing(exported, data_dir):
    import json

    onnx = pytest.importorskip("onnx")
    path = exported / ONNX_FILE
    proto = onnx.load(str(path))
    docs = {v.name: v.doc_string for v in [*proto.graph.input, *proto.graph.output]}
    assert set(docs) == {"window", "h", "command", "robot", "alpha", "components", "h_new"}
    assert all(docs.values())
    assert "oldest first" in docs["window"] and "[pos, vel]" in docs["window"]
    for text in (docs["command"], proto.doc_string):
        assert "clamped to the joint limits" in text and "NOT applied" in text
        assert "max_delta" in text and "smoothing" in text
    meta = onnx_metadata(path)
    assert meta["moveint.window_order"] == "oldest-first"
    assert (meta["moveint.human_units"], meta["moveint.robot_units"]) == ("m (pos), m/frame (vel)",
                                                                          "rad")
    assert json.loads(meta["moveint.limits"]) == {k: list(v) for k, v in
                                                  PEPPER_RIGHT_ARM_LIMITS.items()}
    sess = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    # on a real trajectory the graph's command is StepResult.command (limits only)
    policy = ReactivePolicy.from_run(exported, "numpy")
    frames = load("nuisi-pepper", "test", data_dir)[0].human[:, :9]
    results = [r for r in policy.run(frames) if r.updated]
    h = np.zeros(15, np.float32)
    cmds = []
    for w in _windows_seen(policy, frames):
        cmd, *_, h = sess.run(None, {"window": w.astype(np.float32), "h": h})
        cmds.append(cmd)
    np.testing.assert_allclose(np.stack(cmds), np.stack([r.command for r in results]), atol=1e-6)
    # windows far out of distribution drive the raw prediction past the limits
    lo, hi = policy.limits
    rng = np.random.default_rng(0)
    outside = 0
    for _ in range(200):
        x = rng.normal(0, 30, 90).astype(np.float32)
        hs = np.tanh(rng.normal(0, 2, 15)).astype(np.float32)
        cmd, robot, *_ = sess.run(None, {"window": x, "h": hs})
        outside += int(((robot[0] < lo) | (robot[0] > hi)).any())
        assert ((cmd >= lo) & (cmd <= hi)).all()
        np.testing.assert_allclose(cmd, np.clip(robot[0], lo, hi), atol=1e-6)
    assert outside > 0


def test_onnx_backend_matches_numpy_with_post_processing(exported, data_dir):
    frames = load("nuisi-pepper", "test", data_dir)[3].human[:, :9]
    opts = {"smoothing": 0.3, "max_delta": 0.002}
    with pytest.warns(MoveintWarning, match="this first command has none"):
        ref = ReactivePolicy.from_run(exported, "numpy", **opts).run(frames)
    with pytest.warns(MoveintWarning, match="this first command has none"):
        got = ReactivePolicy.from_run(exported, "onnx", **opts).run(frames)
    assert any(r.rate_limited for r in ref)
    for a, b in zip(got, ref, strict=True):
        assert (a.updated, a.rate_limited) == (b.updated, b.rate_limited)
        if b.command is not None:
            np.testing.assert_allclose(a.command, b.command, atol=1e-6)
            np.testing.assert_allclose(a.window, b.window, atol=1e-6)


def test_export_clamps_to_custom_limits(tmp_path):
    import json

    from moveint.runtime.export import export_onnx

    run = random_run(tmp_path, seed=2)
    # one joint given: the others leave Pepper's table, and the user is told
    with pytest.warns(MoveintWarning, match="leave RShoulderPitch, RShoulderRoll, RElbowYaw unbounded"):
        path = export_onnx(run, tmp_path / "custom.onnx", limits={"RElbowRoll": (0.1, 0.2)})
    meta = onnx_metadata(path)
    assert json.loads(meta["moveint.limits"])["RElbowRoll"] == [0.1, 0.2]
    assert json.loads(meta["moveint.limits"])["RElbowYaw"] == [None, None]
    sess = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    rng = np.random.default_rng(1)
    for _ in range(20):
        cmd, robot, *_ = sess.run(None, {"window": rng.normal(0, 3, 90).astype(np.float32),
                                         "h": np.zeros(15, np.float32)})
        assert 0.1 <= cmd[3] <= 0.2
        np.testing.assert_array_equal(cmd[:3], robot[0, :3])
    # the onnx backend clamps to the file's limits (it used the dataset default, silently)
    policy = ReactivePolicy.from_run(run, "onnx", onnx_path=path)
    lo, hi = policy.limits
    assert (lo[3], hi[3]) == (0.1, 0.2) and np.isneginf(lo[2]) and np.isposinf(hi[2])
    out = policy.run(arm_motion(40))
    assert all(0.1 <= r.command[3] <= 0.2 for r in out if r.command is not None)
    with pytest.warns(MoveintWarning,
                      match="exported with limits .* limits=None was given: the policy clamps to those"):
        ReactivePolicy.from_run(run, "onnx", onnx_path=path, limits=None)


def test_cli_export_takes_limits(tmp_path, capsys):
    import json

    run = random_run(tmp_path, seed=2)
    out = tmp_path / "lim.onnx"
    with pytest.warns(MoveintWarning, match="leave RShoulderPitch, RShoulderRoll, RElbowYaw "
                                            "unbounded on a side"):
        assert run_cli(["export", str(run), "--out", str(out), "--limits",
                        '{"RElbowRoll": [0.1, 0.2], "RElbowYaw": [null, 0.5]}']) == 0
    lims = json.loads(onnx_metadata(out)["moveint.limits"])
    assert lims["RElbowRoll"] == [0.1, 0.2] and lims["RElbowYaw"] == [None, 0.5]
    assert run_cli(["export", str(run), "--out", str(tmp_path / "n.onnx"), "--limits", "none"]) == 0
    assert json.loads(onnx_metadata(tmp_path / "n.onnx")["moveint.limits"]) is None
    capsys.readouterr()
    assert run_cli(["export", str(run), "--limits", "[0, 1]"]) == 2
    assert "expected an object {joint: [lo, hi]}" in capsys.readouterr().err


@pytest.mark.parametrize("act", ["gelu", "mish", "softplus"])
def test_export_of_other_activations_matches_the_numpy_step(tmp_path, act):
    """An imported checkpoint may use any supported activation; the graph computes the same."""
    from moveint.runtime.export import export_onnx
    from moveint.runtime.kernels import NumpyStep
    from moveint.runtime.weights import load_policy_weights

    run = random_run(tmp_path, seed=3, activation=act, head_activation=True,
                     decoder_output_activation=True)
    path = export_onnx(run, tmp_path / "a.onnx", limits=None)
    sess = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    ref = NumpyStep(load_policy_weights(run)[0])
    rng = np.random.default_rng(0)
    for _ in range(5):
        x, h = rng.normal(0, 1.0, 90), np.tanh(rng.normal(0, 1, 15))
        _, robot, alpha, _, h_new = sess.run(None, {"window": x.astype(np.float32),
                                                    "h": h.astype(np.float32)})
        out = ref(x, h)
        np.testing.assert_allclose(robot.reshape(-1), out[:20], atol=2e-5)
        np.testing.assert_allclose(h_new, out[-15:], atol=2e-5)


def test_bad_export_limits_are_refused_before_writing(tmp_path, capsys):
    """A NaN bound used to give an export whose command is NaN (and recorded as 'unbounded');
    unknown joints or non-numbers gave a traceback from the CLI."""
    from moveint.errors import ConfigError
    from moveint.runtime.export import export_onnx

    run = random_run(tmp_path)
    with pytest.raises(ConfigError, match="NaN"):
        export_onnx(run, tmp_path / "nan.onnx", limits={"RElbowRoll": (float("nan"), 2.0)})
    assert not (tmp_path / "nan.onnx").exists()
    for text, match in [('{"RElbowRoll": [NaN, 2]}', "NaN"), ('{"Foo": [0.1, 0.2]}', "unknown joint"),
                        ('{"RElbowRoll": ["a", 2]}', "must be a number")]:
        assert run_cli(["export", str(run), "--out", str(tmp_path / "x.onnx"), "--limits", text]) == 2
        err = capsys.readouterr().err
        assert err.startswith("moveint: error:") and match in err and "Traceback" not in err
    assert not (tmp_path / "x.onnx").exists()


def test_limits_given_at_export_hold_for_every_backend(tmp_path):
    """export --limits stores them with the run: numpy / numba / torch clamp to the same as the
    graph (they used Pepper's table, silently); save_limits sets them without an export; an
    explicit limits= still overrides for one policy."""
    from moveint.runtime import save_limits
    from moveint.runtime.conventions import LIMITS_FILE, run_limits
    from moveint.runtime.export import export_onnx

    run = random_run(tmp_path, seed=2)
    assert run_limits(run) == "default"
    pepper = ReactivePolicy.from_run(run, "numpy").limits
    with pytest.warns(MoveintWarning, match="leave RShoulderPitch, RShoulderRoll, RElbowYaw unbounded"):
        export_onnx(run, tmp_path / "c.onnx", limits={"RElbowRoll": (0.1, 0.2)})
    assert (run / LIMITS_FILE).is_file()
    for backend in ("numpy", "numba", "torch", "onnx"):
        kw = {"onnx_path": tmp_path / "c.onnx"} if backend == "onnx" else {}
        policy = ReactivePolicy.from_run(run, backend, **kw)
        lo, hi = policy.limits
        assert (lo[3], hi[3]) == (0.1, 0.2) and np.isneginf(lo[0]), backend
        assert "RElbowRoll [0.1, 0.2]" in policy.describe().replace("'", "")
        assert all(0.1 <= r.command[3] <= 0.2 for r in policy.run(arm_motion(40))
                   if r.command is not None)
    assert ReactivePolicy.from_run(run, "numpy", limits=None).limits is None
    # limits="default" spelled out is the same as not giving them: the run's stored ones
    assert ReactivePolicy.from_run(run, "numpy", limits="default").limits[0][3] == 0.1
    # stored later than the export: the run's limits win over the file's, and the mismatch is said
    with pytest.warns(MoveintWarning, match="leave RShoulderPitch, RShoulderRoll, RElbowYaw unbounded"):
        save_limits(run, {"RElbowRoll": (0.3, 0.4)})
    with pytest.warns(MoveintWarning, match=r"exported with limits .* but the run stores .* "
                                            r"export again"):
        lo, hi = ReactivePolicy.from_run(run, "onnx", onnx_path=tmp_path / "c.onnx").limits
    assert (lo[3], hi[3]) == (0.3, 0.4)
    with pytest.warns(MoveintWarning, match="leave RShoulderPitch, RShoulderRoll, RElbowYaw unbounded"):
        save_limits(run, {"RElbowRoll": (0.1, 0.2)})
    # a later default export takes the run's limits, not the dataset's table
    meta = onnx_metadata(export_onnx(run, tmp_path / "d.onnx"))
    assert json.loads(meta["moveint.limits"])["RElbowRoll"] == [0.1, 0.2]
    save_limits(run, "default")
    lo, hi = ReactivePolicy.from_run(run, "numpy").limits
    np.testing.assert_array_equal(lo, pepper[0])
    save_limits(run, None)
    assert ReactivePolicy.from_run(run, "numpy").limits is None
    with pytest.raises(ConfigError, match="limits for unknown joint"):
        save_limits(run, {"elbow": (0, 1)})
    (run / LIMITS_FILE).write_text("[1, 2]")
    with pytest.raises(ConfigError, match=r"limits.json: expected \{joint: \[lo, hi\]\} or null"):
        ReactivePolicy.from_run(run, "numpy")
    assert ReactivePolicy.from_run(run, "numpy", limits=None).limits is None  # not read: given
    for text, says in (('{"Foo": [0, 1]}', "unknown joint"), ('{"RElbowRoll": [1, 0]}', "lower > upper"),
                       ('{"RElbowRoll": ["inf", 1]}', "")):  # hand-edited: the file is named
        (run / LIMITS_FILE).write_text(text)
        with pytest.raises(ConfigError, match=rf"limits.json: .*{says}.*save_limits.*null leaves"):
            ReactivePolicy.from_run(run, "numpy")
