"""Fine-search strategies against closed-form rewards with known optima; moves counted."""

import math

import numpy as np
import pytest

from sonographer.errors import ConfigError
from sonographer.planning.fine_search import (FineSearchConfig, apply_offset, beats, choose_candidate, tilt_incumbent,
                                              make_fine_search, offset_pose, run_fine_search)
from sonographer.geometry import probe_vector_from_pose

SCALE = np.array([0.008, 0.008, math.radians(8), math.radians(8)])
# The accuracy tests use smooth rewards, so they turn the turn margin (meant for rough live rewards) off.


def _bump(optimum):
    def reward(offset):
        return float(np.exp(-np.sum(((np.asarray(offset) - optimum) / SCALE) ** 2)))
    return reward


def _err(search, optimum):
    e = search.best_offset - optimum
    return np.hypot(e[0], e[1]) * 1e3, np.degrees(np.abs(e[2:])).max()


def test_grid_visits_paper_grid_and_finds_nearest_node():
    optimum = np.array([0.0052, -0.0049, math.radians(-5.3), math.radians(9.6)])
    search = run_fine_search(FineSearchConfig(strategy="grid", turn_margin=0.0), _bump(optimum))
    assert search.n_moves == 625
    offsets = np.array([o for o, _ in search.history])
    np.testing.assert_allclose(np.unique(np.round(offsets[:, 0] * 1e3, 6)), [-10, -5, 0, 5, 10])
    np.testing.assert_allclose(np.unique(np.round(np.degrees(offsets[:, 3]), 6)), [-10, -5, 0, 5, 10])
    np.testing.assert_allclose(search.best_offset, [0.005, -0.005, math.radians(-5), math.radians(10)])


@pytest.mark.parametrize("strategy", ["pattern", "golden"])
@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_fewer_moves_strategy_matches_grid_accuracy(strategy, seed):
    rng = np.random.default_rng(seed)
    optimum = rng.uniform(-1, 1, 4) * np.array([0.009, 0.009, math.radians(9), math.radians(9)])
    grid = run_fine_search(FineSearchConfig(strategy="grid", turn_margin=0.0), _bump(optimum))
    fast = run_fine_search(FineSearchConfig(strategy=strategy, turn_margin=0.0), _bump(optimum))
    grid_pos, grid_rot = _err(grid, optimum)
    pos, rot = _err(fast, optimum)
    assert fast.n_moves <= 0.25 * grid.n_moves
    assert pos <= max(grid_pos, 1.0) and rot <= max(grid_rot, 1.0)
    assert fast.best_reward >= grid.best_reward - 1e-3


def test_search_stays_inside_box_and_counts_distinct_moves():
    optimum = np.array([0.03, -0.03, math.radians(30), math.radians(-30)])  # outside the box
    search = run_fine_search(FineSearchConfig(strategy="pattern", turn_margin=0.0), _bump(optimum))
    offsets = np.array([o for o, _ in search.history])
    assert np.all(np.abs(offsets[:, :2]) <= 0.010 + 1e-12)
    assert np.all(np.abs(offsets[:, 2:]) <= math.radians(10) + 1e-12)
    # Best is the box corner nearest the optimum; no offset was visited twice.
    np.testing.assert_allclose(search.best_offset, [0.01, -0.01, math.radians(10), math.radians(-10)], atol=1e-9)
    assert len({tuple(np.round(o, 9)) for o in offsets}) == search.n_moves == len(offsets)


def test_max_moves_caps_search_and_ask_tell_protocol():
    search = make_fine_search(FineSearchConfig(strategy="grid", max_moves=7))
    count = 0
    while (offset := search.ask()) is not None:
        assert np.array_equal(search.ask(), offset)  # asking again repeats the pending offset
        search.tell(-float(np.sum(offset ** 2)))
        count += 1
    assert count == search.n_moves == 7
    with pytest.raises(RuntimeError):
        search.tell(0.0)


def test_apply_offset_moves_the_right_axes():
    v = np.array([0.5, -0.1, 0.2, 0.05, 0.0, 1.0])
    moved = apply_offset(v, np.array([0.001, 0.002, 0.1, -0.02]))
    np.testing.assert_allclose(moved, [0.501, -0.098, 0.2, 0.03, 0.0, 1.1])
    np.testing.assert_allclose(probe_vector_from_pose(offset_pose(v, np.zeros(4))), v, atol=1e-12)


