"""Cleaning demonstrations by their final poses (eqs. 11-12), fitted leave-one-out."""

import numpy as np
import pytest

from sonographer.demos.cleaning import clean_demonstrations, final_pose_vectors, mean_rotation
from sonographer.demos.expert import plan_demonstration
from sonographer.errors import DataError
from sonographer.geometry import probe_pose_from_vector, rot_z


def _final_poses(target_kind, seed, off_target=()):
    X_PhT = probe_pose_from_vector(0.0, -0.012, 0.0)
    return np.stack([plan_demonstration(X_PhT, target_kind, seed * 100 + k, off_target=k in off_target).X_PhI[-1]
                     for k in range(10)])


@pytest.mark.parametrize("target_kind", ["line", "point"])
def test_planted_off_target_demonstration_is_rejected_and_normal_ones_kept(target_kind):
    result = clean_demonstrations(_final_poses(target_kind, 1, off_target=(3,)), significance=0.05)
    assert result.rejected == [3]
    assert result.covariance == "full"
    assert result.p_value[3] < 1e-3


def test_in_sample_fit_of_the_paper_can_never_reject_one_of_ten():
    # Squared Mahalanobis distance with the ML covariance fitted on all K points is at most K - 1 = 9,
    # below the 5 % chi-squared threshold of 6 DoF (12.59) -- even with a planted outlier.
    P = final_pose_vectors(_final_poses("point", 2, off_target=(0,)))
    mu, S = P.mean(0), np.cov(P, rowvar=False, bias=True)
    d2 = np.einsum("ki,ij,kj->k", P - mu, np.linalg.pinv(S), P - mu)
    assert d2.max() <= 9.0 + 1e-6
    # The leave-one-out test does reject it (others may fall out by chance at the 5 % level).
    result = clean_demonstrations(P)
    assert 0 in result.rejected and result.p_value[0] < 0.01


def test_false_rejection_rate_matches_the_significance_level():
    # Under the null (all Gaussian) the leave-one-out Hotelling test rejects each demonstration with
    # probability exactly alpha; 400 draws of 10 demonstrations in 4 DoF: 4000 tests.
    rng = np.random.default_rng(0)
    rejected = sum(len(clean_demonstrations(rng.normal(size=(10, 4)) * [1, 2, 3, 4] + 7.0, 0.05).rejected)
                   for _ in range(400))
    rate = rejected / 4000
    assert 0.035 < rate < 0.065


def test_diagonal_fallback_with_few_demonstrations():
    rng = np.random.default_rng(3)
    P = rng.normal(size=(6, 5)) * 0.001
    P[4, 1] += 0.03  # 30 sigma off in one DoF
    result = clean_demonstrations(P)
    assert result.covariance == "diagonal"
    assert 4 in result.rejected and int(np.argmin(result.p_value)) == 4 and result.p_value[4] < 0.005
    # Calibration of the diagonal max-t test under the null: 6 demonstrations, 3 DoF, 1800 tests.
    rejected = sum(len(clean_demonstrations(rng.normal(size=(6, 3)), 0.05).rejected) for _ in range(300))
    assert 0.03 < rejected / 1800 < 0.07


def test_rotations_are_compared_as_rotations_across_the_wrap():
    # Final yaw scattered around 180 deg: +179 and -179 are 2 deg apart, not 358.
    rng = np.random.default_rng(4)
    scatter = rng.normal(0, np.deg2rad(1.0), (10, 3))
    near_pi = np.stack([probe_pose_from_vector(0, 0, 0, a, b, np.pi + c) for a, b, c in scatter])
    near_0 = np.stack([probe_pose_from_vector(0, 0, 0, a, b, c) for a, b, c in scatter])
    vec = final_pose_vectors(near_pi)
    assert np.abs(vec[:, 3:]).max() < np.deg2rad(5.0)
    # The test does not care where the yaws sit: the same scatter about 180 deg and about 0 deg.
    np.testing.assert_allclose(clean_demonstrations(near_pi).statistic, clean_demonstrations(near_0).statistic,
                               rtol=1e-6)
    R = mean_rotation(np.stack([rot_z(a) for a in (0.1, -0.1)]))
    np.testing.assert_allclose(R, np.eye(3), atol=1e-12)


def test_bad_inputs():
    with pytest.raises(DataError, match="at least 3"):
        clean_demonstrations(np.zeros((2, 6)))
    P = np.zeros((5, 6))
    P[2, 0] = np.nan
    with pytest.raises(DataError, match="NaN"):
        clean_demonstrations(P)
