"""sonographer.geometry: probe pose vectors round-trip and angles come back in (-pi, pi]."""

import numpy as np
import pytest

from sonographer.geometry import ImageGeometry, probe_pose_from_vector, probe_vector_from_pose


def test_pose_vector_round_trip_over_random_poses():
    rng = np.random.default_rng(0)
    for _ in range(500):
        v = np.array([*rng.uniform(-0.5, 0.5, 3), rng.uniform(-1.5, 1.5), rng.uniform(-np.pi, np.pi),
                      rng.uniform(-np.pi, np.pi)])
        w = probe_vector_from_pose(probe_pose_from_vector(*v))
        np.testing.assert_allclose(probe_pose_from_vector(*w), probe_pose_from_vector(*v), atol=1e-12)
        np.testing.assert_allclose(w[:5], v[:5], atol=1e-9)   # |rx| < pi/2: the unique branch


@pytest.mark.parametrize("rz", [np.pi, -np.pi, 3 * np.pi])
def test_half_turn_yaw_is_reported_as_plus_pi(rz):
    assert probe_vector_from_pose(probe_pose_from_vector(0.0, 0.0, 0.0, rz=rz))[5] == pytest.approx(np.pi)


def test_pixel_transform_matches_pixel_centres():
    g = ImageGeometry(rows=5, cols=7)
    centres = g.pixel_centers_I()
    for r, c in ((0, 0), (4, 6), (2, 3)):
        np.testing.assert_allclose((g.X_IImage() @ [c, r, 0, 1])[:3], centres[r, c], atol=1e-15)
    assert centres[0, 0, 0] == pytest.approx(-g.width_m / 2 + g.dx / 2)
    assert centres[4, 0, 2] == pytest.approx(g.depth_m - g.dz / 2)
