"""Figures of a run: the paper's Fig. 4 per trajectory, animations, training curves, HTML report.

>>> from moveint import viz                                    # doctest: +SKIP
>>> fig = viz.plot_trajectory("runs/nuisi-hhi/moveint-seed0", trajectory=3)
>>> viz.animate_trajectory("runs/nuisi-hhi/moveint-seed0", 3, out="t3.gif")
>>> viz.write_report(["runs/nuisi-hhi/moveint-seed0"], "report.html")

Everything renders on matplotlib ``Figure`` objects with an Agg canvas (no pyplot, no change of
the global backend). Attributes are imported lazily so ``import moveint.viz`` stays cheap.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

_EXPORTS = {
    "plot_trajectory": "moveint.viz.figures",
    "plot_training_curves": "moveint.viz.figures",
    "figure_for": "moveint.viz.figures",
    "save_figure": "moveint.viz.figures",
    "animate_trajectory": "moveint.viz.animation",
    "write_report": "moveint.viz.report",
    "trajectory_prediction": "moveint.viz.data",
    "TrajectoryPrediction": "moveint.viz.data",
    "place_partner": "moveint.viz.data",
    "component_colors": "moveint.viz.style",
}

__all__ = [
    "TrajectoryPrediction",
    "animate_trajectory",
    "component_colors",
    "figure_for",
    "place_partner",
    "plot_training_curves",
    "plot_trajectory",
    "save_figure",
    "trajectory_prediction",
    "write_report",
]

if TYPE_CHECKING:
    from moveint.viz.animation import animate_trajectory
    from moveint.viz.data import TrajectoryPrediction, place_partner, trajectory_prediction
    from moveint.viz.figures import figure_for, plot_training_curves, plot_trajectory, save_figure
    from moveint.viz.report import write_report
    from moveint.viz.style import component_colors


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        value = getattr(importlib.import_module(_EXPORTS[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'moveint.viz' has no attribute '{name}'")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
