"""Export one reactive step to ONNX and run it with onnxruntime (no PyTorch at run time).

Graph inputs: ``window`` (I,) float32, the last w human frames oldest first, each frame
``[pos, vel]`` (``moveint.human_layout``), concatenated frame after frame (index k F + j = frame
k, feature j); ``h`` (H,) float32, the GRU state (zeros at the start of an interaction, then the
previous ``h_new``). Outputs: ``command`` (R,) = ``robot[0]`` clamped to the joint limits the
policy had at export (``moveint.limits``), ``robot`` (w, R), ``alpha`` (N,), ``components``
(N, w, R) (raw, not clamped) and ``h_new`` (H,). The stateful stages of ``ReactivePolicy``
(command smoothing, the ``max_delta`` rate limit, start detection, gap filling, velocity and
resampling) are not in the graph: a caller running the file directly applies them itself.
Every input and output has a doc_string; the model's ``metadata_props`` record the dataset,
units, layouts, window order, limits, rates and the sha256 of the weights it was exported
from, so a stale export is detected.
"""

from __future__ import annotations

import contextlib
import importlib.util
import io
import json
import logging
import os
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from moveint.datasets.download import sha256_of
from moveint.errors import CheckpointError
from moveint.runtime.conventions import (
    is_default,
    limits_json,
    parse_limits,
    run_limits,
    write_limits,
)
from moveint.runtime.weights import WEIGHTS, read_config

ONNX_FILE = "model.onnx"
INPUTS = ("window", "h")
OUTPUTS = ("command", "robot", "alpha", "components", "h_new")
OPSET = 18


def _need(module: str, pip_name: str) -> Any:
    try:
        return __import__(module)
    except ImportError as exc:
        raise CheckpointError(f"ONNX {'export' if module != 'onnxruntime' else 'runtime'} "
                              f"needs the '{pip_name}' package: pip install {pip_name}") from exc


def export_onnx(run_dir: str | os.PathLike, out: str | os.PathLike | None = None,
                check: bool = True, *, limits: Any = "default") -> Path:
    """Write the run's one-step model to ``out`` (default ``RUN_DIR/model.onnx``); returns it.

    ``limits`` (as ``PolicyOptions.limits``) are the joint limits the graph clamps its
    ``command`` output to. "default": the run's stored limits (``save_limits``), else the
    dataset's table (Pepper's for Pepper). Limits given explicitly are also stored with the run
    once the file is written and checked (unchecked without onnxruntime), so that every backend
    of ``ReactivePolicy.from_run`` clamps to the same. With ``check`` (and
    onnxruntime installed) the file is run once against PyTorch on a random window and state; a
    mismatch above 1e-4 raises.
    """
    import torch

    from moveint.datasets import registry
    from moveint.runtime.torch_step import StepModule
    from moveint.training.moveint_method import load_model

    onnx = _need("onnx", "onnx")
    _need("onnxscript", "onnxscript")
    run = Path(run_dir)
    model, cfg = load_model(run)
    info = registry.info_for_run(cfg)
    given = not is_default(limits)
    lims = parse_limits(limits if given else run_limits(run, info), info)
    # The output keeps the name `command` and is made safe to send (clamped) rather than renamed:
    # the clamp is stateless, so graph and ReactivePolicy (which clamps last) agree on it; the
    # stateful stages cannot live in a one-step graph without extra state inputs, so their
    # absence is stated in the output's doc_string, the metadata and docs/runtime.md.
    step = StepModule(model, lims).eval()
    mc = model.cfg
    H = mc.num_components * mc.latent_dim
    gen = torch.Generator().manual_seed(0)
    x, h = torch.randn(mc.input_dim, generator=gen), torch.randn(H, generator=gen) * 0.5
    dest = Path(out) if out is not None else run / ONNX_FILE
    dest.parent.mkdir(parents=True, exist_ok=True)
    tmp = dest.with_name(dest.name + ".tmp")
    quiet = io.StringIO()
    logger = logging.getLogger("torch.onnx")
    level = logger.level
    logger.setLevel(logging.ERROR)
    try:
        with warnings.catch_warnings(), contextlib.redirect_stdout(quiet):
            warnings.simplefilter("ignore")
            torch.onnx.export(step, (x, h), str(tmp), dynamo=True, external_data=False,
                              input_names=list(INPUTS), output_names=list(OUTPUTS),
                              opset_version=OPSET, verbose=False)
    except Exception as exc:
        tmp.unlink(missing_ok=True)
        raise CheckpointError(f"{run}: ONNX export failed ({type(exc).__name__}: {exc})") from exc
    finally:
        logger.setLevel(level)
    meta = _metadata(cfg, info, mc, H, lims, sha256_of(run / WEIGHTS))
    proto = onnx.load(str(tmp))
    onnx.helper.set_model_props(proto, meta)
    docs = _io_docs(info, mc, H, lims)
    for v in [*proto.graph.input, *proto.graph.output]:
        v.doc_string = docs.get(v.name, v.doc_string)
    proto.doc_string = (f"MoVEInt one reactive step for {cfg['dataset']} (moveint export): inputs "
                        f"{', '.join(INPUTS)}; outputs {', '.join(OUTPUTS)}. {meta['moveint.command']}"
                        " See each input's / output's doc_string and metadata_props moveint.*.")
    onnx.checker.check_model(proto)
    onnx.save(proto, str(tmp))
    os.replace(tmp, dest)
    if check and importlib.util.find_spec("onnxruntime") is not None:
        sess = OnnxStep(dest)
        with torch.no_grad():
            ref = [t.numpy() for t in step(x, h)]
        got = sess.session.run(list(OUTPUTS), {"window": x.numpy(), "h": h.numpy()})
        err = max(float(np.abs(a - b).max()) for a, b in zip(got, ref, strict=True))
        if err > 1e-4:
            raise CheckpointError(f"{dest}: onnxruntime disagrees with PyTorch by {err:.2e}")
    if given:  # checked: the run's limits from now on, for every backend (not only this graph)
        write_limits(run, info, lims)
    return dest


