"""Training loops and run directories."""

from moveint.training.trainer import TrainConfig, train

__all__ = ["TrainConfig", "train"]
