"""Grid-world geometry: moves, walls, targets and start cells."""

import numpy as np
import pytest

from sonographer.errors import SonographerError
from sonographer.gridworld.world import LINE_LENGTH, GridWorld, make_target, random_starts


def test_moves_and_walls_on_a_5x5_grid():
    world = GridWorld(size=5)
    nxt = world.next_state_table()
    centre = world.index(2, 2)
    assert nxt[centre].tolist() == [world.index(1, 2), world.index(3, 2), world.index(2, 1), world.index(2, 3)]
    corner = world.index(0, 0)  # up and left bump into the walls and stay
    assert nxt[corner].tolist() == [corner, world.index(1, 0), corner, world.index(0, 1)]
    far = world.index(4, 4)
    assert nxt[far].tolist() == [world.index(3, 4), far, world.index(4, 3), far]


def test_every_move_changes_manhattan_position_by_at_most_one():
    world = GridWorld()
    rc = world.cell_coordinates()
    steps = np.abs(rc[world.next_state_table()] - rc[:, None, :]).sum(axis=2)
    assert set(np.unique(steps)) == {0, 1}


@pytest.mark.parametrize("seed", range(5))
def test_targets_have_the_right_shape(seed):
    world = GridWorld()
    rng = np.random.default_rng(seed)
    point = make_target(world, "point", rng)
    assert point.sum() == 1
    line = make_target(world, "line", rng)
    assert line.sum() == LINE_LENGTH
    rows, cols = world.cell_coordinates()[line].T
    horizontal = len(set(rows)) == 1 and sorted(cols) == list(range(cols.min(), cols.min() + LINE_LENGTH))
    vertical = len(set(cols)) == 1 and sorted(rows) == list(range(rows.min(), rows.min() + LINE_LENGTH))
    assert horizontal or vertical


def test_line_orientations_both_occur():
    world = GridWorld()
    rng = np.random.default_rng(0)
    rows_spread = [np.ptp(world.cell_coordinates()[make_target(world, "line", rng)][:, 0]) for _ in range(40)]
    assert 0 in rows_spread and LINE_LENGTH - 1 in rows_spread


def test_starts_avoid_the_target_and_unknown_kind_is_an_error():
    world = GridWorld()
    rng = np.random.default_rng(1)
    target = make_target(world, "line", rng)
    starts = random_starts(target, 500, rng)
    assert not target[starts].any()
    with pytest.raises(SonographerError, match="unknown target kind"):
        make_target(world, "circle", rng)