def test_beats_charges_the_margin_only_for_turns():
    here = np.array([0.0, 0.0, 0.1, 0.0])
    shifted, turned = np.array([0.005, 0.0, 0.1, 0.0]), np.array([0.0, 0.0, 0.1, 0.05])
    assert beats(0.51, shifted, 0.5, here, turn_margin=0.1)       # a shift: any gain
    assert not beats(0.5, shifted, 0.5, here, turn_margin=0.1)    # ties keep the incumbent
    assert not beats(0.59, turned, 0.5, here, turn_margin=0.1)    # a turn: more than the margin
    assert beats(0.61, turned, 0.5, here, turn_margin=0.1)
    assert beats(0.51, turned, 0.5, here, turn_margin=0.0)


def test_choose_candidate_in_coarse_rank_order():
    assert choose_candidate([0.90, 0.95, 0.40], turn_margin=0.0) == 1
    assert choose_candidate([0.90, 0.95, 0.40], turn_margin=0.05) == 0   # 0.05 is not more than 0.05
    assert choose_candidate([0.60, 0.95, 0.99], turn_margin=0.05) == 1   # 0.99 does not beat 0.95 by 0.05
    assert choose_candidate([0.60, 0.70, 0.99], turn_margin=0.05) == 2   # each switch pays the margin
    assert choose_candidate([0.7, 0.7], turn_margin=0.0) == 0            # ties: the better coarse rank
    # From another incumbent every other candidate, in coarse-rank order, must beat it by the margin:
    assert choose_candidate([0.82, 0.91, 0.92, 0.93], turn_margin=0.2, incumbent=2) == 2   # nobody beats 0.92 + 0.2
    assert choose_candidate([0.95, 0.60, 0.70, 0.99], turn_margin=0.2, incumbent=1) == 0   # 0.95 > 0.80; 0.99 < 1.15
    assert choose_candidate([0.7, 0.7, 0.7], turn_margin=0.0, incumbent=1) == 1            # ties: the incumbent
    for bad in (-1, 4):
        with pytest.raises(ValueError, match="incumbent"):
            choose_candidate([0.1, 0.2, 0.3, 0.4], turn_margin=0.0, incumbent=bad)
    with pytest.raises(ValueError):
        choose_candidate([], turn_margin=0.0)


def _tilted_plateau(offset):
    """Flat in orientation up to a 0.04 bump at drx = +5 deg; a sharp peak in position at (2, -1) mm."""
    position = float(np.exp(-((offset[0] - 0.002) ** 2 + (offset[1] + 0.001) ** 2) / 0.004 ** 2))
    return position + 0.04 * float(np.isclose(offset[3], math.radians(5)))


