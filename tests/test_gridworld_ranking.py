"""Grid-world ranking supervision (models/ranking.py on cell coordinates) and the learners' pairs."""

import numpy as np
import pytest
import torch

from sonographer.gridworld.learners import (cell_pair_weights, encode_cells, nearest_end_distances,
                                             ranking_pairs, train_ranking_rewards)
from sonographer.gridworld.world import GridWorld
from sonographer.models import ranking


def test_generalized_distance_hand_computed_on_cells():
    # One demonstration (row, col): (0, 0) -> (0, 3) -> (4, 3), ending at (4, 3).
    demo = np.array([[0, 0], [0, 3], [4, 3]], dtype=float)
    (D,), distance = ranking.generalized_distances([demo])
    # |differences| to the end: (4, 3), (4, 0), (0, 0); d_max = (4, 3); one translational group with
    # k = 1: weights 16/25 and 9/25, so D = sqrt(16/25 * (4/4)^2 + 9/25 * (3/3)^2) = 1, sqrt(16/25) = 0.8, 0.
    np.testing.assert_allclose(distance.d_max, [4.0, 3.0])
    np.testing.assert_allclose(distance.weights, [16 / 25, 9 / 25])
    np.testing.assert_allclose(D, [1.0, 0.8, 0.0])


def test_generalized_distance_across_two_demonstrations():
    # d_max is global: demo A spans 2 rows, demo B 4 columns.
    a = np.array([[2, 5], [0, 5]], dtype=float)
    b = np.array([[9, 0], [9, 4]], dtype=float)
    (Da, Db), distance = ranking.generalized_distances([a, b])
    np.testing.assert_allclose(distance.d_max, [2.0, 4.0])
    w = np.array([4 / 20, 16 / 20])
    np.testing.assert_allclose(Da, [np.sqrt(w[0] * 1.0), 0.0])
    np.testing.assert_allclose(Db, [np.sqrt(w[1] * 1.0), 0.0])


def test_spatial_pair_labels_hand_computed():
    pairs, g = ranking.spatial_pair_labels(np.array([1.0, 0.8, 0.0, 0.8]))
    table = {tuple(p): float(x) for p, x in zip(pairs.tolist(), g)}
    # g = 1 when the second frame is closer to the end (larger reward expected), 0.5 on ties.
    assert table == {(0, 1): 1.0, (0, 2): 1.0, (0, 3): 1.0, (1, 2): 1.0, (1, 3): 0.5, (2, 3): 0.0}


def test_temporal_pairs_stay_within_each_demonstration():
    pairs, g = ranking.temporal_pairs([3, 2])
    got = sorted((int(i), int(j), float(x)) for (i, j), x in zip(pairs, g))
    expected = sorted([(0, 1, 1.0), (0, 2, 1.0), (1, 2, 1.0), (1, 0, 0.0), (2, 0, 0.0), (2, 1, 0.0),
                       (3, 4, 1.0), (4, 3, 0.0)])
    assert got == expected


def test_nearest_end_distance_flips_a_gpsr_label():
    # a: (0, 0) -> (0, 9); b: (0, 5) -> (0, 1).  Frame (0, 0) is 9 from its own end but 1 from b's end;
    # frame (0, 5) is 4 from both ends.
    a = np.array([[0, 0], [0, 9]], dtype=float)
    b = np.array([[0, 5], [0, 1]], dtype=float)
    da, db = nearest_end_distances([a, b])
    np.testing.assert_allclose(da, [1.0, 0.0])
    np.testing.assert_allclose(db, [4.0, 0.0])
    pairs = ranking.all_pairs(4).tolist()
    k = pairs.index([0, 2])  # pooled frame 0 = (0, 0), frame 2 = (0, 5)
    _, g_gpsr = ranking_pairs("own_end", [a, b])
    _, g_near = ranking_pairs("nearest_end", [a, b])
    assert g_gpsr[k] == 1.0  # GPSR: own-end distance 9 > 4, so (0, 5) should get the larger reward
    assert g_near[k] == 0.0  # nearest end: 1 < 4, so (0, 0) should


def test_cell_aggregation_keeps_the_loss_exact():
    rng = np.random.default_rng(0)
    cells = rng.integers(6, size=30)
    pairs = ranking.all_pairs(30)
    labels = rng.choice([0.0, 0.5, 1.0], size=len(pairs)).astype(np.float32)
    unique, cell_pairs, mean_g, counts = cell_pair_weights(cells, pairs, labels)
    reward = torch.tensor(rng.random(6))  # reward of each cell id
    r = reward[torch.from_numpy(cells)]
    keep = cells[pairs[:, 0]] != cells[pairs[:, 1]]
    p = torch.from_numpy(pairs[keep])
    full = ranking.ranking_loss(r[p[:, 0]], r[p[:, 1]], torch.from_numpy(labels[keep]), 10.0)
    ru = reward[torch.from_numpy(unique)]
    logits = ranking.ranking_logits(ru[cell_pairs[:, 0]], ru[cell_pairs[:, 1]], 10.0)
    w = torch.from_numpy(counts / counts.sum())
    aggregated = torch.nn.functional.binary_cross_entropy_with_logits(
        logits, torch.from_numpy(mean_g), weight=w, reduction="sum")
    assert float(full) == pytest.approx(float(aggregated), rel=1e-9)
    assert counts.sum() == keep.sum()


def test_gpsr_learns_a_map_peaking_at_the_common_end():
    world = GridWorld(size=6)
    coords = world.cell_coordinates()
    end = world.index(3, 3)
    demos = [np.array([world.index(0, 0), world.index(0, 1), world.index(1, 1), world.index(2, 1),
                       world.index(3, 1), world.index(3, 2), end]),
             np.array([world.index(5, 5), world.index(4, 5), world.index(4, 4), world.index(3, 4), end])]
    features = encode_cells(coords, world.size, "onehot")
    maps = train_ranking_rewards("gpsr", [demos, demos[::-1]], coords, features, seeds=[0, 1])
    assert maps.shape == (2, world.n_states)
    rewards = train_ranking_rewards("gpsr", [demos, demos[::-1]], coords, features, seeds=[0, 1],
                                    map_scores=False)
    assert np.all((rewards >= 0) & (rewards <= 1))
    np.testing.assert_allclose(rewards, 1 / (1 + np.exp(-maps)), atol=1e-6)  # reward = sigmoid(score)
    assert maps[0].argmax() == end and maps[1].argmax() == end
    # Farther along each demonstration from the end means a lower reward.
    for demo in demos:
        assert np.all(np.diff(maps[0][demo]) > 0)
    again = train_ranking_rewards("gpsr", [demos, demos[::-1]], coords, features, seeds=[0, 1])
    np.testing.assert_array_equal(maps, again)
