"""Data layer: upstream formats (safely unpickled), own demonstrations, registry, windowing,
retargeting, download."""

from moveint.datasets.base import (
    DatasetInfo,
    InteractionDataset,
    Trajectory,
    hold_out_rule,
    split_validation,
    uncovered_actions,
)
from moveint.datasets.demos import save_demos
from moveint.datasets.registry import (
    data_record,
    dataset_source,
    info,
    info_for_run,
    is_present,
    load,
    load_for_run,
    name_of,
    names,
    search_dirs,
)

__all__ = ["DatasetInfo", "InteractionDataset", "Trajectory", "data_record", "dataset_source",
           "info", "info_for_run", "is_present", "load", "load_for_run", "name_of", "names",
           "save_demos", "search_dirs", "split_validation", "hold_out_rule",
           "uncovered_actions"]
