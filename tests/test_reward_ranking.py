"""Ranking supervision: pose differences, the generalized global distance (eqs. 1-3), pair labels, BCE loss."""

import math

import numpy as np
import pytest
import torch

from sonographer.errors import DataError
from sonographer.geometry import probe_pose_from_vector
from sonographer.models import ranking


def _poses(vectors):
    return np.stack([probe_pose_from_vector(*v) for v in vectors])


def test_rotation_sign_and_wraparound_are_handled_as_rotations():
    end = probe_pose_from_vector(0, 0, 0, 0, 0, math.radians(179))
    frames = _poses([(0, 0, 0, 0, 0, math.radians(-179)),  # 2 degrees away across the +-pi wrap
                     (0, 0, 0, 0, 0, math.radians(174)),   # -5 degrees
                     (0, 0, 0, 0, 0, math.radians(-176))])  # +5 degrees
    d = ranking.pose_differences(frames, end)
    angles = np.degrees(np.linalg.norm(d[:, 3:], axis=1))
    np.testing.assert_allclose(angles, [2.0, 5.0, 5.0], atol=1e-9)
    np.testing.assert_allclose(d[:, :3], 0.0, atol=1e-12)


def test_translation_is_expressed_in_the_end_frame():
    # End probe turned 90 degrees about the vertical: a world +y step is along the probe's long axis x_E.
    end = probe_pose_from_vector(0.1, 0.2, 0.0, 0, 0, math.pi / 2)
    frame = probe_pose_from_vector(0.1, 0.23, 0.0, 0, 0, math.pi / 2)
    d = ranking.pose_differences(frame[None], end)[0]
    np.testing.assert_allclose(d, [0.03, 0, 0, 0, 0, 0], atol=1e-12)


def test_generalized_distance_matches_closed_form():
    rng = np.random.default_rng(0)
    demos = []
    for _ in range(3):
        v = rng.normal(size=(40, 6)) * [0.01, 0.02, 0.003, 0.1, 0.05, 0.3]
        demos.append(_poses(v))
    dists, gd = ranking.generalized_distances(demos)
    diffs = [ranking.state_differences(s) for s in demos]
    d_max = np.concatenate(diffs).max(axis=0)
    # Eq. 3 reduces to D^2 = k_t |d_t|^2 / sum(d_max_t^2) + k_r |d_r|^2 / sum(d_max_r^2).
    for d, D in zip(diffs, dists):
        expected = np.sqrt(0.5 * np.sum(d[:, :3] ** 2, 1) / np.sum(d_max[:3] ** 2)
                           + 0.5 * np.sum(d[:, 3:] ** 2, 1) / np.sum(d_max[3:] ** 2))
        np.testing.assert_allclose(D, expected, rtol=1e-12)
        assert D[-1] == 0.0
    np.testing.assert_allclose(gd.weights.sum(), 1.0)
    assert gd(d_max[None])[0] == pytest.approx(1.0)
    assert max(D.max() for D in dists) <= 1.0 + 1e-12


def test_generic_vectors_and_constant_dof():
    # Grid-world style 2-D states; the second coordinate never changes -> weight 0, no division by zero.
    demo = np.array([[0.0, 3.0], [1.0, 3.0], [2.0, 3.0], [4.0, 3.0]])
    (D,), gd = ranking.generalized_distances([demo])
    np.testing.assert_allclose(D, [1.0, 0.75, 0.5, 0.0])
    np.testing.assert_allclose(gd.weights, [1.0, 0.0])


def test_nan_pose_is_a_data_error():
    demo = _poses([(0, 0, 0, 0, 0, 0)] * 3)
    demo[1, 0, 3] = np.nan
    with pytest.raises(DataError, match="state 1"):
        ranking.state_differences(demo)


def test_spatial_pairs_count_and_labels():
    rng = np.random.default_rng(1)
    demos = [_poses(rng.normal(size=(n, 6)) * 0.01) for n in (150, 120, 100, 300, 101)]
    data = ranking.build_ranking_data(demos, frames_per_demo=100)
    assert len(data.distances) == 500
    assert len(data.pairs) == 124_750
    d1 = data.distances[data.pairs[:, 0]]
    d2 = data.distances[data.pairs[:, 1]]
    assert np.all(data.labels[d1 > d2] == 1.0)
    assert np.all(data.labels[d1 < d2] == 0.0)
    # The five end frames all have D = 0: their 10 mutual pairs are ties.
    assert np.sum(data.labels == 0.5) >= 10
    # Each demonstration keeps its first and last frame.
    for k, n in enumerate((150, 120, 100, 300, 101)):
        frames = data.frame_index[data.demo_index == k]
        assert frames[0] == 0 and frames[-1] == n - 1


