"""Motion planning of the acquisition: move times, smooth moves, face standoffs, sweep and approach plans."""

import math

import numpy as np
import pytest

from sonographer.geometry import PROBE_THICKNESS_M, PROBE_WIDTH_M, probe_pose_from_vector
from sonographer.planning.motion import (COMFORT_RZ_DEG, along_axis, face_command, face_standoff, lateral_error,
                                         make_approach_plan, make_sweep_plan, mirror_to_band, move_time,
                                         smooth_move_plan)
from sonographer.planning.scan_path import plan_scan_path


def test_move_time_is_set_by_the_slower_of_travel_and_turn():
    X_a = probe_pose_from_vector(0.5, 0.0, 0.1)
    X_b = probe_pose_from_vector(0.6, 0.0, 0.1)
    assert move_time(X_a, X_b, 0.05, math.radians(15)) == pytest.approx(2.0)
    X_c = probe_pose_from_vector(0.5, 0.0, 0.1, rz=math.radians(90))
    assert move_time(X_a, X_c, 0.05, math.radians(15)) == pytest.approx(6.0)
    assert move_time(X_a, X_a, 0.05, math.radians(15)) == 0.05  # the minimum


def test_smooth_move_starts_and_stops_at_rest_with_the_given_peak_speed():
    X_from = probe_pose_from_vector(0.5, 0.0, 0.06)
    X_to = probe_pose_from_vector(0.51, 0.0, 0.06)
    plan = smooth_move_plan(X_from, X_to, t0=2.0, force_N=5.0, speed_m_s=0.01, turn_rad_s=math.radians(5))
    duration = 1.5 * 0.01 / 0.01  # 1.5 x the move time at the peak speed: the mean is 2/3 of the peak
    assert plan.times_s[0] == 2.0 and plan.end_time_s == pytest.approx(2.0 + duration)
    np.testing.assert_allclose(plan.X_WI[-1], X_to, atol=1e-15)
    np.testing.assert_allclose(plan.pose(2.0 + duration / 2)[:3, 3], [0.505, 0.0, 0.06], atol=1e-12)
    assert set(plan.phases) == {"press"} and np.all(plan.forces_N == 5.0)
    # Knots on the smooth step s = 3 tau^2 - 2 tau^3: mean speeds per eighth rise from and return to 0.
    tau = np.linspace(0.0, 1.0, 9)
    v_expected = 0.01 * np.diff(3 * tau ** 2 - 2 * tau ** 3) / (duration / 8)
    v = np.diff(plan.X_WI[:, 0, 3]) / np.diff(plan.times_s)
    np.testing.assert_allclose(v, v_expected, rtol=1e-9)
    assert v[0] < 0.25 * v.max() and v.max() < 0.01


def test_face_standoff_keeps_the_lowest_corner_above_the_surface():
    upright = probe_pose_from_vector(0.5, 0.0, 0.06)
    assert face_standoff(upright, 0.003) == pytest.approx(0.003)
    rx = math.radians(30)
    tilted = probe_pose_from_vector(0.5, 0.0, 0.06, rx=rx)
    # The face's lower long edge is T/2 sin(rx) below the centre; backing off along z_I rises cos(rx) per m.
    assert face_standoff(tilted, 0.003) == pytest.approx((0.003 + PROBE_THICKNESS_M / 2 * math.sin(rx)) / math.cos(rx))
    ry = math.radians(10)
    tipped = probe_pose_from_vector(0.5, 0.0, 0.06, ry=ry)
    assert face_standoff(tipped, 0.003) == pytest.approx((0.003 + PROBE_WIDTH_M / 2 * math.sin(ry)) / math.cos(ry))


def test_along_axis_face_command_and_lateral_error():
    X = probe_pose_from_vector(0.5, 0.01, 0.06, rx=math.radians(20))
    up = along_axis(X, -0.004)
    np.testing.assert_allclose(up[:3, 3], X[:3, 3] - 0.004 * X[:3, 2])
    np.testing.assert_allclose(up[:3, :3], X[:3, :3])
    shift = np.array([0.001, -0.002, 0.0])
    cmd = face_command(X, shift, 0.003)
    np.testing.assert_allclose(cmd[:3, 3], X[:3, 3] - face_standoff(X, 0.003) * X[:3, 2] + shift)
    # A measured face centre off the goal along z_I only has no lateral error; across z_I all of it.
    np.testing.assert_allclose(lateral_error(X, X[:3, 3] + 0.003 * X[:3, 2]), 0.0, atol=1e-15)
    np.testing.assert_allclose(lateral_error(X, X[:3, 3] - 0.002 * X[:3, 0]), 0.002 * X[:3, 0], atol=1e-15)


