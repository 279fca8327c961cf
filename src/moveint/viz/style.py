"""Colours of the paper's figures (Fig. 4): human red, generated robot blue, ground truth black."""

from __future__ import annotations

import colorsys

HUMAN = (1.0, 0.0, 0.0)  # \textcolor{red}
ROBOT = (0.0, 0.0, 1.0)  # \textcolor{blue}
TRUTH = (0.0, 0.0, 0.0)
TORSO = (0.55, 0.55, 0.55)
# The paper's \definecolor{mygreen,mymagenta,myorange}, then further distinct colours that are
# neither red, blue nor black (so they never read as human / robot / ground truth).
_COMPONENTS = [
    (0.0, 0.5, 0.0), (0.75, 0.0, 0.75), (1.0, 0.6470588235294118, 0.0),
    (0.0, 0.75, 0.75), (0.55, 0.34, 0.29), (0.74, 0.74, 0.13), (0.58, 0.40, 0.74),
    (0.97, 0.51, 0.75), (0.5, 0.5, 0.5),
]


def component_colors(n: int) -> list[tuple[float, float, float]]:
    """One colour per mixture component: green, magenta, orange, then more distinct hues."""
    colors = list(_COMPONENTS[:n])
    extra = n - len(colors)
    for i in range(extra):  # beyond the palette: evenly spaced hues avoiding pure red / blue
        hue = (0.08 + 0.84 * (i + 0.5) / extra) % 1.0
        colors.append(colorsys.hsv_to_rgb(hue, 0.7, 0.65))
    return colors
