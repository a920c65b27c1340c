"""The press scenario end to end: force, pose and tilt targets, fault cases, rotations, regression.

One simulation per module-scoped fixture; every assertion on a run shares it.
"""

import json
from pathlib import Path

import numpy as np
import pytest

from station_press_common import PRESS_SLIDE, REGRESSION_TIMES_S

from sonographer.diagrams.press import PressOptions, RunPress
from sonographer.geometry import probe_vector_from_pose
from sonographer.scenario import load_scenario

REGRESSION_FILE = Path(__file__).parent / "data" / "station_press_regression.json"


@pytest.fixture(scope="module")
def press_slide():
    import time

    start_wall, start_cpu = time.perf_counter(), time.process_time()
    result = RunPress(load_scenario(), PRESS_SLIDE)
    result.measured_outside = (time.perf_counter() - start_wall, time.process_time() - start_cpu)
    return result


@pytest.fixture(scope="module")
def fault_depth():
    return RunPress(load_scenario(), PressOptions(force_N=0.0, depth_mm=30.0, duration_s=2.0))


@pytest.fixture(scope="module")
def fault_force():
    return RunPress(load_scenario(), PressOptions(force_N=40.0, duration_s=4.0))


def test_press_at_5N_mean_std_settle_and_no_spike(press_slide):
    r = press_slide.report
    assert not r["safety_stopped"]
    assert abs(r["mean_force_N"] - 5.0) < 0.2
    assert r["std_force_N"] < 0.2
    assert r["settle_time_s"] is not None and r["settle_time_s"] <= 1.5
    assert r["max_force_N"] <= 10.0  # no sample above 10 N in the whole run (approach included)
    # the settled window really is the last second of the press and the force there is in contact
    t, press = press_slide.t, press_slide.plan.phase_window("press")
    window = (t >= press[1] - 1.0) & (t < press[1])
    assert window.sum() >= 490 and np.all(press_slide.force[window] > 4.5)


def test_slide_40mm_at_10mm_per_s_keeps_force_pose_and_tilt(press_slide):
    r = press_slide.report
    assert 4.0 <= r["slide_force_min_N"] and r["slide_force_max_N"] <= 6.0
    assert r["lateral_error_mm"] < 1.0
    assert r["tilt_error_deg"] < 1.0
    assert abs(r["slide_distance_mm"] - 40.0) < 1.0
    # measured slide speed in the constant-speed middle of the slide
    start, end = press_slide.plan.phase_window("slide")
    t = press_slide.t
    mid = (t > start + 1.0) & (t < end - 1.0)
    speed = np.linalg.norm(np.diff(press_slide.p_WI[mid], axis=0), axis=1) / np.diff(t[mid])
    assert np.median(speed) == pytest.approx(0.010, rel=0.03)


def test_speed_figures_are_consistent_with_the_simulated_time(press_slide):
    # The speed target (real-time factor >= 1) is measured by `sonographer bench station`, not here: a
    # timed unit test fails on a slower or loaded machine.  What this test pins is that the report's times
    # are the run's own: the simulated time ends at the last logged sample, and the wall and CPU times
    # the report gives lie within what the test measured around the whole call (which also builds the
    # diagram), so a report that timed the wrong thing, or nothing, fails.
    r = press_slide.report
    wall_outside, cpu_outside = press_slide.measured_outside
    assert r["sim_time_s"] == pytest.approx(press_slide.t[-1], abs=0.01)
    assert 0.3 * wall_outside < r["wall_time_s"] <= wall_outside
    assert 0.3 * cpu_outside < r["cpu_time_s"] <= cpu_outside + 0.05
    assert r["real_time_factor"] * r["wall_time_s"] == pytest.approx(r["sim_time_s"], rel=1e-6)


def test_joint_limits_respected(press_slide):
    from sonographer.diagrams.station import MakeControlPlant

    plant = MakeControlPlant(load_scenario())
    q = press_slide.q
    assert np.all(q >= plant.GetPositionLowerLimits()) and np.all(q <= plant.GetPositionUpperLimits())


def test_regression_force_and_pose_at_fixed_times(press_slide):
    stored = json.loads(REGRESSION_FILE.read_text())
    tol = stored["tolerances"]
    assert [s["t_s"] for s in stored["samples"]] == pytest.approx(REGRESSION_TIMES_S, abs=1e-9)
    for s in stored["samples"]:
        i = int(np.argmin(np.abs(press_slide.t - s["t_s"])))
        assert press_slide.force[i] == pytest.approx(s["contact_force_N"], abs=tol["contact_force_N"]), s["t_s"]
        X = np.eye(4)
        X[:3, :3], X[:3, 3] = press_slide.R_WI[i], press_slide.p_WI[i]
        v = probe_vector_from_pose(X)
        np.testing.assert_allclose(v[:3], s["probe_pose"][:3], atol=tol["position_m"], err_msg=f"t={s['t_s']}")
        np.testing.assert_allclose(v[3:], s["probe_pose"][3:], atol=tol["angle_rad"], err_msg=f"t={s['t_s']}")


