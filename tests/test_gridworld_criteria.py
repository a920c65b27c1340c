"""Success criteria on hand-made reward maps: point-style (the map's maximum) versus target-sized."""

import numpy as np
import pytest

from sonographer.errors import SonographerError
from sonographer.gridworld.criteria import argmax_on_target, goal_mask, target_goal_mask, target_recovered
from sonographer.gridworld.world import GridWorld

WORLD = GridWorld(size=8)
COORDS = WORLD.cell_coordinates()


def _line_target() -> np.ndarray:
    """Horizontal line (row 3, columns 1..5)."""
    mask = np.zeros(WORLD.n_states, dtype=bool)
    mask[[WORLD.index(3, c) for c in range(1, 6)]] = True
    return mask


def _distance_map(cells: np.ndarray) -> np.ndarray:
    """Minus the Manhattan distance of every cell to the nearest of ``cells``: peaks on all of them."""
    goal = COORDS[np.flatnonzero(cells)]
    return -np.abs(COORDS[:, None, :] - goal[None]).sum(axis=2).min(axis=1).astype(float)


def test_a_map_peaking_on_one_end_of_a_line_passes_point_style_only():
    line = _line_target()
    end = np.zeros_like(line)
    end[WORLD.index(3, 1)] = True
    one_end = _distance_map(end)[None]  # highest on (3, 1), falling off with the distance to it
    targets = line[None]
    assert argmax_on_target(one_end, targets).all()  # point-style: the maximum lies on the line
    np.testing.assert_array_equal(goal_mask(one_end, 0.0)[0], end)
    assert not target_recovered(one_end, targets).any()  # target-sized: the line is not on top
    goal = target_goal_mask(one_end, targets.sum(axis=1))[0]
    # The 5 best cells: the end (distance 0) and its four neighbours at distance 1: (3, 2) on the
    # line, (2, 1), (4, 1) and (3, 0) off it; 2 of the 5 on the line.
    assert goal.sum() == 5 and (goal & line).sum() == 2
    assert goal[WORLD.index(2, 1)] and goal[WORLD.index(4, 1)] and not goal[WORLD.index(3, 3)]


def test_a_map_covering_the_line_passes_both():
    line = _line_target()
    whole = _distance_map(line)[None]
    assert target_recovered(whole, line[None]).all()
    assert argmax_on_target(whole, line[None]).all()
    np.testing.assert_array_equal(target_goal_mask(whole, 5)[0], line)
    # Any increasing transform gives the same verdict.
    assert target_recovered(np.exp(3 * whole), line[None]).all()
    # The same map with one line cell dropped below an off-line cell fails.
    dented = whole.copy()
    dented[0, WORLD.index(3, 3)] = -1.5
    assert not target_recovered(dented, line[None]).any()
    assert argmax_on_target(dented, line[None]).all()


def test_point_target_criteria_agree_and_reject_ties():
    point = np.zeros(WORLD.n_states, dtype=bool)
    point[WORLD.index(5, 2)] = True
    good = _distance_map(point)[None]
    assert target_recovered(good, point[None]).all() and argmax_on_target(good, point[None]).all()
    np.testing.assert_array_equal(target_goal_mask(good, 1), goal_mask(good, 0.0))
    tied = good.copy()
    tied[0, WORLD.index(0, 0)] = 0.0  # a far cell as high as the target
    assert not target_recovered(tied, point[None]).any()
    assert target_goal_mask(tied, 1)[0].sum() == 2  # ties with the last goal value all count
    off = np.zeros_like(point)
    off[WORLD.index(5, 3)] = True
    neighbour = _distance_map(off)[None]
    assert not target_recovered(neighbour, point[None]).any()
    assert not argmax_on_target(neighbour, point[None]).any()


def test_recovered_among_demonstrated_cells():
    line = _line_target()
    shown = np.zeros_like(line)  # the demonstrations visited two line cells and two cells above them
    shown[[WORLD.index(3, 1), WORLD.index(3, 2), WORLD.index(2, 1), WORLD.index(1, 1)]] = True
    partial = np.full(WORLD.n_states, -5.0)
    partial[WORLD.index(3, 1)], partial[WORLD.index(3, 2)] = 2.0, 1.5
    partial[WORLD.index(2, 1)], partial[WORLD.index(1, 1)] = 1.0, 0.0
    partial[WORLD.index(7, 7)] = 3.0  # a cell no demonstration visited (no evidence) is ignored
    assert target_recovered(partial[None], line[None], shown[None]).all()
    assert not target_recovered(partial[None], line[None]).any()
    partial[WORLD.index(2, 1)] = 1.75  # now an off-line visited cell outranks a visited line cell
    assert not target_recovered(partial[None], line[None], shown[None]).any()
    assert not target_recovered(partial[None], line[None], np.zeros_like(shown)[None]).any()


def test_target_goal_rejects_impossible_sizes():
    with pytest.raises(SonographerError, match="target sizes"):
        target_goal_mask(np.zeros((1, 4)), 0)
