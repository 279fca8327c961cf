"""Training loops and run directories."""

from moveint.training.trainer import RECIPES, TrainConfig, train

__all__ = ["RECIPES", "TrainConfig", "train"]