@pytest.mark.parametrize("fixture", ["fault_depth", "fault_force"])
def test_fault_trips_stop_bounds_peak_and_relieves(fixture, request):
    result = request.getfixturevalue(fixture)
    r = result.report
    assert r["safety_stopped"] is True and r["safety_trip_time_s"] is not None
    assert r["max_force_N"] <= 27.0
    assert r["force_below_2N_after_trip_s"] is not None and r["force_below_2N_after_trip_s"] <= 0.5
    # it was the force that tripped it: above 25 N just before the trip, never before
    t = result.t
    before = t < r["safety_trip_time_s"] - 0.01
    assert result.force_norm[before].max() <= 25.0 + 1e-9
    assert result.force_norm[t <= r["safety_trip_time_s"]].max() > 24.0
    # latched (never reset) and holding still: below 2 N and below 1 mm/s over the last 0.3 s
    trip_index = int(np.argmax(result.stopped > 0.5))
    assert np.all(result.stopped[trip_index:] > 0.5)
    last = t > t[-1] - 0.3
    assert np.all(result.force_norm[last] < 2.0)
    speed = np.linalg.norm(np.diff(result.p_WI[last], axis=0), axis=1) / np.diff(t[last])
    assert speed.max() < 1e-3


@pytest.mark.parametrize("yaw_deg", [0.0, 30.0, 60.0, 90.0])
def test_press_works_with_phantom_rotated(yaw_deg, request):
    if yaw_deg == 0.0:
        result = request.getfixturevalue("press_slide")  # the shared run is the 0 deg case
    else:
        scenario = load_scenario()
        scenario.phantom.yaw_deg = yaw_deg
        result = RunPress(scenario, PressOptions(force_N=5.0, duration_s=2.2))
    r = result.report
    assert not r["safety_stopped"]
    assert abs(r["mean_force_N"] - 5.0) < 0.2 and r["std_force_N"] < 0.2
    assert r["settle_time_s"] <= 1.5 and r["max_force_N"] <= 10.0
    assert r["lateral_error_mm"] < 1.0 and r["tilt_error_deg"] < 1.0
    # the probe's long axis follows the phantom's x axis
    t = result.t
    press = result.plan.phase_window("press")
    i = int(np.searchsorted(t, press[1]) - 1)
    x_I = result.R_WI[i][:, 0]
    assert np.degrees(np.arctan2(x_I[1], x_I[0])) == pytest.approx(yaw_deg, abs=1.0)


def test_safety_latch_clears_only_by_explicit_reset(fault_force):
    simulator = fault_force.extra["simulator"]
    station = fault_force.extra["station"]
    context = simulator.get_mutable_context()
    station_context = station.GetMyMutableContextFromRoot(context)
    port = station.GetOutputPort("safety_stopped")
    assert port.Eval(station_context)[0] == 1.0
    simulator.clear_monitor()  # RunPress's monitor ends runs 1 s after a trip
    simulator.AdvanceTo(context.get_time() + 0.2)  # still latched while time passes
    assert port.Eval(station_context)[0] == 1.0
    controller = station.GetSubsystemByName("controller")
    controller.ResetSafetyStop(controller.GetMyMutableContextFromRoot(context))
    assert port.Eval(station_context)[0] == 0.0


def test_controller_keeps_tracking_the_desired_pose_while_stopped(fault_depth):
    # After an explicit reset the velocity feedforward is a finite difference against this memory;
    # it must be the latest desired pose, not the one at the trip (the depth plan moves ~8 mm after it).
    simulator = fault_depth.extra["simulator"]
    station = fault_depth.extra["station"]
    controller = station.GetSubsystemByName("controller")
    context = controller.GetMyContextFromRoot(simulator.get_context())
    t = context.get_time()
    prev = context.get_discrete_state(4).value()  # previous desired pose [p; R column-major]
    plan = fault_depth.plan
    trip = fault_depth.report["safety_trip_time_s"]
    assert np.linalg.norm(plan.pose(t)[:3, 3] - plan.pose(trip)[:3, 3]) > 1e-3  # the case is meaningful
    np.testing.assert_allclose(prev[:3], plan.pose(t)[:3, 3], atol=1e-4)
