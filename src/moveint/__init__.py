"""moveint: reactive human-robot interaction policies from demonstrations (MoVEInt and baselines)."""

__version__ = "0.1.0"
