"""moveint: reactive human-robot interaction policies from demonstrations (MoVEInt and baselines).

The top-level names are loaded on first use, so ``import moveint`` (and the CLI's data
commands) stay fast and do not import PyTorch::

    import moveint
    run = moveint.train("nuisi-pepper", "runs/pepper-s0")      # moveint.training.train
    print(moveint.evaluate(run).scores)                         # moveint.evaluation.evaluate
"""

from __future__ import annotations

from importlib import import_module
from typing import Any

__version__ = "0.1.0"

_LAZY = {
    "train": ("moveint.training.trainer", "train"),
    "TrainConfig": ("moveint.training.trainer", "TrainConfig"),
    "evaluate": ("moveint.evaluation.evaluate", "evaluate"),
    "reproduce": ("moveint.evaluation.reproduce", "reproduce"),
    "compare": ("moveint.evaluation.compare", "compare"),
    "cross_validate": ("moveint.evaluation.crossval", "cross_validate"),
}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        module, attr = _LAZY[name]
        return getattr(import_module(module), attr)
    raise AttributeError(f"module 'moveint' has no attribute '{name}'")


def __dir__() -> list[str]:
    return sorted([*globals(), *_LAZY])


__all__ = ["__version__", *_LAZY]