@pytest.mark.parametrize("strategy", ["grid", "pattern"])
def test_turn_margin_keeps_orientation_against_small_gains_but_still_shifts(strategy):
    free = run_fine_search(FineSearchConfig(strategy=strategy, turn_margin=0.0), _tilted_plateau)
    assert math.isclose(math.degrees(free.best_offset[3]), 5.0, abs_tol=1e-6)  # the bump wins without a margin
    kept = run_fine_search(FineSearchConfig(strategy=strategy, turn_margin=0.05), _tilted_plateau)
    np.testing.assert_allclose(kept.best_offset[2:], [0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(kept.best_offset[:2], free.best_offset[:2], atol=0.0013)  # shifts as before
    if strategy == "pattern":  # it refines below the grid step
        assert abs(kept.best_offset[0] - 0.002) <= 0.0013 and abs(kept.best_offset[1] + 0.001) <= 0.0013


@pytest.mark.parametrize("field, value", [("strategy", "random"), ("step_mm", 0.0), ("cycles", 0),
                                          ("turn_margin", -0.1), ("turn_margin", float("nan"))])
def test_bad_config_raises(field, value):
    config = FineSearchConfig(**{field: value})
    with pytest.raises(ConfigError, match=field.split("_")[0]):
        make_fine_search(config)


def test_turn_margin_by_kind_applies_to_named_kinds_only():
    fine = FineSearchConfig(turn_margin=0.05, turn_margin_by_kind={"kidney": 0.2})
    assert fine.for_kind("kidney").turn_margin == 0.2
    assert fine.for_kind("vessel") is fine and fine.for_kind("vessel").turn_margin == 0.05
    defaults = FineSearchConfig()
    assert [defaults.for_kind(k).turn_margin for k in ("vessel", "kidney", "heart")] == [0.0, 0.2, 0.2]
    with pytest.raises(ConfigError, match="turn_margin_by_kind.heart"):
        FineSearchConfig(turn_margin_by_kind={"heart": -1.0}).validate()
    with pytest.raises(ConfigError, match="unknown phantom kind 'kidny'"):
        FineSearchConfig(turn_margin_by_kind={"kidny": 0.2}).validate()


def test_every_built_in_phantom_kind_may_be_named_in_turn_margin_by_kind():
    from sonographer.imaging.phantoms import get_phantom, list_phantoms
    from sonographer.planning.config import PHANTOM_KINDS
    assert {get_phantom(name).kind for name in list_phantoms(include_calibration=True)} <= set(PHANTOM_KINDS)


def test_turn_margin_by_kind_loads_from_scenario_yaml(tmp_path):
    from sonographer.scenario import load_scenario
    path = tmp_path / "s.yaml"
    path.write_text("fine_search:\n  turn_margin: 0.1\n  turn_margin_by_kind: {heart: 0.3}\n")
    fine = load_scenario(str(path)).fine_search
    # Drake's yaml_load_typed merges maps with the defaults: the kidney keeps its default 0.2.
    assert fine.turn_margin == 0.1 and fine.turn_margin_by_kind == {"kidney": 0.2, "heart": 0.3}
    assert fine.for_kind("vessel").turn_margin == 0.1 and fine.for_kind("heart").turn_margin == 0.3


def test_coarse_prior_position_by_kind_applies_to_named_kinds_only():
    fine = FineSearchConfig(coarse_prior_position_by_kind={"heart": True}, turn_margin_by_kind={})
    assert fine.for_kind("heart").coarse_prior_position is True
    assert fine.for_kind("kidney") is fine and fine.for_kind("kidney").coarse_prior_position is False
    defaults = FineSearchConfig()
    assert [defaults.for_kind(k).coarse_prior_position for k in ("vessel", "kidney", "heart")] == [False, True, False]
    # Both per-kind maps apply together.
    kidney = defaults.for_kind("kidney")
    assert kidney.turn_margin == 0.2 and kidney.coarse_prior_position is True
    with pytest.raises(ConfigError, match="unknown phantom kind 'kidny'"):
        FineSearchConfig(coarse_prior_position_by_kind={"kidny": True}).validate()
    with pytest.raises(ConfigError, match="coarse_prior_position_by_kind.kidney must be true or false"):
        FineSearchConfig(coarse_prior_position_by_kind={"kidney": 1.0}).validate()
    with pytest.raises(ConfigError, match="coarse_prior_position must be true or false"):
        FineSearchConfig(coarse_prior_position="yes").validate()


def test_coarse_prior_position_by_kind_loads_from_scenario_yaml(tmp_path):
    from sonographer.scenario import load_scenario
    path = tmp_path / "s.yaml"
    path.write_text("fine_search:\n  coarse_prior_position_by_kind: {kidney: false, heart: true}\n")
    fine = load_scenario(str(path)).fine_search
    assert fine.coarse_prior_position_by_kind == {"kidney": False, "heart": True}
    assert [fine.for_kind(k).coarse_prior_position for k in ("vessel", "kidney", "heart")] == [False, False, True]


def test_tilt_incumbent_is_the_best_ranked_candidate_with_a_tilt_the_experts_support():
    from sonographer.planning.tilt_prior import TiltPrior

    prior = TiltPrior(center_rad=0.0, scale_rad=np.radians(5.0), weight=0.05)   # +-15 deg at 3 sigmas
    tilts = np.radians([30.0, -20.0, 5.0, 0.0])
    assert tilt_incumbent(list(tilts), prior, 3.0) == 2          # 30 and -20 deg lie outside +-15 deg
    assert tilt_incumbent(list(tilts), prior, 4.5) == 1          # +-22.5 deg admits -20
    assert tilt_incumbent(list(np.radians([15.0, 0.0])), prior, 3.0) == 0   # the bound itself is inside
    assert tilt_incumbent(list(np.radians([30.0, 25.0])), prior, 3.0) == 0  # none inside: the coarse best
    assert tilt_incumbent(list(tilts), None, 3.0) == 0 and tilt_incumbent(list(tilts), prior, 0.0) == 0


def test_candidate_tilt_sigmas_must_be_a_number_at_least_zero():
    from sonographer.errors import ConfigError

    assert FineSearchConfig().candidate_tilt_sigmas == 3.0
    FineSearchConfig(candidate_tilt_sigmas=0.0).validate()
    for bad in (-1.0, float("nan"), "3"):
        with pytest.raises(ConfigError, match="candidate_tilt_sigmas"):
            FineSearchConfig(candidate_tilt_sigmas=bad).validate()
