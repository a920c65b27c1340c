"""Tabular Q-learning and the sub-optimal demonstrator."""

import numpy as np
import pytest

from sonographer.errors import SonographerError
from sonographer.gridworld.demos import DemonstratorConfig, make_demonstrations
from sonographer.gridworld.qlearning import QLearningConfig, greedy_actions, q_learning, rollout
from sonographer.gridworld.world import GridWorld, make_target, random_starts


def test_greedy_ties_are_broken_at_random_and_reproducibly():
    q = np.array([[1.0, 3.0, 3.0, 0.0]] * 4000)
    a = greedy_actions(q, np.random.default_rng(0))
    assert set(np.unique(a)) == {1, 2}
    assert 0.45 < np.mean(a == 1) < 0.55
    np.testing.assert_array_equal(a, greedy_actions(q, np.random.default_rng(0)))


def test_converged_q_learning_walks_shortest_paths():
    # alpha = 1 on a deterministic 5 x 5 grid with lots of exploration converges to Q*: the greedy
    # policy then reaches the target in exactly the Manhattan distance from every cell.
    world = GridWorld(size=5)
    nxt = world.next_state_table()
    target = np.zeros((1, world.n_states), bool)
    target[0, world.index(1, 3)] = True
    config = QLearningConfig(alpha=1.0, gamma=0.9, epsilon=0.5, episodes=3000, max_steps=50)
    Q = q_learning(nxt, target.astype(float), target, ~target, config, np.random.default_rng(0))
    starts = np.flatnonzero(~target[0])[None]
    runs = rollout(Q, nxt, starts, target, 50, np.random.default_rng(1))
    assert runs.reached.all()
    rc = world.cell_coordinates()
    manhattan = np.abs(rc[starts[0]] - rc[world.index(1, 3)]).sum(axis=1)
    np.testing.assert_array_equal(runs.lengths[0], manhattan)
    # Q*(s, a) = gamma^(d(next) ) for the move that arrives: e.g. one step away the best value is 1.
    assert Q[0, world.index(1, 2)].max() == pytest.approx(1.0)
    assert Q[0, world.index(1, 1)].max() == pytest.approx(0.9)


def test_q_learning_reaches_the_target_with_the_ground_truth_reward():
    # The paper's evaluation budget: 500 episodes of at most 100 steps on the 20 x 20 grid.
    world = GridWorld()
    nxt = world.next_state_table()
    rng = np.random.default_rng(3)
    targets = np.stack([make_target(world, kind, rng) for kind in ("point", "point", "line", "line")])
    Q = q_learning(nxt, targets.astype(float), targets, ~targets, QLearningConfig(), rng)
    starts = np.stack([random_starts(t, 20, rng) for t in targets])
    runs = rollout(Q, nxt, starts, targets, 100, rng)
    assert runs.reached.mean() >= 0.9
    assert targets[np.arange(4)[:, None], runs.final][runs.reached].all()


def test_rollout_records_connected_trajectories():
    world = GridWorld(size=6)
    nxt = world.next_state_table()
    rng = np.random.default_rng(0)
    target = np.zeros((2, world.n_states), bool)
    target[:, 0] = True
    Q = rng.random((2, world.n_states, 4))
    runs = rollout(Q, nxt, np.array([[35, 20, 7], [1, 14, 30]]), target, 30, rng, epsilon=0.3)
    for b in range(2):
        for k in range(3):
            path = runs.trajectory(b, k)
            assert len(path) == runs.lengths[b, k] + 1
            assert all(path[i + 1] in nxt[path[i]] for i in range(len(path) - 1))
            assert runs.reached[b, k] == (path[-1] == 0)


def test_config_rejects_bad_values():
    with pytest.raises(SonographerError, match="gamma"):
        QLearningConfig(gamma=1.0)
    with pytest.raises(SonographerError, match="alpha"):
        QLearningConfig(alpha=0.0)


def test_demonstrations_end_on_the_target_and_are_sub_optimal():
    world = GridWorld()
    rng = np.random.default_rng(0)
    targets = np.stack([make_target(world, "point", rng), make_target(world, "line", rng)])
    demos, stats = make_demonstrations(world, targets, np.array([5, 10]), DemonstratorConfig(), rng)
    assert [len(d) for d in demos] == [5, 10]
    nxt = world.next_state_table()
    rc = world.cell_coordinates()
    detours = []
    for b in range(2):
        for demo in demos[b]:
            assert targets[b, demo[-1]] and not targets[b, demo[:-1]].any()
            assert 2 <= len(demo) <= 101
            assert all(demo[i + 1] in nxt[demo[i]] for i in range(len(demo) - 1))
            shortest = np.abs(rc[np.flatnonzero(targets[b])] - rc[demo[0]]).sum(axis=1).min()
            detours.append(len(demo) - 1 - shortest)
    assert max(detours) > 0  # at least one demonstration is not a shortest path
    assert np.all((stats["success_rate"] > 0) & (stats["success_rate"] < 1))
