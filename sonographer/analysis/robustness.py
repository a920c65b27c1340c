"""Robustness maps: a grid of scenario settings, each cell a short force-step simulation, scored.

A grid file (YAML)::

    base_scenario: default            # a built-in name or a scenario path (optional)
    fixed: {sensing.mode: joint_torque}   # scenario keys set in every cell (optional)
    axes:                             # scenario keys (section.field) -> values; cells = the product
      controller.translational_stiffness: [500, 1000, 2000]
      phantom.hydroelastic_modulus_pa: [1.0e5, 8.0e5, 2.5e6]
    cell: {first_force_n: 5, step_force_n: 10, first_hold_s: 1.2, step_hold_s: 1.0}

Every cell's scenario is validated like a scenario file (:func:`sonographer.scenario.validate_scenario`):
a grid cannot leave the allowed ranges.  Cells run through the experiment runner
(:func:`sonographer.planning.experiment.run_trials`, processes or Ray); one cell is one trial.
"""

from __future__ import annotations

import copy
import itertools
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from sonographer.errors import ConfigError

FORCE_BOUND_N = 25.0
"""The contact-force bound the margins are measured against, N."""
STABLE_RIPPLE_N = 1.0
"""A cell is stable when no stop tripped, the force's peak-to-peak over the step's last 0.25 s is below
this and its steady-state error below half of it."""


@dataclass
class CellSettings:
    """The simulation of one cell: contact at ``first_force_n`` held ``first_hold_s``, then a step to
    ``step_force_n`` held ``step_hold_s`` (N, s)."""

    first_force_n: float = 5.0
    step_force_n: float = 10.0
    first_hold_s: float = 1.2
    step_hold_s: float = 1.0


@dataclass
class Grid:
    """A parsed grid file: ``axes`` (ordered key -> values), ``fixed`` settings, the base scenario and the
    cell simulation."""

    axes: dict[str, list]
    fixed: dict[str, Any] = field(default_factory=dict)
    base_scenario: str = "default"
    cell: CellSettings = field(default_factory=CellSettings)

    @property
    def shape(self) -> tuple[int, ...]:
        """Number of values per axis."""
        return tuple(len(v) for v in self.axes.values())

    def cells(self) -> list[dict[str, Any]]:
        """The settings of every cell (fixed + one value per axis), in C order of :attr:`shape`."""
        keys = list(self.axes)
        return [{**self.fixed, **dict(zip(keys, values))} for values in itertools.product(*self.axes.values())]


def load_grid(path: str | Path) -> Grid:
    """Reads a grid file; raises ConfigError naming the problem (unknown key, empty axis, bad value)."""
    import yaml

    from sonographer.scenario import load_scenario

    try:
        raw = yaml.safe_load(Path(path).read_text())
    except FileNotFoundError:
        raise ConfigError(f"grid file {path} not found") from None
    except yaml.YAMLError as error:
        raise ConfigError(f"grid file {path} is malformed YAML: {error}") from None
    if not isinstance(raw, dict) or not isinstance(raw.get("axes"), dict) or not raw["axes"]:
        raise ConfigError(f"grid file {path} needs a mapping 'axes' of scenario keys to lists of values")
    unknown = set(raw) - {"axes", "fixed", "base_scenario", "cell"}
    if unknown:
        raise ConfigError(f"grid file {path}: unknown key(s) {', '.join(sorted(unknown))} "
                          "(known: axes, fixed, base_scenario, cell)")
    for key, values in raw["axes"].items():
        if not isinstance(values, list) or not values:
            raise ConfigError(f"grid file {path}: axis {key} must be a non-empty list")
    raw["axes"] = {key: [_number(v) for v in values] for key, values in raw["axes"].items()}
    raw["fixed"] = {key: _number(v) for key, v in (raw.get("fixed") or {}).items()}
    cell_raw = raw.get("cell") or {}
    try:
        cell = CellSettings(**cell_raw)
    except TypeError as error:
        raise ConfigError(f"grid file {path}: cell: {error}") from None
    grid = Grid(axes=dict(raw["axes"]), fixed=dict(raw.get("fixed") or {}),
                base_scenario=str(raw.get("base_scenario", "default")), cell=cell)
    base = load_scenario(grid.base_scenario)
    for settings in grid.cells():  # every cell must be an accepted scenario
        apply_settings(base, settings, str(path))
    return grid


def _number(value: Any) -> Any:
    """A YAML string that is a number (PyYAML reads ``1.0e5``, without a sign in the exponent, as a string)
    as a float; anything else unchanged."""
    if isinstance(value, str):
        try:
            return float(value)
        except ValueError:
            return value
    return value


