"""Do the live frames follow the training data's convention? A check over an interaction's start.

One frame cannot reveal swapped axes, a mirrored arm, a reversed joint order, centimetres or
another origin: each is a plausible pose. The first ``CHECK_FRAMES`` frames of an interaction
can, against the per-coordinate mean and std of the training positions that every run stores
(``InteractionDataset.position_stats``): a coordinate whose mean lies more than ``Z_LIMIT``
stds away is reported. The report lists the simplest explanations that bring every coordinate
back within ``FIT_LIMIT`` stds: an origin shift, a reversed joint order, a unit scale (only when
the arm's segments are ~100 or ~1000 times the training ones) or an axis permutation / sign
flip, fewest changes first. Several can fit the same frames (a hanging arm mirrored in y looks
like an arm seen from an origin shifted in y); then each is named. Measured on nuisi-pepper in
session 6: the recorded test partners stay below 2 stds; a mirrored y scores 11, swapped y/z 6,
reversed joints 13, a 30 cm origin shift 9. It is a diagnostic: it warns and never changes the
frames.
"""

from __future__ import annotations

import itertools
from typing import NamedTuple

import numpy as np

from moveint.errors import MoveintWarning

CHECK_FRAMES = 30  # observations at the start of an interaction the check averages
Z_LIMIT = 4.0  # stds from the training mean that count as "another convention"
FIT_LIMIT = 2.5  # a proposed fix must bring every coordinate within this (test partners: < 2)
TIE = 0.75  # stds: explanations fitting this close to the best one are named too
STD_FLOOR = 0.03  # m: a coordinate that barely moved in training (a shoulder) still tolerates a
#                   different body by this much per std


class ConventionWarning(MoveintWarning):
    """Live observations look like another frame convention than the training data."""


class _AxisMap(NamedTuple):
    """new[..., i] = sign[i] * given[..., perm[i]], with what it changes and how to say it."""

    perm: list[int]
    sign: np.ndarray  # (3,)
    changes: frozenset[str]  # one entry per axis it alters (empty: the identity)
    text: str  # the instruction for the caller: "use your -y as x, use your x as y"


def _axis_maps() -> list[_AxisMap]:
    """The 48 signed permutations of x, y, z (the identity first)."""
    axes, out = "xyz", []
    for perm in itertools.permutations(range(3)):
        for sign in itertools.product((1, -1), repeat=3):
            moved = [(i, p, sg) for i, (p, sg) in enumerate(zip(perm, sign, strict=True))
                     if (p, sg) != (i, 1)]
            out.append(_AxisMap(list(perm), np.asarray(sign, dtype=np.float64),
                                frozenset(f"{axes[i]}={sg * (p + 1)}" for i, p, sg in moved),
                                ", ".join(f"use your {'-' if sg < 0 else ''}{axes[p]} as {axes[i]}"
                                          for i, p, sg in moved)))
    return out


_MAPS = _axis_maps()


def usable_stats(stats: object, n_pos: int) -> str | None:
    """None if ``stats`` can serve the check for ``n_pos`` positions, else why not."""
    if not isinstance(stats, dict) or not {"mean", "std"} <= set(stats):
        return "it has no 'mean' and 'std'"
    try:
        mean = np.asarray(stats["mean"], dtype=np.float64)
        std = np.asarray(stats["std"], dtype=np.float64)
    except (TypeError, ValueError):
        return "its mean / std are not numbers"
    if mean.shape != (n_pos,) or std.shape != (n_pos,):
        return f"it holds {mean.shape} / {std.shape} values for {n_pos} positions"
    if not (np.isfinite(mean).all() and np.isfinite(std).all()):
        return "it holds non-finite values"
    return None


