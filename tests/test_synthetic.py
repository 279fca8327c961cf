"""The generated default dataset: layout, determinism, kinematics, and that it is learnable."""

from __future__ import annotations

import numpy as np
import pytest

from moveint.datasets import synthetic

W = 5


@pytest.fixture(scope="module")
def data() -> dict[str, np.ndarray]:
    return synthetic.generate()


def _features(pos: np.ndarray) -> np.ndarray:
    """Per-frame ``[pos(9), vel(9)]``; velocity is the first difference, 0 for the first frame."""
    return np.concatenate([pos, np.diff(pos, axis=0, prepend=pos[:1])], axis=1)


def _windows(trajectories: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Inputs (person 1, frames k..k+4), targets (person 2, frames k+5..k+9), and the
    constant-per-window prediction (person 1's last observed frame repeated w times)."""
    xs, ys, last = [], [], []
    for traj in trajectories:
        human, partner = _features(traj[:, :9]), _features(traj[:, 9:])
        for k in range(len(traj) + 1 - 2 * W):
            xs.append(human[k:k + W].ravel())
            ys.append(partner[k + W:k + 2 * W].ravel())
            last.append(np.tile(human[k + W - 1], W))
    return np.array(xs), np.array(ys), np.array(last)


def test_deterministic_in_seed(data: dict[str, np.ndarray]) -> None:
    again, other = synthetic.generate(seed=0), synthetic.generate(seed=1)
    assert again.keys() == data.keys() == other.keys()
    for key in ("train", "test"):
        np.testing.assert_array_equal(again[f"{key}_labels"], data[f"{key}_labels"])
        for a, b in zip(again[f"{key}_data"], data[f"{key}_data"], strict=True):
            assert a.tobytes() == b.tobytes()
        assert not any(a.shape == b.shape and np.array_equal(a, b)
                       for a, b in zip(other[f"{key}_data"], data[f"{key}_data"], strict=False))


def test_counts_do_not_change_other_demonstrations(data: dict[str, np.ndarray]) -> None:
    more = synthetic.generate(n_train_per_action=9)
    for a, b in zip(more["test_data"], data["test_data"], strict=True):
        assert np.array_equal(a, b)
    assert np.array_equal(more["train_data"][0], data["train_data"][0])


def test_layout(data: dict[str, np.ndarray]) -> None:
    n_actions = len(synthetic.ACTION_NAMES)
    assert n_actions >= 4 and len(set(synthetic.ACTION_NAMES)) == n_actions
    assert synthetic.SAMPLE_RATE == 30.0
    assert set(data) == {"train_data", "train_labels", "test_data", "test_labels"}
    for split, per_action in (("train", 8), ("test", 3)):
        trajs, labels = data[f"{split}_data"], data[f"{split}_labels"]
        assert trajs.dtype == object and trajs.ndim == 1
        assert labels.dtype == np.float64 and labels.shape == trajs.shape
        assert np.all(np.diff(labels) >= 0)
        np.testing.assert_array_equal(np.bincount(labels.astype(int)), [per_action] * n_actions)
        for traj in trajs:
            assert traj.dtype == np.float64 and traj.ndim == 2 and traj.shape[1] == 18
            assert 2 * W <= len(traj) and 60 <= len(traj) <= 150
            assert np.isfinite(traj).all()


def test_body_frames_and_segment_lengths(data: dict[str, np.ndarray]) -> None:
    for traj in np.concatenate([data["train_data"], data["test_data"]]):
        for person in (traj[:, :9], traj[:, 9:]):
            shoulder, elbow, wrist = person[:, 0:3], person[:, 3:6], person[:, 6:9]
            assert np.abs(shoulder - [0.0, -0.17, 0.0]).max() < 0.15
            assert wrist[0, 2] < shoulder[0, 2] - 0.35 and wrist[-1, 2] < shoulder[-1, 2] - 0.35
            for seg, nominal in ((elbow - shoulder, 0.28), (wrist - elbow, 0.26)):
                length = np.linalg.norm(seg, axis=1)
                assert abs(length.mean() / nominal - 1) < 0.12
                assert length.std() < 0.01


def test_actions_differ(data: dict[str, np.ndarray]) -> None:
    """The mean wrist path of each action (resampled to 50 points) is far from every other's."""
    grid = np.linspace(0, 1, 50)

    def path(traj: np.ndarray) -> np.ndarray:
        u = np.linspace(0, 1, len(traj))
        return np.stack([np.interp(grid, u, traj[:, c]) for c in (6, 7, 8)], axis=1)

    labels = data["train_labels"]
    means = [np.mean([path(t) for t in data["train_data"][labels == a]], axis=0)
             for a in range(len(synthetic.ACTION_NAMES))]
    for i in range(len(means)):
        for j in range(i):
            assert np.sqrt(np.mean(np.sum((means[i] - means[j]) ** 2, axis=1))) > 0.05


def test_partner_is_predictable_from_the_leaders_recent_past(
        data: dict[str, np.ndarray]) -> None:
    x_train, y_train, _ = _windows(data["train_data"])
    x_test, y_test, last_test = _windows(data["test_data"])
    x_mean, x_std = x_train.mean(0), x_train.std(0) + 1e-8
    y_mean = y_train.mean(0)

    def design(x: np.ndarray) -> np.ndarray:
        return np.concatenate([(x - x_mean) / x_std, np.ones((len(x), 1))], axis=1)

    lam = 1e-2 * len(x_train)
    a = design(x_train)
    reg = np.sqrt(lam) * np.eye(a.shape[1])
    reg[-1, -1] = 0.0  # no penalty on the bias
    coef, *_ = np.linalg.lstsq(np.concatenate([a, reg]),
                               np.concatenate([y_train - y_mean, np.zeros_like(reg[:, :90])]),
                               rcond=None)
    ridge = np.mean((design(x_test) @ coef + y_mean - y_test) ** 2)
    constant = np.mean((y_mean - y_test) ** 2)
    copy_last = np.mean((last_test - y_test) ** 2)
    assert ridge < 0.3 * constant
    # Holding the leader's last pose ignores the lag and the partner's own arm: far worse.
    assert ridge < 0.5 * copy_last


def test_unit_names_the_measure_not_the_papers_label() -> None:
    from moveint.datasets import registry

    # the "(paper's 'cm')" gloss belongs to nuisi-hhi, whose Table II column the paper labels cm
    assert registry.info("synthetic").error_unit == "x100 (m)^2"
    assert registry.info("nuisi-hhi").error_unit == "x100 (paper's 'cm')"
