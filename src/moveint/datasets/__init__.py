"""Data layer: upstream formats (safely unpickled), registry, windowing, retargeting, download."""

from moveint.datasets.base import DatasetInfo, InteractionDataset, Trajectory, split_validation
from moveint.datasets.registry import info, is_present, load, names, search_dirs

__all__ = ["DatasetInfo", "InteractionDataset", "Trajectory", "info", "is_present", "load",
           "names", "search_dirs", "split_validation"]