def apply_settings(base, settings: dict[str, Any], source: str = "grid"):
    """A copy of scenario ``base`` with ``section.field`` keys set, validated (ConfigError if a value is
    outside the allowed ranges or the key is unknown)."""
    from sonographer.scenario import validate_scenario

    scenario = copy.deepcopy(base)
    for key, value in settings.items():
        section, _, name = key.partition(".")
        target = getattr(scenario, section, None) if name else scenario
        name = name or section
        if target is None or not hasattr(target, name):
            raise ConfigError(f"{source}: unknown scenario key {key!r}")
        current = getattr(target, name)
        if isinstance(current, (int, float)) and not isinstance(current, bool) and isinstance(value, str):
            try:  # PyYAML reads 1.0e5 (no sign in the exponent) as a string
                value = float(value)
            except ValueError:
                pass
        if isinstance(current, int) and not isinstance(current, bool) and isinstance(value, float) and value.is_integer():
            value = int(value)
        if isinstance(current, float) and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        setattr(target, name, value)
    return validate_scenario(scenario, source)


@dataclass
class CellTrial:
    """The trial function of a robustness run (picklable): ``spec.trial`` is the cell index."""

    grid: Grid

    def __call__(self, spec) -> dict[str, Any]:
        from sonographer.analysis.runs import run_force_steps
        from sonographer.scenario import load_scenario

        settings = self.grid.cells()[spec.trial]
        scenario = apply_settings(load_scenario(self.grid.base_scenario), settings)
        c = self.grid.cell
        run = run_force_steps(scenario, (c.first_force_n, c.step_force_n), hold_s=c.step_hold_s,
                              first_hold_s=c.first_hold_s)
        return {"settings": settings, **score_cell(run)}


def score_cell(run) -> dict[str, Any]:
    """Overshoot, settling, steady error and peak force of the cell's step; stability; margin to 25 N."""
    step = run.steps[-1]
    tail = (run.t >= run.t[-1] - 0.25)
    ripple = float(np.ptp(run.force[tail])) if tail.any() else math.inf
    sse = step["steady_state_error_N"]
    stable = (not run.safety_stopped and ripple < STABLE_RIPPLE_N and sse is not None
              and abs(sse) < 0.5 * STABLE_RIPPLE_N)
    return {"overshoot_pct": step["overshoot_pct"], "settling_time_s": step["settling_time_s"],
            "rise_time_s": step["rise_time_s"], "steady_state_error_N": sse, "peak_force_N": run.max_force_N,
            "ripple_N": ripple, "safety_stopped": run.safety_stopped, "stable": bool(stable),
            "margin_N": FORCE_BOUND_N - run.max_force_N, "sim_wall_s": run.wall_s}


def cell_specs(n: int, seed: int = 0) -> list:
    """One :class:`~sonographer.planning.experiment.TrialSpec` per cell (``trial`` = cell index)."""
    from sonographer.planning.experiment import TrialSpec

    return [TrialSpec(anatomy="robustness", phantom_yaw_deg=0.0, trial=k, seed=seed, start_offset_m=(0.0, 0.0),
                      start_yaw_rad=0.0) for k in range(n)]


def pair_maps(grid: Grid, results: list[dict[str, Any]], value: str = "overshoot_pct"):
    """For every pair of axes (i, j): (worst ``value`` over the other axes (n_i, n_j), all stable
    (n_i, n_j), smallest margin (n_i, n_j)).  A failed cell counts as unstable with margin -inf."""
    shape = grid.shape
    vals = np.full(shape, np.nan)
    stable = np.zeros(shape, bool)
    margin = np.full(shape, -np.inf)
    for k, r in enumerate(results):
        idx = np.unravel_index(k, shape)
        if r.get("error"):
            continue
        v = r.get(value)
        vals[idx] = np.nan if v is None else v
        stable[idx] = bool(r.get("stable"))
        margin[idx] = r.get("margin_N", -np.inf)
    keys = list(grid.axes)
    out = {}
    for i, j in itertools.combinations(range(len(keys)), 2):
        others = tuple(a for a in range(len(keys)) if a not in (i, j))
        v = np.nanmax(vals, axis=others) if others else vals
        s = np.all(stable, axis=others) if others else stable
        m = np.min(margin, axis=others) if others else margin
        if i > j:
            v, s, m = v.T, s.T, m.T
        out[(keys[i], keys[j])] = (v, s, m)
    return out
