"""A run's policy weights as plain numpy arrays (no PyTorch needed): config.json + safetensors.

Only what one reactive step uses: the human MLP, the MDN mean head, the GRU cell, the mixture
logits and the robot decoder (the log-std head and the robot encoder are not needed for the
deterministic prediction).
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from moveint import activations as acts
from moveint.errors import CheckpointError, damaged_run_file

CONFIG = "config.json"
WEIGHTS = "model.safetensors"
# activation -> the layer-table code of runtime.kernels (0 = none)
ACTIVATION_CODES = {"none": 0, **{name: i + 1 for i, name in enumerate(acts.NAMES)}}


def activation_name(name: str) -> str:
    """Normalise an activation name the way ``models.blocks.activation`` does."""
    try:
        return acts.canonical(name)
    except ValueError as exc:
        raise CheckpointError(f"the run's activation is not supported by the runtime: {exc}") from exc


@dataclass
class Dense:
    weight: np.ndarray  # (out, in) float32 as stored
    bias: np.ndarray  # (out,)
    act: str  # "none" or an activation name


@dataclass
class PolicyWeights:
    """Everything a reactive step needs, with the shapes of the run's config."""

    encoder: list[Dense]  # input_dim -> hidden... (activation after each)
    mean: Dense  # hidden[-1] -> N * Z (component-major)
    gru: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]  # w_ih, w_hh, b_ih, b_hh
    logits: Dense  # N * Z -> N (then softmax)
    decoder: list[Dense]  # Z -> reversed hidden -> target_dim
    num_components: int
    latent_dim: int
    window: int
    input_dim: int
    target_dim: int

    @property
    def hidden_size(self) -> int:
        return self.gru[1].shape[1]

    @property
    def frame_dim(self) -> int:
        return self.target_dim // self.window


def read_config(run_dir: str | os.PathLike) -> dict[str, Any]:
    path = Path(run_dir) / CONFIG
    if not path.is_file():
        raise CheckpointError(f"{path}: not found; is {Path(run_dir)} a moveint run directory "
                              "(made by `moveint train` or `moveint import-checkpoint`)?")
    try:
        cfg = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise CheckpointError(f"{path}: not valid JSON ({exc})") from exc
    if cfg.get("method", "moveint") != "moveint":
        raise CheckpointError(f"{path}: method '{cfg.get('method')}' is not moveint; the reactive "
                              "runtime runs MoVEInt runs only")
    return cfg


def policy_weights(state: dict[str, np.ndarray], model_cfg: dict[str, Any],
                   where: str = "weights") -> PolicyWeights:
    """Pick the step's tensors out of a MoVEInt state dict (names of ``models.moveint``)."""
    hidden = list(model_cfg["hidden"])
    act = activation_name(model_cfg.get("activation", "leaky_relu"))
    head_act = act if model_cfg.get("head_activation", False) else "none"

    def get(key: str) -> np.ndarray:
        if key not in state:
            raise CheckpointError(f"{where}: tensor '{key}' missing (found {len(state)} tensors)")
        return np.asarray(state[key])

    def dense(prefix: str, a: str) -> Dense:
        return Dense(get(prefix + ".weight"), get(prefix + ".bias"), a)

    enc = [dense(f"human_encoder.human_encoder.{2 * i}", act) for i in range(len(hidden))]
    n_dec = len(hidden) + 1
    last = act if model_cfg.get("decoder_output_activation", False) else "none"
    dec = [dense(f"robot_decoder.{2 * i}", act if i < n_dec - 1 else last) for i in range(n_dec)]
    rnn = "human_encoder.human_rnn."
    gru = tuple(get(rnn + k) for k in ("weight_ih_l0", "weight_hh_l0", "bias_ih_l0", "bias_hh_l0"))
    w = PolicyWeights(enc, dense("human_encoder.human_mean.0", head_act), gru,  # type: ignore[arg-type]
                      dense("human_encoder.segment_logits.0", "none"), dec,
                      int(model_cfg["num_components"]), int(model_cfg["latent_dim"]),
                      int(model_cfg.get("window", 5)), int(model_cfg["input_dim"]),
                      int(model_cfg["target_dim"]))
    if enc[0].weight.shape[1] != w.input_dim or dec[-1].weight.shape[0] != w.target_dim:
        raise CheckpointError(f"{where}: weights {enc[0].weight.shape[1]}->"
                              f"{dec[-1].weight.shape[0]} do not fit the config "
                              f"{w.input_dim}->{w.target_dim}")
    return w


def load_policy_weights(run_dir: str | os.PathLike, weights: str = WEIGHTS
                        ) -> tuple[PolicyWeights, dict[str, Any]]:
    """(weights, config) of a run directory, read with safetensors' numpy API."""
    from safetensors import SafetensorError
    from safetensors.numpy import load_file

    cfg = read_config(run_dir)
    path = Path(run_dir) / weights
    if not path.is_file():
        raise CheckpointError(f"{path}: weights not found; finish or resume the run (`moveint "
                              "train --resume RUN_DIR`) or import one (`moveint import-checkpoint`)")
    try:
        arrays = load_file(str(path))
    except SafetensorError as exc:
        raise damaged_run_file(path, exc) from exc
    return policy_weights(arrays, cfg["model"], str(path)), cfg
