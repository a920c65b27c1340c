"""The 20 x 20 grid world of the paper's Table 1: cells, actions, targets.

Cells are indexed ``s = row * size + col`` with ``row`` growing downwards and ``col`` to the right;
:meth:`GridWorld.cell_coordinates` gives ``(row, col)`` for every cell.  Four moves:

=====  ======  ===============================================
index  name    effect
=====  ======  ===============================================
0      up      row - 1
1      down    row + 1
2      left    col - 1
3      right   col + 1
=====  ======  ===============================================

A move that would leave the grid leaves the agent where it is (it bumps into the wall).

Targets: a ``point`` target is one cell; a ``line`` target is five adjacent cells in one row
(horizontal) or one column (vertical), like the longitudinal view of a vessel that any position
along the vessel displays.  A target is a boolean mask over the cells.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sonographer.errors import SonographerError

ACTION_NAMES: tuple[str, ...] = ("up", "down", "left", "right")
"""Names of the actions, by index."""

N_MOVES = len(ACTION_NAMES)
"""Number of actions."""

_MOVE_DELTAS = np.array([[-1, 0], [1, 0], [0, -1], [0, 1]])  # (row, col) per move

TARGET_KINDS: tuple[str, ...] = ("point", "line")
"""The two target kinds of the paper's grid world."""

LINE_LENGTH = 5
"""Number of cells of a line target (the paper's 1 x 5 line)."""


@dataclass(frozen=True)
class GridWorld:
    """A square grid world with deterministic moves.

    Attributes:
        size: number of cells along each side (20 in the paper).
    """

    size: int = 20

    def __post_init__(self) -> None:
        if self.size < 2:
            raise SonographerError(f"grid size must be at least 2; got {self.size}")

    @property
    def n_states(self) -> int:
        """Number of cells, ``size ** 2``."""
        return self.size * self.size

    def cell_coordinates(self) -> np.ndarray:
        """``(n_states, 2)`` int array of ``(row, col)`` for every cell index."""
        rows, cols = np.divmod(np.arange(self.n_states), self.size)
        return np.stack([rows, cols], axis=1)

    def next_state_table(self) -> np.ndarray:
        """``(n_states, N_MOVES)`` int array: the cell reached from each cell by each move."""
        rc = self.cell_coordinates()
        moved = np.clip(rc[:, None, :] + _MOVE_DELTAS[None, :, :], 0, self.size - 1)
        return moved[..., 0] * self.size + moved[..., 1]

    def index(self, row: int, col: int) -> int:
        """Cell index of ``(row, col)``."""
        return int(row) * self.size + int(col)


def make_target(world: GridWorld, kind: str, rng: np.random.Generator) -> np.ndarray:
    """A random target mask ``(n_states,)`` bool of ``kind`` ``"point"`` or ``"line"``.

    A point is a uniformly random cell.  A line is horizontal or vertical with probability 1/2 and
    its five cells lie uniformly at random inside the grid.
    """
    mask = np.zeros(world.n_states, dtype=bool)
    if kind == "point":
        mask[int(rng.integers(world.n_states))] = True
        return mask
    if kind == "line":
        if world.size < LINE_LENGTH:
            raise SonographerError(f"grid size {world.size} is smaller than a line target ({LINE_LENGTH} cells)")
        vertical = bool(rng.integers(2))
        along = int(rng.integers(world.size - LINE_LENGTH + 1))
        across = int(rng.integers(world.size))
        for k in range(LINE_LENGTH):
            row, col = (along + k, across) if vertical else (across, along + k)
            mask[world.index(row, col)] = True
        return mask
    raise SonographerError(f"unknown target kind {kind!r}; choose one of {', '.join(TARGET_KINDS)}")


def random_starts(target: np.ndarray, count: int, rng: np.random.Generator) -> np.ndarray:
    """``(count,)`` cell indices drawn uniformly (with replacement) from the cells off ``target``."""
    free = np.flatnonzero(~np.asarray(target, dtype=bool))
    return free[rng.integers(free.size, size=count)]
