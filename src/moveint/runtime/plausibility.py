"""Do the live frames follow the training data's convention? A check over an interaction's start.

One frame cannot reveal swapped axes, a mirrored arm, a reversed joint order, centimetres or
another origin: each is a plausible pose. The first ``CHECK_FRAMES`` frames of an interaction
can, against the per-coordinate mean and std of the training positions that every run stores
(``InteractionDataset.position_stats``): a coordinate whose mean lies more than ``Z_LIMIT``
stds away is reported, with the axis permutation / sign flip, joint order or unit scale that
would bring the frames back in range if one does. The recorded test partners of NuiSI and YuMi
stay below 2 stds; a mirrored or reversed arm, centimetres or a 17 cm origin shift on NuiSI
score 5 to 500 (measured in session 6). It is a diagnostic: it warns and never changes the
frames.
"""

from __future__ import annotations

import itertools

import numpy as np

CHECK_FRAMES = 30  # observations at the start of an interaction the check averages
Z_LIMIT = 4.0  # stds from the training mean that count as "another convention"
STD_FLOOR = 0.03  # m: a coordinate that barely moved in training (a shoulder) still tolerates a
#                   different body by this much per std


class ConventionWarning(UserWarning):
    """Live observations look like another frame convention than the training data."""


def _signed_permutations() -> list[tuple[tuple[int, ...], tuple[int, ...]]]:
    perms = list(itertools.permutations(range(3)))
    signs = list(itertools.product((1, -1), repeat=3))
    return [(p, s) for p in perms for s in signs]


_MAPS = _signed_permutations()  # 48: identity first


def _z(frames: np.ndarray, mean: np.ndarray, std: np.ndarray) -> np.ndarray:
    return (frames.mean(0) - mean) / std


def _describe(perm: tuple[int, ...], sign: tuple[int, ...]) -> str:
    """'y replaced by -y, z replaced by x' for the axes that change."""
    axes = "xyz"
    return ", ".join(f"{axes[i]} replaced by {'-' if s < 0 else ''}{axes[p]}"
                     for i, (p, s) in enumerate(zip(perm, sign, strict=True))
                     if (p, s) != (i, 1))


def convention_mismatch(frames: np.ndarray, stats: dict, layout: tuple[str, ...]) -> str | None:
    """A message when ``frames`` (N, P) sit far from the training ``stats``; else None."""
    mean = np.asarray(stats["mean"], dtype=np.float64)
    std = np.maximum(np.asarray(stats["std"], dtype=np.float64), STD_FLOOR)
    if mean.shape != (frames.shape[1],):
        return None  # stats of another layout: nothing to compare against
    z = _z(frames, mean, std)
    worst = int(np.argmax(np.abs(z)))
    if abs(z[worst]) <= Z_LIMIT:
        return None
    msg = (f"the first {len(frames)} observations of this interaction do not look like the "
           f"training data: {layout[worst]} averages {frames[:, worst].mean():.3f} where the "
           f"training frames average {mean[worst]:.3f} ± {std[worst]:.3f} ({abs(z[worst]):.0f} "
           "stds away)")
    fix = _best_fix(frames, mean, std, float(np.abs(z).max()))
    if fix:
        msg += f"; the closest re-mapping that fits: {fix}"
    joints = list(dict.fromkeys(name.rsplit(".", 1)[0] for name in layout))
    return (msg + ". Check the axes and their signs, left/right, the joint order ("
            f"{', '.join(joints)}), the units (metres) and the origin of the dataset's body frame "
            "(docs/runtime.md, 'Observations'); predictions from such frames are not meaningful")


def _best_fix(frames: np.ndarray, mean: np.ndarray, std: np.ndarray, now: float) -> str | None:
    """The simplest re-mapping (axes, joint order, unit scale) that puts the means in range.

    The re-mappings are linear, so they act on the frames' mean: (J, 3) per candidate.
    """
    joints = frames.mean(0).reshape(-1, 3)  # (J, 3)
    perms = np.array([p for p, _ in _MAPS])  # (48, 3)
    signs = np.array([s for _, s in _MAPS], dtype=np.float64)  # (48, 3)
    best: tuple[float, str] | None = None
    for scale, unit in ((1.0, ""), (0.01, "centimetres"), (0.001, "millimetres")):
        for order, reverse in ((slice(None), False), (slice(None, None, -1), True)):
            j = joints[order] * scale
            mapped = j[:, perms].transpose(1, 0, 2) * signs[:, None, :]  # (48, J, 3)
            scores = np.abs((mapped.reshape(len(_MAPS), -1) - mean) / std).max(1)
            k = int(np.argmin(scores))
            score = float(scores[k])
            if score > Z_LIMIT or score >= now or (best is not None and score >= best[0]):
                continue
            what = []
            if unit:
                what.append(f"{unit} (multiply by {scale:g})")
            if reverse:
                what.append("the joints in reverse order")
            if k != 0:
                what.append(_describe(*_MAPS[k]))
            best = (score, " and ".join(what))
    return None if best is None else best[1]
