"""ONNX export of one reactive step: parity with PyTorch on real data, runtime backend, no torch."""

from __future__ import annotations

import shutil

import numpy as np
import pytest
import torch
from test_runtime import assert_steps_without_torch, batch, random_run, run_cli, trained_run

from moveint.datasets import load
from moveint.errors import CheckpointError
from moveint.runtime import ReactivePolicy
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
    with pytest.raises(CheckpointError, match="moveint export"):
        ReactivePolicy.from_run(other, "onnx")  # no model.onnx yet
    shutil.copy(exported / ONNX_FILE, other / ONNX_FILE)  # exported from other weights
    with pytest.raises(CheckpointError, match="stale export"):
        ReactivePolicy.from_run(other, "onnx")
    yumi = random_run(tmp_path, "buetepage-yumi")
    with pytest.raises(CheckpointError, match="exported for 'nuisi-pepper'"):
        ReactivePolicy.from_run(yumi, "onnx", onnx_path=exported / ONNX_FILE)
    assert ck.load_json(exported / ck.CONFIG)["dataset"] == "nuisi-pepper"
