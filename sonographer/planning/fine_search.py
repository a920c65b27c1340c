"""Fine search with the live probe around the coarse pose: the paper's grid and fewer-moves strategies.

The search space is an offset ``(dx, dy, drz, drx)`` from the coarse pose vector: ``dx, dy`` along the
reference frame's x and y (metres), ``drz`` about the vertical and ``drx`` about the probe's long axis
(radians), applied as ``probe_pose_from_vector(x + dx, y + dy, z, rx + drx, ry, rz + drz)``.  Every new
offset a strategy asks for is one robot move (the probe goes there and one live image is scored);
offsets already visited are answered from a cache and cost no move.

Strategies (``FineSearchConfig.strategy``):

- ``grid``: the paper's exhaustive grid, +-10 mm in x and y and +-10 degrees in R_z and R_x in steps of
  5 mm and 5 degrees: 5^4 = 625 moves, the centre first.
- ``pattern``: compass (pattern) search: poll the 8 neighbours at +-step along each axis, move to the
  best one if it improves, otherwise halve the step; stop when the step is below ``min_step``.  Starts at
  the grid's step and stays inside the grid's box.
- ``golden``: coordinate-wise golden-section search over each axis's box in turn, ``cycles`` times.

Turn margin (``FineSearchConfig.turn_margin``): a pose whose orientation (R_z, R_x) differs from the
incumbent's replaces it only if its reward is higher by more than this margin; a pure shift needs any
improvement.  The learned organ rewards are nearly flat over a few degrees about the long axis, so a
small reward gain from a turn is more often speckle than a better plane.  The pattern search's polls and
every strategy's final choice (``best_offset``) use this rule; so does the choice among the coarse
candidates (:func:`choose_candidate`).

Strategies are ask/tell objects so a Drake supervisor can drive them one image at a time::

    search = make_fine_search(config)
    while (offset := search.ask()) is not None:
        search.tell(reward_at(offset))
    best_offset, best_reward = search.best_offset, search.best_reward
"""

from __future__ import annotations

import itertools
import math
from typing import Callable, Generator

import numpy as np

from sonographer.geometry import probe_pose_from_vector
from sonographer.planning.config import FineSearchConfig
from sonographer.planning.tilt_prior import TiltPrior

def apply_offset(vector: np.ndarray, offset: np.ndarray) -> np.ndarray:
    """Pose vector ``(x, y, z, rx, ry, rz)`` shifted by a search offset ``(dx, dy, drz, drx)`` (SI)."""
    v = np.asarray(vector, dtype=float).copy()
    v[0] += offset[0]
    v[1] += offset[1]
    v[5] += offset[2]
    v[3] += offset[3]
    return v


def offset_pose(vector: np.ndarray, offset: np.ndarray) -> np.ndarray:
    """``X_RefI`` (4, 4) of the pose vector shifted by a search offset (see :func:`apply_offset`)."""
    return probe_pose_from_vector(*apply_offset(vector, offset))


def _turns(a: np.ndarray, b: np.ndarray) -> bool:
    """True when two search points (normalised or SI, same units) differ in R_z or R_x."""
    return not np.allclose(a[2:], b[2:], atol=1e-9)


def beats(value: float, point: np.ndarray, incumbent_value: float, incumbent_point: np.ndarray,
          turn_margin: float) -> bool:
    """Whether ``value`` at ``point`` replaces the incumbent: higher, by more than ``turn_margin`` when
    the two points differ in orientation (points as search offsets, any consistent units)."""
    margin = turn_margin if _turns(point, incumbent_point) else 0.0
    return value > incumbent_value + margin


def choose_candidate(live_rewards: list[float], turn_margin: float, incumbent: int = 0) -> int:
    """Index of the coarse candidate to search from, given their live rewards in coarse-rank order (best
    smoothed pose first): starting from ``incumbent`` (default the coarse best, 0), every other candidate
    in coarse-rank order replaces the incumbent only if its live reward is higher by more than
    ``turn_margin`` (the candidates differ mainly in orientation; margin 0: the best live reward, ties to
    the incumbent, then to the better coarse rank)."""
    if not live_rewards:
        raise ValueError("choose_candidate needs at least one live reward")
    if not 0 <= incumbent < len(live_rewards):
        raise ValueError(f"incumbent {incumbent} is not one of the {len(live_rewards)} candidates")
    best = incumbent
    for k in range(len(live_rewards)):
        if k != incumbent and live_rewards[k] > live_rewards[best] + turn_margin:
            best = k
    return best


def tilt_incumbent(candidate_tilts_rad: list[float], tilt_prior: TiltPrior | None, sigmas: float) -> int:
    """The candidate check's incumbent: the best-ranked candidate (tilts R_x in coarse-rank order, rad)
    whose tilt is within ``sigmas`` scales of the experts' (:meth:`TiltPrior.within`); 0, the coarse
    best, when none is, when there is no prior (None) or when ``sigmas`` is 0."""
    if tilt_prior is None or sigmas <= 0:
        return 0
    for k, rx in enumerate(candidate_tilts_rad):
        if tilt_prior.within(rx, sigmas):
            return k
    return 0


# Strategies are generators in normalised units (one unit = one grid step); they yield a point (4,) and
# receive its reward.
_Gen = Generator[np.ndarray, float, None]


