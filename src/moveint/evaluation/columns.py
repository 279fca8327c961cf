"""Aligned text columns for own action names: wide characters (CJK, emoji) take two terminal
cells and combining marks none, so ``str.ljust`` / ``f"{s:<20}"`` would misalign the tables."""

from __future__ import annotations

import math
import unicodedata
from collections.abc import Iterable


def cells(text: str) -> int:
    """Terminal cells ``text`` takes (East Asian wide / full-width: 2, combining marks: 0)."""
    return sum(0 if unicodedata.combining(c) else
               2 if unicodedata.east_asian_width(c) in "WF" else 1 for c in text)


def left(text: str, width: int) -> str:
    return text + " " * max(0, width - cells(text))


def right(text: str, width: int) -> str:
    return " " * max(0, width - cells(text)) + text


def label_width(names: Iterable[str], minimum: int = 20) -> int:
    """Width of a first column that holds every name with two cells to spare."""
    return max([minimum, *(cells(n) + 2 for n in names)])


def num(v: float, like: float | None = None) -> str:
    """A score as tables print it: 3 decimals (Table II's form), or ``8.30e-05`` when the value
    it goes with (``like``, e.g. the row's mean; default ``v``) would print as 0.000 (an own
    dataset's small errors)."""
    ref = abs(v if like is None else like)
    if not (math.isfinite(v) and math.isfinite(ref)) or ref == 0 or ref >= 5e-4:
        return f"{v:.3f}"
    return f"{v:.2e}"


def spread(std: float | None, mean: float) -> str:
    """A std as tables print it, in its mean's form; None (one seed: no spread) is "n/a"."""
    return "n/a" if std is None else num(std, mean)


def pm(mean: float, std: float | None) -> str:
    """``mean ± std`` with ``num``: the std takes the mean's form (``spread``)."""
    return f"{num(mean)} ± {spread(std, mean)}"
