"""Models: shared blocks, MoVEInt, and the baselines."""

from moveint.models.moveint import MoVEInt, MoVEIntConfig

__all__ = ["MoVEInt", "MoVEIntConfig"]
