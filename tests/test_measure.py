"""The Table II error measure (PROTOCOL.md §3) on hand-computed examples."""

from __future__ import annotations

import numpy as np
import pytest

from moveint.evaluation.measure import mean_of_actions, pool_by_action, window_errors


def test_cartesian_window_error_hand_computed():
    # w = 2 frames, G = 2 groups, C = 3 coords -> 12 values per window
    target = np.zeros((1, 12))
    pred = np.zeros((1, 12))
    pred[0, 0:3] = [1, 1, 1]  # frame 0, group 0: squared sum 3
    pred[0, 9:12] = [0, 0, 2]  # frame 1, group 1: squared sum 4
    # sum over C -> [[3, 0], [0, 4]]; mean over G and w -> 7 / 4
    assert window_errors(pred, target, 2, 2, 3)[0] == pytest.approx(1.75)


def test_joint_window_error_is_mean_squared_error():
    rng = np.random.default_rng(0)
    pred, target = rng.normal(size=(4, 20)), rng.normal(size=(4, 20))
    np.testing.assert_allclose(window_errors(pred, target, 5, 4, 1),
                               ((pred - target) ** 2).mean(1))


def test_pool_by_action_population_std_and_scale():
    errors = [np.array([1.0, 3.0]), np.array([5.0]), np.array([2.0])]
    scores = pool_by_action(errors, [0, 0, 1], ["a", "b"], scale=100)
    assert scores[0].mean == pytest.approx(300.0)
    assert scores[0].std == pytest.approx(np.std([100, 300, 500]))  # ddof = 0
    assert (scores[0].windows, scores[0].trajectories) == (3, 2)
    assert scores[1].mean == pytest.approx(200.0) and scores[1].std == 0.0
    assert mean_of_actions(scores) == pytest.approx(250.0)


def test_shape_mismatch_is_an_error():
    with pytest.raises(ValueError, match="must both be"):
        window_errors(np.zeros((2, 20)), np.zeros((2, 35)), 5, 4, 1)