def convention_mismatch(frames: np.ndarray, stats: dict, layout: tuple[str, ...]) -> str | None:
    """A message when ``frames`` (N, P) sit far from the training ``stats``; else None.

    ``stats`` must pass :func:`usable_stats`; ``frames`` are finite (the policy feeds only those).
    """
    if len(frames) == 0:
        return None
    mean = np.asarray(stats["mean"], dtype=np.float64)
    raw_std = np.asarray(stats["std"], dtype=np.float64)
    std = np.maximum(raw_std, STD_FLOOR)
    live = frames.mean(0)
    z = (live - mean) / std
    worst = int(np.argmax(np.abs(z)))
    if abs(z[worst]) <= Z_LIMIT:
        return None
    msg = (f"the first {len(frames)} observations of this interaction do not look like the "
           f"training data: {layout[worst]} averages {live[worst]:.3f} where the training frames "
           f"average {mean[worst]:.3f} ± {raw_std[worst]:.3f} ({abs(z[worst]):.0f} stds away, "
           f"each std counted as at least {STD_FLOOR:g})")
    fixes = explanations(live, mean, std)
    if fixes:
        msg += "; they fit the training data if you " + ", or if you ".join(fixes)
    joints = list(dict.fromkeys(name.rsplit(".", 1)[0] for name in layout))
    return (msg + ". Check the axes and their signs, left/right, the joint order ("
            f"{', '.join(joints)}), the units (metres) and the origin of the dataset's body frame "
            "(docs/runtime.md, 'Observations'); predictions from such frames are not meaningful")


def _segment_length(joints: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(joints, axis=0), axis=1).mean()) if len(joints) > 1 else 0.0


def explanations(live: np.ndarray, mean: np.ndarray, std: np.ndarray, most: int = 2) -> list[str]:
    """The best-fitting simple fixes that bring the live mean (P,) within ``FIT_LIMIT``.

    Candidates: an origin shift (one offset for every joint), reversing the joint order, a unit
    scale when the segments are ~100x / ~1000x the training ones, and the 47 axis maps; a map
    counts one change per axis it alters. All are linear, so they act on the mean frame.
    """
    joints = live.reshape(-1, 3)
    train = mean.reshape(-1, 3)
    ratio = _segment_length(joints) / max(_segment_length(train), 1e-9)
    scales = [(1.0, "")] + [(f, u) for f, u, lo, hi in ((0.01, "centimetres", 50, 200),
                                                         (0.001, "millimetres", 500, 2000))
                            if lo <= ratio <= hi]
    found: list[tuple[int, float, str, frozenset[str]]] = []  # (n changes, score, text, changes)

    def score(candidate: np.ndarray) -> float:
        return float(np.abs((candidate.reshape(-1) - mean) / std).max())

    w = 1.0 / std.reshape(-1, 3) ** 2  # the offset that best fits every joint (least squares)
    shift = (w * (joints - train)).sum(0) / w.sum(0)
    s = score(joints - shift)
    if s <= FIT_LIMIT:
        found.append((1, s, "subtract ({:.2f}, {:.2f}, {:.2f}) m from every joint (another "
                            "origin)".format(*shift), frozenset({"shift"})))
    for factor, unit in scales:
        for reverse in (False, True):
            j = (joints[::-1] if reverse else joints) * factor
            extra = frozenset({unit} if unit else set()) | frozenset({"reverse"} if reverse else set())
            lead = ([f"multiply by {factor:g} (the positions look like {unit})"] if unit else []) + (
                ["give the joints in the other order (yours come reversed)"] if reverse else [])
            for m in _MAPS:
                changes = m.changes | extra
                if not changes:
                    continue  # the frames as given: already known not to fit
                s = score(j[:, m.perm] * m.sign)
                if s <= FIT_LIMIT:
                    found.append((len(changes), s, " and ".join(lead + ([m.text] if m.text else [])),
                                  changes))
    if not found:
        return []
    # an exact inverse scores what real data scores (< 2); a shift (3 free numbers) can fit a
    # little better by construction, so near-ties are all named, best first; up to two
    # changes before anything more elaborate
    simple = sorted((f for f in found if f[0] <= 2), key=lambda f: f[1])
    pool = simple or sorted(found, key=lambda f: (f[0], f[1]))
    band = [f for f in pool if f[1] <= pool[0][1] + TIE]
    # a fix that adds changes to another one in the band explains nothing more: drop it
    keep = [f for f in band if not any(g[3] < f[3] for g in band)]
    return [f[2] for f in keep][:most]