def test_mirror_to_band_turns_the_probe_round_only_outside_the_band():
    v = np.array([0.5, 0.0, 0.06, 0.2, 0.1, math.pi])  # 135 deg from the comfortable 45 deg
    m = mirror_to_band(v)
    np.testing.assert_allclose(m, [0.5, 0.0, 0.06, -0.2, -0.1, 0.0], atol=1e-15)
    inside = np.array([0.5, 0.0, 0.06, 0.2, 0.1, math.radians(COMFORT_RZ_DEG + 80)])
    np.testing.assert_allclose(mirror_to_band(inside), inside)
    assert v[5] == math.pi  # the input is not changed


def _path():
    return plan_scan_path([0.6, -0.03, 0.06], [0.5, -0.03, 0.06], [0.5, 0.03, 0.06], overlap_m=0.005)


def test_sweep_plan_approach_descent_and_retract_geometry():
    path = _path()
    start = probe_pose_from_vector(0.55, 0.0, 0.15)
    plan = make_sweep_plan(path, start, force_N=5.0, speed_m_s=0.01, hover_m=0.02, contact_speed_m_s=0.006)
    waypoints = path.waypoints()
    np.testing.assert_allclose(plan.X_WI[0], start)
    # Travel in the air half a probe width above the hover height, then descend: fast to 13 mm, at the
    # contact speed to the 3 mm standoff, where force mode takes over.
    travel = 0.02 + PROBE_WIDTH_M / 2
    np.testing.assert_allclose(plan.X_WI[1][:3, 3], waypoints[0] + [0, 0, travel], atol=1e-12)
    np.testing.assert_allclose(plan.X_WI[2][:3, 3], waypoints[0] + [0, 0, 0.013], atol=1e-12)
    np.testing.assert_allclose(plan.X_WI[3][:3, 3], waypoints[0] + [0, 0, 0.003], atol=1e-12)
    assert plan.times_s[2] - plan.times_s[1] == pytest.approx((travel - 0.013) / 0.04)
    assert plan.times_s[3] - plan.times_s[2] == pytest.approx(0.010 / 0.006)
    assert plan.phases[:4] == ["approach", "approach", "approach", "press"]
    assert plan.forces_N[3] == 5.0 and plan.times_s[4] - plan.times_s[3] == pytest.approx(1.0)  # press 1 s
    # The probe stays pointing down, along the mirrored yaw of the path, on every knot after the start.
    rz = mirror_to_band(np.array([0, 0, 0, 0, 0, path.rz]))[5]
    for X in plan.X_WI[1:]:
        np.testing.assert_allclose(X[:3, :3], probe_pose_from_vector(0, 0, 0, rz=rz)[:3, :3], atol=1e-12)
    # Retract straight up to the hover height over the last waypoint.
    assert plan.phases[-2:] == ["retract", "done"] and plan.forces_N[-2] == 0.0
    np.testing.assert_allclose(plan.X_WI[-1][:3, 3], waypoints[-1] + [0, 0, 0.02], atol=1e-12)
    assert plan.times_s[-1] - plan.times_s[-2] == pytest.approx(0.02 / 0.04)


def test_approach_plan_lifts_first_when_below_the_travel_height():
    target = probe_pose_from_vector(0.55, 0.02, 0.058)
    low = probe_pose_from_vector(0.5, 0.0, 0.061)
    plan = make_approach_plan(low, target, force_N=5.0, hover_m=0.015)
    travel = 0.015 + PROBE_WIDTH_M / 2
    assert plan.X_WI[1][2, 3] == pytest.approx(0.058 + travel)  # lifted in place ...
    np.testing.assert_allclose(plan.X_WI[1][:2, 3], low[:2, 3])
    np.testing.assert_allclose(plan.X_WI[2][:3, 3], target[:3, 3] + [0, 0, travel])  # ... then above the target
    high = probe_pose_from_vector(0.5, 0.0, 0.2)
    assert make_approach_plan(high, target, 5.0, 0.015).X_WI[1][2, 3] == pytest.approx(0.2)  # no lift needed
    assert plan.phases[-2:] == ["press", "press"]
    assert plan.times_s[-1] - plan.times_s[-2] == pytest.approx(1.5)
