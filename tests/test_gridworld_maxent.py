"""Maximum-entropy IRL: state-visitation frequencies on a 3 x 3 grid against hand and brute-force answers."""

import itertools
import math

import numpy as np
import pytest

from sonographer.gridworld.maxent import (MaxEntConfig, expected_visitation_counts, local_action_probabilities,
                                          maxent_irl, maxent_objective, visitation_counts)
from sonographer.gridworld.world import GridWorld

WORLD = GridWorld(size=3)
NEXT = WORLD.next_state_table()  # cells 0 1 2 / 3 4 5 / 6 7 8; moves up, down, left, right


def test_uniform_reward_one_step_from_the_corner_by_hand():
    # theta = 0: every action equally likely; from cell 0, up and left bump (stay), down -> 3, right -> 1.
    mu = expected_visitation_counts(np.zeros((1, 9)), NEXT, np.array([0]), np.array([1]), np.array([0]))
    expected = np.zeros(9)
    expected[[0, 1, 3]] = [1.5, 0.25, 0.25]
    np.testing.assert_allclose(mu[0], expected)


def test_one_step_with_a_reward_by_hand():
    # r(1) = 1: P(right | 0) = e / (3 + e); the other three actions share the rest.
    theta = np.zeros((1, 9))
    theta[0, 1] = 1.0
    mu = expected_visitation_counts(theta, NEXT, np.array([0]), np.array([1]), np.array([0]))
    e = math.e
    expected = np.zeros(9)
    expected[[0, 1, 3]] = [1 + 2 / (3 + e), e / (3 + e), 1 / (3 + e)]
    np.testing.assert_allclose(mu[0], expected)


def _brute_force_counts(theta, start, horizon):
    """Expected visits under P(path) ~ exp(sum of r over visited cells), all 4^T action sequences."""
    weights, visits = [], []
    for actions in itertools.product(range(4), repeat=horizon):
        s, path = start, [start]
        for a in actions:
            s = NEXT[s, a]
            path.append(s)
        weights.append(math.exp(sum(theta[c] for c in path)))
        v = np.zeros(9)
        np.add.at(v, path, 1.0)
        visits.append(v)
    w = np.array(weights) / sum(weights)
    return w @ np.array(visits)


@pytest.mark.parametrize("horizon", [2, 3, 4])
def test_visitation_frequencies_match_the_path_distribution(horizon):
    rng = np.random.default_rng(horizon)
    theta = rng.normal(size=9)
    for start in (0, 4, 7):
        mu = expected_visitation_counts(theta[None], NEXT, np.array([start]), np.array([horizon]), np.array([0]))
        np.testing.assert_allclose(mu[0], _brute_force_counts(theta, start, horizon), rtol=1e-10)
        assert mu[0].sum() == pytest.approx(horizon + 1)


def test_demonstrations_of_one_task_add_up_and_tasks_stay_apart():
    rng = np.random.default_rng(0)
    theta = rng.normal(size=(2, 9))
    starts, horizons, owners = np.array([0, 8, 4]), np.array([3, 1, 2]), np.array([0, 0, 1])
    together = expected_visitation_counts(theta, NEXT, starts, horizons, owners)
    task0 = sum(_brute_force_counts(theta[0], s, h) for s, h in [(0, 3), (8, 1)])
    np.testing.assert_allclose(together[0], task0, rtol=1e-10)
    np.testing.assert_allclose(together[1], _brute_force_counts(theta[1], 4, 2), rtol=1e-10)


def test_policy_probabilities_are_normalized():
    pi = local_action_probabilities(np.random.default_rng(1).normal(size=(2, 9)), NEXT, 5)
    np.testing.assert_allclose(pi.sum(axis=3), 1.0)


def test_maxent_rewards_the_cells_the_demonstrations_visit():
    # Every demonstration walks along the top row 0 -> 1 -> 2 in two moves.  The expected visits must
    # come to match the demonstrations' (the gradient vanishes), which needs the end cell 2 to carry the
    # largest reward; the forced start cell 0 is penalized (paths that linger there are unlikely).
    demos = [[np.array([0, 1, 2])] * 3]
    theta = maxent_irl(demos, NEXT, MaxEntConfig(iterations=200))
    assert theta[0].argmax() == 2
    assert theta[0, 0] < theta[0, 1] < theta[0, 2]
    mu = expected_visitation_counts(theta, NEXT, np.array([0, 0, 0]), np.array([2, 2, 2]), np.zeros(3, int))
    empirical = visitation_counts(demos[0], 9).sum(axis=0)
    assert np.abs(mu[0] - empirical).max() < 0.2
    assert theta.mean() == pytest.approx(0.0, abs=1e-12)


def test_objective_is_minus_the_log_likelihood_and_its_gradient_is_exact():
    rng = np.random.default_rng(2)
    demos = [np.array([0, 1, 4, 5]), np.array([8, 5]), np.array([3, 4, 4])]
    owners = np.array([0, 0, 1])
    theta = rng.normal(size=(2, 9))
    value, gradient = maxent_objective(theta, NEXT, demos, owners, l2=0.1)
    # By definition: P(demo) = exp(sum of r over its cells) / sum over all 4^T action sequences.
    expected = 0.0
    for b, group in ((0, demos[:2]), (1, demos[2:])):
        for demo in group:
            horizon = len(demo) - 1
            log_z = math.log(sum(math.exp(sum(theta[b][c] for c in _path(demo[0], actions)))
                                 for actions in itertools.product(range(4), repeat=horizon)))
            expected -= (theta[b][demo].sum() - log_z) / len(group)
        expected += 0.05 * (theta[b] ** 2).sum()
    assert value == pytest.approx(expected, rel=1e-10)
    step = 1e-6
    for b, s in [(0, 0), (0, 5), (1, 4), (1, 8)]:
        shifted = theta.copy()
        shifted[b, s] += step
        numeric = (maxent_objective(shifted, NEXT, demos, owners, l2=0.1)[0] - value) / step
        assert gradient[b, s] == pytest.approx(numeric, abs=1e-4)


def _path(start, actions):
    s, path = start, [start]
    for a in actions:
        s = NEXT[s, a]
        path.append(s)
    return path