def test_temporal_pairs_are_within_demonstrations_and_balanced():
    pairs, g = ranking.temporal_pairs([3, 4])
    assert len(pairs) == 2 * (3 + 6)
    demo_of = np.array([0, 0, 0, 1, 1, 1, 1])
    assert np.all(demo_of[pairs[:, 0]] == demo_of[pairs[:, 1]])
    assert np.all((pairs[:, 0] < pairs[:, 1]) == (g == 1.0))
    assert g.mean() == 0.5


def test_ranking_loss_is_bce_and_keeps_its_gradient_on_misranked_pairs():
    r1 = torch.tensor([0.2, 0.75], requires_grad=True)
    r2 = torch.tensor([0.7, 0.25], requires_grad=True)
    g = torch.tensor([1.0, 1.0])
    loss = ranking.ranking_loss(r1, r2, g, k_re=10.0)
    logits = 10.0 * (r2 - r1).detach()
    expected = -torch.log(torch.sigmoid(logits)).mean()
    assert loss.item() == pytest.approx(expected.item(), rel=1e-6)
    loss.backward()
    # The mis-ranked pair (error 0.5) has d loss / d r2 = -10 sigmoid(-(-5)) / 2 ~= -4.97; a sum of
    # sigmoids would give 10 s (1 - s) ~= 0.066 there.
    assert r2.grad[1].item() == pytest.approx(-10 * (1 - torch.sigmoid(torch.tensor(-5.0)).item()) / 2, rel=1e-5)
    assert abs(r2.grad[1].item()) > 4.0


def test_soft_labels_are_the_logistic_of_the_distance_difference():
    distances = np.array([0.0, 0.01, 0.05, 0.5])
    pairs, g = ranking.spatial_pair_labels(distances, label_scale=0.02)
    d1, d2 = distances[pairs[:, 0]], distances[pairs[:, 1]]
    np.testing.assert_allclose(g, 1.0 / (1.0 + np.exp(-(d1 - d2) / 0.02)), rtol=1e-6)
    # hand-computed: D 0.01 vs 0 is half a scale apart; 0.5 vs 0 is 25 scales, a hard label
    by_pair = {tuple(p): v for p, v in zip(pairs.tolist(), g)}
    assert by_pair[(0, 1)] == pytest.approx(1.0 / (1.0 + math.exp(0.5)), rel=1e-6)
    assert by_pair[(0, 3)] == pytest.approx(0.0, abs=1e-10)
    # a zero scale is the paper's hard labels
    _, hard = ranking.spatial_pair_labels(distances, pairs, label_scale=0.0)
    np.testing.assert_array_equal(hard, np.where(d1 > d2, 1.0, 0.0))
    for bad in (-0.1, float("nan")):
        with pytest.raises(DataError, match="label_scale"):
            ranking.spatial_pair_labels(distances, pairs, label_scale=bad)


def test_end_pose_scatter_is_the_median_end_to_end_distance_within_each_phantom():
    distance = ranking.GlobalDistance(d_max=np.array([0.01, 0.01, 0.01, 0.1, 0.1, 0.1]),
                                      weights=np.array([0.5, 0, 0, 0, 0, 0]))  # D = sqrt(0.5) |x| / 0.01
    start = probe_pose_from_vector(0.05, 0, 0, 0, 0, 0)
    ends = [0.0, 0.001, 0.003, 0.5]  # the last phantom's only demonstration pairs with nobody

    def demo(x):
        return np.stack([start, probe_pose_from_vector(x, 0, 0, 0, 0, 0)])

    scatter = ranking.end_pose_scatter([demo(x) for x in ends], ["a", "a", "a", "b"], distance)
    # pairs within "a": |x| differences 0.001, 0.003, 0.002 m -> median 0.002 m
    assert scatter == pytest.approx(math.sqrt(0.5) * 0.002 / 0.01, rel=1e-9)
    with pytest.raises(DataError, match="two demonstrations of one phantom"):
        ranking.end_pose_scatter([demo(0.0), demo(0.1)], ["a", "b"], distance)
    with pytest.raises(DataError, match="group names"):
        ranking.end_pose_scatter([demo(0.0)], ["a", "b"], distance)
