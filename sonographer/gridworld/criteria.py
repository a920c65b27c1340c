"""From a reward map to the Q-learning goal, and when a map counts as having found its target.

A reward map is a (B, S) float array (one row per task, one value per cell; only the order of the
values matters).  A target is a (B, S) bool mask: one cell for a point target, five for a line.

The paper (section III-A and its grid-world section) calls a point target a pose where the standard
view shows at one place and a line target a set of poses where it shows all along the line, and
judges PTR on a line by whether it "realizes that the object is a line" rather than assigning a large
reward to "only one grid point of the line".  So the criterion here is the same for both kinds but sized by the target:

- **target-sized goal** (:func:`target_goal_mask`): the goal of the Q-learning task is the set of the
  map's ``|target|`` best cells (ties with the last one included): the maximum for a point, the five
  best cells for a line.  For the ground-truth map it is exactly the target.
- **target recovered** (:func:`target_recovered`): every target cell has a larger value than every
  other cell, i.e. the target-sized goal *is* the target.  For a point this is "the map's maximum is
  the target" (strictly, no tie); for a line it needs the whole line on top, so a map that peaks on
  one end of the line only does not count.  Restricted to the cells the demonstrations visited
  (``among``) it asks the same of the cells where a learner has evidence.
- the **point-style** criteria kept for comparison: :func:`goal_mask` (the goal is the map's maximum
  alone, whatever the target's size) and :func:`argmax_on_target` (the map's first maximum lies on
  some target cell).  They cannot tell a map that covers a line from one that marks one of its cells.
"""

from __future__ import annotations

import numpy as np

from sonographer.errors import SonographerError

_TIE = 1e-12  # values this close (on the [0, 1]-scaled map) count as equal


def normalize_maps(maps: np.ndarray) -> np.ndarray:
    """Scales every reward map (B, S) to [0, 1] by its own minimum and maximum (a flat map -> all 1)."""
    maps = np.asarray(maps, dtype=float)
    low = maps.min(axis=1, keepdims=True)
    span = maps.max(axis=1, keepdims=True) - low
    return np.where(span > 0, (maps - low) / np.where(span > 0, span, 1.0), 1.0)


def goal_mask(maps: np.ndarray, tolerance: float) -> np.ndarray:
    """Point-style goal cells (B, S) bool: within ``tolerance`` (of the range) of each map's maximum."""
    return normalize_maps(maps) >= 1.0 - tolerance - _TIE


def target_goal_mask(maps: np.ndarray, sizes: np.ndarray | int, tolerance: float = 0.0) -> np.ndarray:
    """Target-sized goal cells (B, S) bool: each map's ``sizes[b]`` best cells.

    A cell is in the goal when its [0, 1]-scaled value is at least the ``sizes[b]``-th largest value of
    its map minus ``tolerance``; ties with that value are all in (so a goal can be larger than
    ``sizes[b]``, never smaller).  With ``sizes = 1`` this is :func:`goal_mask`.

    Args:
        maps: (B, S) reward maps.
        sizes: (B,) or one int, the number of target cells of each task (1 point, 5 line).
        tolerance: widens the goal by this fraction of each map's range.
    """
    scaled = normalize_maps(maps)
    B, S = scaled.shape
    sizes = np.broadcast_to(np.asarray(sizes, dtype=np.int64), (B,))
    if np.any(sizes < 1) or np.any(sizes > S):
        raise SonographerError(f"target sizes must be in [1, {S}]; got {sizes.min()}..{sizes.max()}")
    kth = np.sort(scaled, axis=1)[np.arange(B), S - sizes]
    return scaled >= (kth - tolerance - _TIE)[:, None]


def target_recovered(maps: np.ndarray, targets: np.ndarray, among: np.ndarray | None = None) -> np.ndarray:
    """(B,) bool: every target cell of ``targets`` (B, S) outranks every other cell of its map.

    For a point target: the map's maximum is the target, with no other cell tied to it.  For a line
    target: the five line cells are the map's five best cells.

    ``among`` (B, S) bool restricts the comparison to those cells (e.g. the cells the demonstrations
    visited, where a learner has evidence): every target cell among them must outrank every
    non-target cell among them; a row with no target cell among them is False.
    """
    maps = np.asarray(maps, dtype=float)
    targets = np.asarray(targets, dtype=bool)
    among = np.ones_like(targets) if among is None else np.asarray(among, dtype=bool)
    on = targets & among
    off = ~targets & among
    lowest_on = np.where(on, maps, np.inf).min(axis=1)
    highest_off = np.where(off, maps, -np.inf).max(axis=1)
    return on.any(axis=1) & (lowest_on > highest_off)


def argmax_on_target(maps: np.ndarray, targets: np.ndarray) -> np.ndarray:
    """(B,) bool, point-style: the map's maximum (the first index on ties) is one of the target cells."""
    targets = np.asarray(targets, dtype=bool)
    return targets[np.arange(len(targets)), np.asarray(maps).argmax(axis=1)]
