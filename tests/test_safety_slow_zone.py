"""The slow zone's nearest-point query (sonographer.safety.SlowZone.nearest) on known geometry and
against a vectorized numpy evaluation of the same definition."""

from __future__ import annotations

import numpy as np
import pytest

from sonographer.safety import SlowZone

HALF_M = np.array([0.05, 0.04, 0.03])
FACE_I = np.array([[0.0, 0.0, 0.0], [0.01, 0.005, 0.0], [-0.01, 0.005, 0.0], [0.01, -0.005, 0.0],
                   [-0.01, -0.005, 0.0]])


def _rotation(w: np.ndarray) -> np.ndarray:
    angle = np.linalg.norm(w)
    if angle < 1e-12:
        return np.eye(3)
    k = w / angle
    K = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + np.sin(angle) * K + (1.0 - np.cos(angle)) * (K @ K)


def _zone(X_PhW: np.ndarray) -> SlowZone:
    return SlowZone(X_PhW=X_PhW, half_extents_m=HALF_M, points_I=FACE_I)


def _nearest_vectorized(zone: SlowZone, p_WI: np.ndarray, R_WI: np.ndarray):
    """The same query evaluated on whole arrays: the face point of least distance to the block."""
    R, t = zone.X_PhW[:3, :3], zone.X_PhW[:3, 3]
    offsets_W = zone.points_I @ R_WI.T
    q = (p_WI + offsets_W) @ R.T + t
    q[:, 2] += zone.half_extents_m[2]
    outside = np.maximum(np.abs(q) - zone.half_extents_m, 0.0)
    distance = np.linalg.norm(outside, axis=1)
    k = int(np.argmin(distance))
    if distance[k] > 0.0:
        toward_Ph = -np.sign(q[k]) * outside[k] / distance[k]
    else:
        axis = int(np.argmax(np.abs(q[k]) - zone.half_extents_m))
        toward_Ph = np.zeros(3)
        toward_Ph[axis] = -np.sign(q[k, axis]) or -1.0
    return float(distance[k]), R.T @ toward_Ph, offsets_W[k]


def test_face_above_the_top_is_pulled_straight_down():
    zone = _zone(np.eye(4))
    distance, toward, r = zone.nearest(np.array([0.0, 0.0, 0.007]), np.eye(3))
    assert distance == pytest.approx(0.007, abs=1e-15)
    np.testing.assert_allclose(toward, [0.0, 0.0, -1.0], atol=1e-15)
    np.testing.assert_allclose(r, [0.0, 0.0, 0.0], atol=1e-15)


def test_tilted_face_reports_its_lowest_corner_and_the_world_direction():
    # phantom rotated 90 deg about z_W and shifted: the direction comes back in W
    X_WPh = np.eye(4)
    X_WPh[:3, :3] = _rotation(np.array([0.0, 0.0, np.pi / 2]))
    X_WPh[:3, 3] = [0.3, -0.1, 0.2]
    zone = _zone(np.linalg.inv(X_WPh))
    R_WI = _rotation(np.array([0.2, 0.0, 0.0]))  # tilt about x: the -y corners go down
    p_WI = np.array([0.3, -0.1, 0.2 + 0.004])
    distance, toward, r = zone.nearest(p_WI, R_WI)
    low = FACE_I @ R_WI.T
    k = int(np.argmin(low[:, 2]))
    assert distance == pytest.approx(0.004 + low[k, 2], abs=1e-12)
    np.testing.assert_allclose(r, low[k], atol=1e-15)
    np.testing.assert_allclose(toward, [0.0, 0.0, -1.0], atol=1e-12)


def test_inside_the_block_points_deeper_through_the_nearest_face():
    zone = _zone(np.eye(4))
    # 2 mm below the top surface: the top is the nearest face, so "toward the block" is -z
    distance, toward, _ = zone.nearest(np.array([0.0, 0.0, -0.002]), np.eye(3))
    assert distance == 0.0
    np.testing.assert_allclose(toward, [0.0, 0.0, -1.0])
    # near the +x side wall inside: deeper is -x
    distance, toward, _ = zone.nearest(np.array([0.049, 0.0, -0.015]), np.eye(3))
    assert distance == 0.0
    np.testing.assert_allclose(toward, [-1.0, 0.0, 0.0])


def test_matches_the_vectorized_query_on_random_poses():
    rng = np.random.default_rng(7)
    for _ in range(300):
        X_WPh = np.eye(4)
        X_WPh[:3, :3] = _rotation(rng.normal(size=3))
        X_WPh[:3, 3] = rng.uniform(-0.2, 0.2, size=3)
        zone = _zone(np.linalg.inv(X_WPh))
        p_WI = X_WPh[:3, 3] + rng.uniform(-0.09, 0.09, size=3)
        R_WI = _rotation(rng.normal(size=3))
        d, toward, r = zone.nearest(p_WI, R_WI)
        d_ref, toward_ref, r_ref = _nearest_vectorized(zone, p_WI, R_WI)
        assert d == pytest.approx(d_ref, abs=1e-15)
        np.testing.assert_allclose(toward, toward_ref, atol=1e-12)
        np.testing.assert_allclose(r, r_ref, atol=1e-15)
        assert toward.shape == (3,) and r.shape == (3,)
