"""Vessel and organ error metrics against hand-computed answers."""

import math

import numpy as np
import pytest

from sonographer.geometry import probe_pose_from_vector, rot_z
from sonographer.planning.metrics import organ_errors, rotation_angle, vessel_errors


def test_vessel_in_plane_has_zero_errors_anywhere_along_it():
    # Vessel along x at y = 0.01, depth 30 mm; probe long axis along x over it.
    p_C, d = np.array([0.0, 0.01, -0.03]), np.array([1.0, 0.0, 0.0])
    for x in (-0.02, 0.0, 0.04):
        e = vessel_errors(probe_pose_from_vector(x, 0.01, 0.0), p_C, d)
        assert e.position_m == pytest.approx(0.0, abs=1e-12)
        assert e.rotation_rad == pytest.approx(0.0, abs=1e-7)


def test_vessel_offset_and_rotation():
    p_C, d = np.array([0.0, 0.0, -0.03]), np.array([1.0, 0.0, 0.0])
    e = vessel_errors(probe_pose_from_vector(0.01, 0.004, 0.0), p_C, d)
    assert e.position_m == pytest.approx(0.004)
    # Rotated by 7 degrees about the vertical right over the vessel: plane crosses the vessel at the beam axis.
    e = vessel_errors(probe_pose_from_vector(0.0, 0.0, 0.0, rz=math.radians(7)), p_C, -d)
    assert e.position_m == pytest.approx(0.0, abs=1e-12)
    assert math.degrees(e.rotation_rad) == pytest.approx(7.0)
    # Rotated by 173 degrees is the same line orientation error of 7 degrees.
    e = vessel_errors(probe_pose_from_vector(0.0, 0.0, 0.0, rz=math.radians(173)), p_C, d)
    assert math.degrees(e.rotation_rad) == pytest.approx(7.0)


def test_vessel_tilted_plane_distance():
    # Tilt rx about the long axis: the plane through the face centre misses a vessel at depth h by h tan(rx).
    h, rx = 0.03, math.radians(10)
    e = vessel_errors(probe_pose_from_vector(0.0, 0.0, 0.0, rx=rx), np.array([0, 0, -h]), np.array([1.0, 0, 0]))
    # Nearest point of the vessel to the tilted beam axis is (., 0, -h); its distance to the plane is h sin(rx).
    assert e.position_m == pytest.approx(h * math.sin(rx))
    assert e.rotation_rad == pytest.approx(0.0, abs=1e-7)


def test_organ_errors_and_mirror_equivalence():
    star = probe_pose_from_vector(0.01, 0.02, 0.0, rx=math.radians(4), rz=math.radians(30))
    e = organ_errors(probe_pose_from_vector(0.013, 0.024, -0.002, rx=math.radians(4), rz=math.radians(36)), star)
    assert e.position_m == pytest.approx(0.005)
    assert e.position_3d_m == pytest.approx(math.sqrt(0.005 ** 2 + 0.002 ** 2))
    assert math.degrees(e.rotation_rad) == pytest.approx(6.0)
    # The same plane seen from the probe turned by 180 degrees about its beam axis: zero rotation error.
    mirrored = star.copy()
    mirrored[:3, :3] = star[:3, :3] @ rot_z(math.pi)
    assert organ_errors(mirrored, star).rotation_rad == pytest.approx(0.0, abs=1e-7)


def test_rotation_angle_closed_form():
    assert rotation_angle(rot_z(0.3)) == pytest.approx(0.3)
    assert rotation_angle(np.eye(3)) == 0.0
