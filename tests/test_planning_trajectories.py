"""Probe command plans: interpolation, time scaling, forces, phases and the press plan's knots."""

import math

import numpy as np
import pytest

from sonographer.planning.trajectories import SEGMENT_PHASES, ProbeCommandPlan, make_press_plan, profiles_for


def _rz(angle):
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _two_knots(profile="linear", forces=(2.0, 5.0)):
    X0, X1 = np.eye(4), np.eye(4)
    X1[:3, :3] = _rz(math.pi / 2)
    X1[:3, 3] = [0.1, 0.0, -0.02]
    return ProbeCommandPlan(np.array([1.0, 3.0]), np.array([X0, X1]), np.array(forces), ["press", "done"],
                            [profile, "linear"])


def test_pose_interpolates_position_linearly_and_orientation_by_slerp():
    plan = _two_knots()
    X = plan.pose(2.0)  # halfway
    np.testing.assert_allclose(X[:3, 3], [0.05, 0.0, -0.01], atol=1e-15)
    np.testing.assert_allclose(X[:3, :3], _rz(math.pi / 4), atol=1e-12)
    np.testing.assert_allclose(plan.pose(1.5)[:3, :3], _rz(math.pi / 8), atol=1e-12)
    # Clamped at both ends.
    np.testing.assert_allclose(plan.pose(0.0), plan.X_WI[0])
    np.testing.assert_allclose(plan.pose(9.0), plan.X_WI[1])


@pytest.mark.parametrize("profile, progress", [("linear", 0.5), ("accel", 0.25), ("decel", 0.75)])
def test_profiles_scale_the_progress_along_a_segment(profile, progress):
    plan = _two_knots(profile)
    np.testing.assert_allclose(plan.pose(2.0)[:3, 3], progress * np.array([0.1, 0.0, -0.02]), atol=1e-15)


def test_force_is_piecewise_constant_and_phase_ends_in_done():
    plan = _two_knots()
    assert plan.force(0.0) == 2.0 and plan.force(2.9) == 2.0 and plan.force(3.0) == 5.0
    assert plan.phase(1.0) == "press" and plan.phase(3.0) == "done"
    assert plan.end_time_s == 3.0
    assert plan.segment(0.5) == 0 and plan.segment(2.0) == 0 and plan.segment(5.0) == 1


def test_plan_owns_read_only_copies_of_its_arrays():
    X = np.array([np.eye(4), np.eye(4)])
    X[1, 0, 3] = 0.1
    plan = ProbeCommandPlan(np.array([0.0, 1.0]), X, np.zeros(2))
    X[1, 0, 3] = 0.5  # the caller's array changes; the plan does not
    assert plan.pose(1.0)[0, 3] == pytest.approx(0.1)
    assert plan.phases == ["press", "press"] and plan.profiles == ["linear", "linear"]
    for a in (plan.times_s, plan.X_WI, plan.forces_N):
        with pytest.raises(ValueError):
            a[0] = 1.0
    plan.pose(0.5)[0, 3] = 9.0  # poses returned are the caller's
    assert plan.pose(0.5)[0, 3] == pytest.approx(0.05)


def test_bad_plans_are_refused():
    two = np.array([np.eye(4), np.eye(4)])
    with pytest.raises(ValueError, match="equal lengths"):
        ProbeCommandPlan(np.array([0.0, 1.0]), two, np.zeros(3))
    with pytest.raises(ValueError, match="unknown phase"):
        ProbeCommandPlan(np.array([0.0, 1.0]), two, np.zeros(2), ["press", "wiggle"])
    with pytest.raises(ValueError, match="increase"):
        ProbeCommandPlan(np.array([1.0, 1.0]), two, np.zeros(2))
    with pytest.raises(ValueError, match="profiles"):
        ProbeCommandPlan(np.array([0.0, 1.0]), two, np.zeros(2), profiles=["linear", "jerk"])
    assert "slide" in SEGMENT_PHASES


def test_press_plan_knots_without_slide():
    # hover 30 mm, standoff 2 mm, 20 mm/s approach, the last 10 mm before the standoff at 10 mm/s.
    plan = make_press_plan(np.eye(4), 5.0, 1.0)
    np.testing.assert_allclose(plan.times_s, [0.0, 0.9, 1.9, 2.9, 4.3], atol=1e-12)
    np.testing.assert_allclose(plan.X_WI[:, 2, 3], [-0.03, -0.012, -0.002, -0.002, -0.03], atol=1e-15)
    assert plan.phases == ["approach", "approach", "press", "retract", "done"]
    assert list(plan.forces_N) == [0.0, 0.0, 5.0, 0.0, 0.0]
    assert plan.phase_window("press") == pytest.approx((1.9, 2.9))
    assert plan.phase_window("slide") is None


def test_press_plan_slide_ramps_its_speed_up_and_down():
    plan = make_press_plan(np.eye(4), 5.0, 1.0, slide_m=0.02, slide_speed_m_s=0.01, slide_ramp_s=0.4)
    start, end = plan.phase_window("slide")
    assert end - start == pytest.approx(0.02 / 0.01 + 0.4)
    slide = [k for k, p in enumerate(plan.phases) if p == "slide"]
    assert [plan.profiles[k] for k in slide] == ["accel", "linear", "decel"]
    np.testing.assert_allclose(plan.X_WI[slide, 0, 3], [0.0, 0.002, 0.018], atol=1e-15)
    t = np.linspace(start, end, 241)
    x = np.array([plan.pose(ti)[0, 3] for ti in t])
    v = np.diff(x) / np.diff(t)
    assert v[0] < 0.001 and v[-1] < 0.001  # starts and stops without a step
    assert v.max() == pytest.approx(0.01, rel=1e-6)
    assert np.all(np.abs(np.diff(v)) < 0.0005)  # no jump in between
    assert plan.pose(end)[0, 3] == pytest.approx(0.02)


def test_profiles_for_gives_the_slide_knots_their_profiles_in_order():
    assert profiles_for(["approach", "slide", "slide", "hold"], ["accel", "decel"]) == \
        ["linear", "accel", "decel", "linear"]
    assert profiles_for(["slide", "slide"], ["accel"]) == ["accel", "linear"]