def command_units(info: Any) -> str:
    """The command's units as an integrator must read them: a cartesian robot's command holds
    its points' velocities too, per model frame (not per second)."""
    u = info.robot_units
    if not info.robot_is_cartesian or "vel" in u:
        return u
    return f"{u} (pos), {u} per frame at {info.sample_rate:g} Hz (vel)"


def _command_doc(info: Any, lims: tuple[np.ndarray, np.ndarray] | None) -> str:
    clamp = ("clamped to the joint limits in metadata moveint.limits" if lims is not None else
             "not clamped (no joint limits were given to the export)")
    return (f"command = robot[0], the first predicted robot frame, {clamp}. NOT applied in the "
            "graph (stateful: the caller must apply them, as ReactivePolicy does): command "
            "smoothing, the max_delta rate limit, start detection, missing-frame filling, and "
            "building the window (velocity, resampling). To match ReactivePolicy, smooth and "
            "rate-limit robot[0] (not command) and clamp last.")


def _metadata(cfg: dict[str, Any], info: Any, mc: Any, H: int,
              lims: tuple[np.ndarray, np.ndarray] | None, sha: str) -> dict[str, str]:
    from moveint.runtime.conventions import position_layout, velocity_rate
    from moveint.runtime.policy import PolicyOptions  # here: policy imports this module lazily

    return {
        "moveint.dataset": cfg["dataset"],
        "moveint.window": str(mc.window),
        "moveint.input_dim": str(mc.input_dim),
        "moveint.target_dim": str(mc.target_dim),
        "moveint.hidden_size": str(H),
        "moveint.num_components": str(mc.num_components),
        "moveint.model_rate_hz": f"{info.sample_rate:g}",
        "moveint.velocity_rate_hz": f"{velocity_rate(info):g}",
        "moveint.human_layout": json.dumps(list(info.human_layout)),
        "moveint.observation_layout": json.dumps(list(position_layout(info))),
        "moveint.window_layout": (f"{mc.window} frames, oldest first, concatenated; each frame "
                                  f"[pos, vel] = moveint.human_layout ({len(info.human_layout)} "
                                  "values); window[k * F + j] = frame k, feature j"),
        "moveint.window_order": "oldest-first",
        "moveint.velocity": (f"first difference of positions in per-frame units of "
                             f"{velocity_rate(info):g} Hz frames; 0 on the first frame"),
        "moveint.human_units": info.human_units,
        "moveint.robot_layout": json.dumps(list(info.robot_layout)),
        "moveint.robot_units": command_units(info),
        "moveint.limits": limits_json(tuple(info.robot_layout), lims),
        "moveint.command": _command_doc(info, lims),
        "moveint.h_init": "zeros at the start of every interaction",
        "moveint.stream": (f"run the graph only once the window holds {mc.window} model frames "
                           "built from tracked frames (no padding); feed h_new back as h; a "
                           "missing frame (or one whose joint moved faster than max_speed, a "
                           "glitch) is filled linearly from its neighbours when the next good "
                           f"one arrives, up to max_gap (default {PolicyOptions.max_gap}) in a "
                           "row; after a longer gap the window refills from scratch while h "
                           "is kept; reset h to zeros only at a new interaction. "
                           "docs/runtime.md of moveint describes each rule"),
        "moveint.weights_sha256": sha,
        "moveint.config": json.dumps(cfg["model"]),
    }


