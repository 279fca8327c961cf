"""The dataset object every model trains and is evaluated on."""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field

import numpy as np

from moveint.datasets.windowing import WINDOW, make_samples, num_windows


@dataclass(frozen=True)
class DatasetInfo:
    """What a dataset is: its file, rate, units, feature layout and Table II error measure."""

    name: str
    description: str
    action_names: tuple[str, ...]
    sample_rate: float  # Hz, after resampling
    source_rate: float  # Hz, as recorded upstream
    human_layout: tuple[str, ...]  # one name per per-frame human feature column
    robot_layout: tuple[str, ...]  # one name per per-frame robot feature column
    human_units: str
    robot_units: str
    # Table II measure: each target window is viewed as (w, G, C): sum over C, mean over G, w.
    error_groups: int
    error_coords: int
    error_scale: float  # 100 for Cartesian rows ("cm" in the paper), 1 for joint angles
    error_unit: str
    file: str | None = None  # path relative to the data directory
    url: str | None = None
    sha256: str | None = None
    source: str = ""
    window: int = WINDOW
    robot_is_cartesian: bool = False
    # True when velocities were differenced at source_rate before resampling (HRI-Yumi); False
    # when taken at sample_rate (after any resampling). The runtime follows the same rule.
    velocity_before_resampling: bool = False

    @property
    def input_dim(self) -> int:
        return self.window * len(self.human_layout)

    @property
    def target_dim(self) -> int:
        return self.window * len(self.robot_layout)


@dataclass
class Trajectory:
    """One demonstration after preprocessing: per-frame features of both agents."""

    human: np.ndarray  # (T, Dh) float64
    robot: np.ndarray  # (T, Dr) float64
    action: int
    index: int  # position in the upstream split
    raw: np.ndarray | None = field(default=None, repr=False)  # upstream array, untouched

    @property
    def length(self) -> int:
        return len(self.human)

    def samples(self, w: int = WINDOW) -> tuple[np.ndarray, np.ndarray]:
        """(inputs (K, w Dh), targets (K, w Dr)) with K = T + 1 - 2w (PROTOCOL.md §2)."""
        return make_samples(self.human, self.robot, w)


@dataclass
class InteractionDataset(Sequence[Trajectory]):
    """The trajectories of one split of one dataset, plus what they are (``info``)."""

    info: DatasetInfo
    split: str
    trajectories: list[Trajectory]

    def __len__(self) -> int:
        return len(self.trajectories)

    def __getitem__(self, i: int) -> Trajectory:  # type: ignore[override]
        return self.trajectories[i]

    def __iter__(self) -> Iterator[Trajectory]:
        return iter(self.trajectories)

    @property
    def name(self) -> str:
        return self.info.name

    @property
    def actions(self) -> np.ndarray:
        return np.array([t.action for t in self.trajectories], dtype=int)

    def action_name(self, i: int) -> str:
        return self.info.action_names[self.trajectories[i].action]

    def samples(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        """Windowed (input, target) samples of trajectory ``i``."""
        return self.trajectories[i].samples(self.info.window)

    def all_samples(self) -> tuple[np.ndarray, np.ndarray]:
        """All windows of the split stacked: (N, input_dim), (N, target_dim)."""
        pairs = [self.samples(i) for i in range(len(self))]
        return np.concatenate([p[0] for p in pairs]), np.concatenate([p[1] for p in pairs])

    def num_windows(self) -> int:
        return sum(num_windows(t.length, self.info.window) for t in self.trajectories)

    def per_action(self) -> dict[int, dict[str, int]]:
        """Per action id: trajectory count, window count and frame-length range."""
        out: dict[int, dict[str, int]] = {}
        for t in self.trajectories:
            row = out.setdefault(t.action, {"trajectories": 0, "windows": 0,
                                            "min_len": t.length, "max_len": t.length})
            row["trajectories"] += 1
            row["windows"] += num_windows(t.length, self.info.window)
            row["min_len"] = min(row["min_len"], t.length)
            row["max_len"] = max(row["max_len"], t.length)
        return dict(sorted(out.items()))

    def position_stats(self) -> dict[str, object]:
        """Mean and std over every frame of the human *positions* (the runtime's observations).

        Stored with a run, so the streaming policy can tell when live frames follow another
        convention (axes, joint order, units, origin) than the training data.
        """
        n_pos = len(self.info.human_layout) // 2
        frames = np.concatenate([t.human[:, :n_pos] for t in self.trajectories])
        return {"mean": frames.mean(0).tolist(), "std": frames.std(0).tolist(),
                "frames": int(len(frames))}

    def subset(self, indices: Sequence[int], split: str | None = None) -> InteractionDataset:
        return InteractionDataset(self.info, split or self.split,
                                  [self.trajectories[i] for i in indices])


MIN_TO_HOLD_OUT = 3  # trajectories of an action before a hold-out takes at least one of them


def uncovered_actions(ds: InteractionDataset, held: InteractionDataset) -> list[str]:
    """Names of ``ds``'s actions of which ``held`` (a hold-out of it) has no trajectory."""
    kept = set(np.asarray(held.actions).tolist())
    return [ds.info.action_names[a] for a in np.unique(ds.actions) if a not in kept]


def hold_out_rule(ds: InteractionDataset) -> str:
    """Why a hold-out of ``ds`` may miss an action: the rule and the counts, for messages."""
    counts = np.bincount(ds.actions, minlength=len(ds.info.action_names)).tolist()
    return (f"an action needs >= {MIN_TO_HOLD_OUT} training trajectories to give one; counts "
            f"per action: {counts}")


def split_validation(dataset: InteractionDataset, fraction: float = 0.15, seed: int = 0
                     ) -> tuple[InteractionDataset, InteractionDataset]:
    """Carve a validation split out of training trajectories, per action (stratified).

    Each action keeps at least one training trajectory and gives ``round(fraction * n)``
    trajectories (at least 1 when it has 3 or more) to validation; ``fraction = 0`` holds out
    nothing (an empty validation split: train on everything). The choice depends only on
    ``seed`` (not the training seed), so every run and every method validates on the same
    trajectories. Returns (fit, val).
    """
    if dataset.split != "train":
        raise ValueError(f"validation is carved out of the train split, not '{dataset.split}'")
    rng = np.random.default_rng(seed)
    fit_idx: list[int] = []
    val_idx: list[int] = []
    actions = dataset.actions
    for a in np.unique(actions):
        idx = np.flatnonzero(actions == a)
        n_val = int(round(fraction * len(idx)))
        if len(idx) >= MIN_TO_HOLD_OUT and fraction > 0:
            n_val = max(n_val, 1)
        n_val = min(n_val, len(idx) - 1)
        chosen = set(rng.permutation(idx)[:n_val].tolist())
        val_idx += [int(i) for i in idx if i in chosen]
        fit_idx += [int(i) for i in idx if i not in chosen]
    return dataset.subset(sorted(fit_idx), "fit"), dataset.subset(sorted(val_idx), "val")
