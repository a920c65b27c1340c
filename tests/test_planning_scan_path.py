"""Scan path of paper eq. 13: line spacing, coverage, direction, and bad regions."""

import math

import numpy as np
import pytest

from sonographer.errors import SonographerError
from sonographer.geometry import PROBE_WIDTH_M
from sonographer.planning.scan_path import (check_region_on_surface, check_region_reachable,
                                            parallelogram_corners, plan_scan_path)


def _covered_fraction(path, corners, width, n=4000, seed=0):
    """Monte-Carlo fraction of the parallelogram's area swept by the probe strips."""
    rng = np.random.default_rng(seed)
    p1, p2, p3, _ = corners
    a, b = rng.random((2, n))
    pts = p2 + a[:, None] * (p1 - p2) + b[:, None] * (p3 - p2)
    u = path.step_direction
    # Strip of line k: offset along u within +-width/2 of the line's offset (the line runs along the long edge).
    s = (pts - p2) @ u
    # For a non-rectangular parallelogram, measure the offset along u after removing the long-edge component.
    long_dir = path.sweep_direction
    denom = 1 - (u @ long_dir) ** 2
    s = ((pts - p2) @ u - ((pts - p2) @ long_dir) * (u @ long_dir)) / denom
    off = path.offsets_m
    inside = np.any(np.abs(s[:, None] - off[None, :]) <= width / 2 + 1e-12, axis=1)
    return inside.mean()


def test_rectangle_lines_follow_eq13_and_long_edge():
    p1, p2, p3 = np.array([0.10, 0.0, 0.0]), np.zeros(3), np.array([0.0, 0.09, 0.0])
    w, eps = 0.02, 0.004
    path = plan_scan_path(p1, p2, p3, w, eps)
    # Long edge is P2->P1 (x); the probe steps along y.
    np.testing.assert_allclose(path.sweep_direction, [1, 0, 0])
    np.testing.assert_allclose(path.step_direction, [0, 1, 0])
    n = math.ceil((0.09 - eps) / (w - eps))
    assert len(path.lines) == n == 6
    # Eq. 13 offsets (1/2 + j) w - j eps for all but the last, which is clamped to L - w/2.
    j = np.arange(n - 1)
    np.testing.assert_allclose(path.offsets_m[:-1], (0.5 + j) * w - j * eps)
    assert path.offsets_m[-1] == pytest.approx(0.09 - w / 2)
    # Lines alternate direction and each spans the long edge.
    for k, (start, end) in enumerate(path.lines):
        assert np.linalg.norm(end - start) == pytest.approx(0.10)
        assert np.sign((end - start)[0]) == (1 if k % 2 == 0 else -1)
    # Probe long axis along y: rz = 90 degrees.
    assert path.rz == pytest.approx(math.pi / 2)
    poses = path.waypoint_poses()
    np.testing.assert_allclose(poses[0][:3, 0], [0, 1, 0], atol=1e-12)
    np.testing.assert_allclose(poses[0][:3, 2], [0, 0, -1], atol=1e-12)
    assert path.length_m == pytest.approx(n * 0.10 + path.offsets_m[-1] - path.offsets_m[0])


def test_probe_wider_than_region_gives_one_middle_line():
    path = plan_scan_path([0.0, 0.08, 0.0], [0.0, 0.0, 0.0], [0.03, 0.0, 0.0], PROBE_WIDTH_M, 0.005)
    assert len(path.lines) == 1
    np.testing.assert_allclose(path.lines[0][0], [0.015, 0.0, 0.0])
    np.testing.assert_allclose(path.lines[0][1], [0.015, 0.08, 0.0])


@pytest.mark.parametrize("skew", [0.0, 0.02])
def test_strips_cover_whole_parallelogram(skew):
    p2 = np.array([0.4, -0.1, 0.05])
    p1 = p2 + np.array([0.12, 0.0, 0.0])
    p3 = p2 + np.array([skew, 0.07, 0.0])
    path = plan_scan_path(p1, p2, p3, PROBE_WIDTH_M, 0.005)
    frac = _covered_fraction(path, parallelogram_corners(p1, p2, p3), PROBE_WIDTH_M)
    assert frac == 1.0
    # Neighbouring strips overlap by at least eps0 and no strip leaves the region.
    short_len = np.linalg.norm(p3 - p2)
    assert np.all(np.diff(path.offsets_m) <= PROBE_WIDTH_M - 0.005 + 1e-12)
    assert path.offsets_m[0] - PROBE_WIDTH_M / 2 >= -1e-12
    assert path.offsets_m[-1] + PROBE_WIDTH_M / 2 <= short_len + 1e-12


def test_point_order_does_not_change_coverage():
    p1, p2, p3 = np.array([0.0, 0.06, 0.0]), np.zeros(3), np.array([0.11, 0.0, 0.0])
    a = plan_scan_path(p1, p2, p3)
    b = plan_scan_path(p3, p2, p1)
    np.testing.assert_allclose(a.lines, b.lines)


@pytest.mark.parametrize("points, message", [
    (([0, 0, 0], [0, 0, 0], [0.1, 0, 0]), "coincide"),
    (([0.1, 0, 0], [0, 0, 0], [0.2, 0, 0]), "collinear"),
    (([0.1, 0, 0], [0, 0, 0], [0, np.nan, 0]), "finite"),
])
def test_degenerate_regions_raise(points, message):
    with pytest.raises(SonographerError, match=message):
        plan_scan_path(*points)


def test_bad_overlap_raises():
    with pytest.raises(SonographerError, match="overlap"):
        plan_scan_path([0.1, 0, 0], [0, 0, 0], [0, 0.1, 0], 0.02, 0.02)


def test_region_off_phantom_surface_raises():
    box = np.array([0.12, 0.08, 0.06])
    check_region_on_surface(np.array([[0.05, 0.03, 0.0], [-0.05, -0.03, 0.0]]), box)
    with pytest.raises(SonographerError, match="point 2 .* off the phantom's top"):
        check_region_on_surface(np.array([[0.0, 0.0, 0.0], [0.07, 0.0, 0.0]]), box)
    with pytest.raises(SonographerError, match="off the phantom surface"):
        check_region_on_surface(np.array([[0.0, 0.0, 0.01]]), box)


def test_region_out_of_reach_raises():
    check_region_reachable(np.array([[0.55, 0.0, 0.1]]))
    with pytest.raises(SonographerError, match="out of the robot's reach"):
        check_region_reachable(np.array([[1.2, 0.0, 0.1]]))
    with pytest.raises(SonographerError, match="out of the robot's reach"):
        check_region_reachable(np.array([[0.05, 0.0, 0.3]]))