def _io_docs(info: Any, mc: Any, H: int, lims: tuple[np.ndarray, np.ndarray] | None
             ) -> dict[str, str]:
    """doc_string of every graph input and output."""
    from moveint.runtime.conventions import velocity_rate

    F, w, n = len(info.human_layout), mc.window, mc.num_components
    r = len(info.robot_layout)
    robot = f"{list(info.robot_layout)} in {command_units(info)}"
    return {
        "window": (f"({w * F},) float32: the last {w} human frames, oldest first, concatenated; "
                   f"each frame {F} values [pos, vel] = {list(info.human_layout)}, units "
                   f"{info.human_units} (dataset body frame); vel = first difference per "
                   f"{velocity_rate(info):g} Hz frame (0 on the first frame); model rate "
                   f"{info.sample_rate:g} Hz"),
        "h": f"({H},) float32 GRU state: zeros at the start of an interaction, then h_new",
        "command": f"({r},) {robot}. " + _command_doc(info, lims),
        "robot": f"({w}, {r}) the predicted next {w} robot frames {robot}, raw (not clamped)",
        "alpha": f"({n},) mixture weights (sum to 1)",
        "components": f"({n}, {w}, {r}) each mixture component's decoded window, raw",
        "h_new": f"({H},) the next GRU state: pass it as h with the next window",
    }


def onnx_metadata(path: str | os.PathLike) -> dict[str, str]:
    """The ``metadata_props`` of an exported step model (via onnxruntime; no onnx needed)."""
    return OnnxStep(path).metadata


class OnnxStep:
    """onnxruntime backend: numpy float64 in/out; the graph computes in float32."""

    name = "onnx"

    def __init__(self, path: str | os.PathLike, threads: int = 1,
                 run: str | os.PathLike | None = None) -> None:
        """``run``: the run directory the file was exported from (default: the file's folder)."""
        ort = _need("onnxruntime", "onnxruntime")
        path = Path(path)
        if not path.is_file():
            run = Path(run) if run is not None else path.parent
            out = "" if path == run / ONNX_FILE else f" --out {path}"
            raise CheckpointError(f"{path}: no exported model; run `moveint export {run} "
                                  f"--format onnx{out}` first")
        opts = ort.SessionOptions()
        opts.intra_op_num_threads = threads
        opts.inter_op_num_threads = 1
        opts.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
        opts.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
        opts.log_severity_level = 3
        try:
            self.session = ort.InferenceSession(str(path), opts, providers=["CPUExecutionProvider"])
        except Exception as exc:
            raise CheckpointError(f"{path}: onnxruntime cannot load it ({exc})") from exc
        names = tuple(o.name for o in self.session.get_outputs())
        if names != OUTPUTS:
            raise CheckpointError(f"{path}: outputs {names}, expected {OUTPUTS}; was it written "
                                  "by `moveint export`?")
        self.metadata: dict[str, str] = dict(self.session.get_modelmeta().custom_metadata_map)
        self.hidden_size = int(self.session.get_inputs()[1].shape[0])
        self._outs = ["robot", "components", "alpha", "h_new"]

    def __call__(self, x: np.ndarray, h: np.ndarray) -> np.ndarray:
        """-> out (D + N D + N + H,) float64: [robot, components, alpha, h_new]."""
        robot, comps, alpha, h_new = self.session.run(
            self._outs, {"window": x.astype(np.float32), "h": h.astype(np.float32)})
        return np.concatenate([robot.reshape(-1), comps.reshape(-1), alpha, h_new]
                              ).astype(np.float64)


def check_onnx_for_run(step: OnnxStep, run_dir: str | os.PathLike, path: Path) -> dict[str, Any]:
    """Refuse an export made from other weights or for another dataset than ``run_dir``;
    returns the run's config (read once for both)."""
    run = Path(run_dir)
    cfg = read_config(run)
    meta = step.metadata
    if meta.get("moveint.dataset") not in (None, cfg["dataset"]):
        raise CheckpointError(f"{path}: exported for '{meta['moveint.dataset']}', but {run} is a "
                              f"'{cfg['dataset']}' run")
    want = meta.get("moveint.weights_sha256")
    if want and (run / WEIGHTS).is_file() and sha256_of(run / WEIGHTS) != want:
        raise CheckpointError(f"{path}: exported from other weights than {run / WEIGHTS} (stale "
                              f"export); re-run `moveint export {run} --format onnx`")
    return cfg
