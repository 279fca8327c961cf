"""MoVEInt behind the common method interface."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np
import torch

from moveint.datasets import DatasetInfo, Trajectory
from moveint.models.moveint import MoVEInt, MoVEIntConfig
from moveint.training import checkpoint as ck
from moveint.training.methods import Method, register
from moveint.training.trainer import TrainConfig, train, with_defaults


def load_model(run_dir: str | os.PathLike, weights: str = ck.BEST) -> tuple[MoVEInt, dict]:
    """Rebuild the model of a MoVEInt run directory from its config and safetensors weights."""
    return ck.load_run(run_dir, "moveint",
                       lambda m: MoVEInt(MoVEIntConfig.from_dict(m)), weights)


class MoVEIntPredictor:
    """Online prediction: GRU from a zero state over the windows, combined mean decoded."""

    def __init__(self, model: MoVEInt, config: dict[str, Any]) -> None:
        self.model, self.config = model, config

    def predict_trajectory(self, traj: Trajectory, info: DatasetInfo) -> dict[str, np.ndarray]:
        x, _ = traj.samples(info.window)
        out = self.model.predict(torch.tensor(x, dtype=torch.float32), components=True)
        return {k: v.numpy() for k, v in out.items()}


def _fit(dataset: str, run_dir: Path, *, seed: int = 0, epochs: int = 400,
         data_dir: str | os.PathLike | None = None, resume: bool = True, progress: bool = True,
         **train_kw: Any) -> Path:
    return train(dataset, run_dir, config=TrainConfig(seed=seed, epochs=epochs, **train_kw),
                 resume=resume, data_dir=data_dir, progress=progress)


def _load(run_dir: Path) -> MoVEIntPredictor:
    return MoVEIntPredictor(*load_model(run_dir))


register(Method("moveint", "MoVEInt (Prasad et al. 2024): recurrent MDN prior + robot VAE",
                _fit, _load, stored_settings=with_defaults))