def _grid(config: FineSearchConfig) -> _Gen:
    half = config.half_range_units()
    axes = [np.arange(-np.floor(h + 1e-9), np.floor(h + 1e-9) + 1) for h in half]
    yield np.zeros(4)  # the centre first: it is the incumbent that a turn must beat by the margin
    for point in itertools.product(*axes):
        yield np.array(point, dtype=float)


def _pattern(config: FineSearchConfig) -> _Gen:
    half = config.half_range_units()
    min_step = np.array([config.min_step_mm / config.step_mm] * 2 + [config.min_step_deg / config.step_deg] * 2)
    step = np.ones(4)
    center = np.zeros(4)
    best = yield center.copy()
    while np.any(step >= min_step - 1e-9):
        improved = False
        best_point, best_value = center, best
        for axis in range(4):
            if step[axis] < min_step[axis] - 1e-9:
                continue
            for sign in (1.0, -1.0):
                point = center.copy()
                point[axis] = np.clip(point[axis] + sign * step[axis], -half[axis], half[axis])
                if np.allclose(point, center):
                    continue
                value = yield point
                if beats(value, point, best_value, best_point, config.turn_margin):
                    best_point, best_value, improved = point, value, True
        if improved:
            center, best = best_point, best_value
        else:
            step = step / 2


def _golden(config: FineSearchConfig) -> _Gen:
    half = config.half_range_units()
    tol = np.array([config.golden_tol_mm / config.step_mm] * 2 + [config.golden_tol_mm / config.step_deg] * 2)
    inv_phi = (math.sqrt(5) - 1) / 2
    center = np.zeros(4)
    best = yield center.copy()
    for _ in range(config.cycles):
        for axis in range(4):
            def at(t: float) -> np.ndarray:
                p = center.copy()
                p[axis] = t
                return p
            a, b = -half[axis], half[axis]
            c, d = b - inv_phi * (b - a), a + inv_phi * (b - a)
            fc = yield at(c)
            fd = yield at(d)
            while b - a > tol[axis]:
                if fc >= fd:
                    b, d, fd = d, c, fc
                    c = b - inv_phi * (b - a)
                    fc = yield at(c)
                else:
                    a, c, fc = c, d, fd
                    d = a + inv_phi * (b - a)
                    fd = yield at(d)
            t_best, f_best = (c, fc) if fc >= fd else (d, fd)
            if f_best > best:
                center, best = at(t_best), f_best


_GENERATORS: dict[str, Callable[[FineSearchConfig], _Gen]] = {"grid": _grid, "pattern": _pattern,
                                                                "golden": _golden}


class FineSearch:
    """Ask/tell driver of one fine-search strategy; counts robot moves and caches visited offsets.

    ``ask()`` returns the next offset (4,) in SI units to visit, or None when the search is over;
    ``tell(reward)`` gives the reward of the image at the offset last asked for.
    """

    def __init__(self, config: FineSearchConfig) -> None:
        config.validate()
        self.config = config
        self._scale = config.scale()
        self._gen = _GENERATORS[config.strategy](config)
        self._cache: dict[tuple, float] = {}
        self._pending: np.ndarray | None = None
        self._next: np.ndarray | None = None
        self._done = False
        self.n_moves = 0
        self.history: list[tuple[np.ndarray, float]] = []
        self.best_offset = np.zeros(4)
        self.best_reward = -math.inf
        self._advance(None)

    @staticmethod
    def _key(point: np.ndarray) -> tuple:
        return tuple(np.round(point, 6).tolist())

    def _advance(self, value: float | None) -> None:
        """Moves the generator to its next point that is not in the cache."""
        try:
            point = self._gen.send(value) if value is not None else next(self._gen)
            while self._key(point) in self._cache:
                point = self._gen.send(self._cache[self._key(point)])
        except StopIteration:
            self._done, self._next = True, None
            return
        self._next = point

    def ask(self) -> np.ndarray | None:
        """The next offset (dx, dy, drz, drx) to visit (m, m, rad, rad), or None when finished."""
        if self._pending is not None:
            return self._pending * self._scale
        if self._done or (self.config.max_moves and self.n_moves >= self.config.max_moves):
            return None
        self._pending = self._next
        return self._pending * self._scale

    def tell(self, reward: float) -> None:
        """Records the reward of the image at the last asked offset."""
        if self._pending is None:
            raise RuntimeError("tell() called without a pending ask()")
        point, self._pending = self._pending, None
        reward = float(reward)
        self._cache[self._key(point)] = reward
        self.n_moves += 1
        offset = point * self._scale
        self.history.append((offset, reward))
        if beats(reward, offset, self.best_reward, self.best_offset, self.config.turn_margin):
            self.best_reward, self.best_offset = reward, offset
        self._advance(reward)

    @property
    def done(self) -> bool:
        """True once the strategy has nothing more to ask."""
        return self.ask() is None


def make_fine_search(config: FineSearchConfig) -> FineSearch:
    """Returns a fresh :class:`FineSearch` for ``config``."""
    return FineSearch(config)


def run_fine_search(config: FineSearchConfig, reward_at: Callable[[np.ndarray], float]) -> FineSearch:
    """Runs a strategy to the end with ``reward_at(offset (4,) SI) -> reward``; returns the finished search."""
    search = make_fine_search(config)
    while (offset := search.ask()) is not None:
        search.tell(reward_at(offset))
    return search
