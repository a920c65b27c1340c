"""PTR on grid cells: its loss can be met with the published constants, not on k_re = 1 of a [0, 1] reward."""

import numpy as np
import pytest

from sonographer.gridworld.learners import LEARNERS, encode_cells, fit_ranking_rewards, pair_loss_floor
from sonographer.gridworld.world import GridWorld

WORLD = GridWorld(size=6)
COORDS = WORLD.cell_coordinates()
FEATURES = encode_cells(COORDS, WORLD.size, "onehot")


def test_pair_loss_floors():
    assert pair_loss_floor(LEARNERS["ptr"]) == pytest.approx(np.log1p(np.exp(-10.0)))  # 4.5e-5
    assert pair_loss_floor(LEARNERS["ptr"]) < 1e-4
    assert pair_loss_floor(LEARNERS["ptr_unit_k"]) == pytest.approx(0.31326, abs=1e-5)
    assert pair_loss_floor(LEARNERS["ptr_score"]) == 0.0
    # Published PTR shares GPSR's loss and differs only in its pairs; the fixed PTR shares the improved one's.
    assert (LEARNERS["ptr"].on_score, LEARNERS["ptr"].k_re) == (LEARNERS["gpsr"].on_score, LEARNERS["gpsr"].k_re)
    assert (LEARNERS["ptr_score"].on_score, LEARNERS["ptr_score"].k_re) == (
        LEARNERS["improved"].on_score, LEARNERS["improved"].k_re)
    assert {LEARNERS[m].pairing for m in ("ptr", "ptr_score", "ptr_unit_k")} == {"temporal"}


def test_published_ptr_meets_a_single_pair_and_the_unit_coefficient_cannot():
    demo = [np.array([WORLD.index(2, 2), WORLD.index(2, 3)])]
    losses = {m: fit_ranking_rewards(m, [demo], COORDS, FEATURES, seeds=[0]).final_loss[0]
              for m in ("ptr", "ptr_score", "ptr_unit_k")}
    assert losses["ptr"] < 1e-3
    assert losses["ptr_score"] < 1e-3
    assert losses["ptr_unit_k"] >= pair_loss_floor(LEARNERS["ptr_unit_k"]) - 1e-6  # 0.313: never met
    assert losses["ptr_unit_k"] < 0.32  # ... but it gets as close as the bound allows


def test_ptr_orders_a_clean_demonstration_in_time():
    # One demonstration without revisits: (0, 0) -> (0, 4) along row 0; later cells must score higher.
    demo = [np.array([WORLD.index(0, c) for c in range(5)])]
    fit = fit_ranking_rewards("ptr", [demo], COORDS, FEATURES, seeds=[3])
    assert np.all(np.diff(fit.maps[0][demo[0]]) > 0)
    assert fit.maps[0].argmax() == WORLD.index(0, 4)
    # Even spacing on [0, 1] gives a mean pair loss of 0.034 with k_re = 10; k_re = 1 cannot go below 0.48.
    assert fit.final_loss[0] < 0.06
    unit = fit_ranking_rewards("ptr_unit_k", [demo], COORDS, FEATURES, seeds=[3]).final_loss[0]
    assert unit > 0.45
