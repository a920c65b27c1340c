"""The safety envelope's bound, property-based: for random accepted controller settings and random
commands, short press simulations keep the peak contact force at most 27 N and, after a trip, bring it
below 2 N within 0.5 s (docs/station.md, "Safety envelope").

Few examples of short simulations (about a minute on two cores); ``deadline=None`` because one
simulation takes seconds.
"""

import dataclasses

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput

from sonographer.diagrams.station import MakeAcquisitionStation, SetStationInitialConfiguration, SolveProbeIK
from sonographer.geometry import probe_pose_from_vector
from sonographer.safety import PEAK_FORCE_BOUND_N, RELIEF_TIME_S, RELIEVED_FORCE_N
from sonographer.scenario import RANGES, load_scenario, validate_scenario
from sonographer.planning.trajectories import ProbeCommandPlan, make_press_plan
from sonographer.systems.probe_command import ProbeCommandSource


def _in_range(key, low=None, high=None):
    r = RANGES[f"controller.{key}"]
    lo = r.low if low is None else max(low, r.low)
    hi = r.high if high is None else min(high, r.high)
    return st.floats(lo, hi, exclude_min=r.low_open and low is None, allow_nan=False)


CONTROLLER = st.fixed_dictionaries({
    "translational_stiffness": _in_range("translational_stiffness"),
    "rotational_stiffness": _in_range("rotational_stiffness"),
    "damping_ratio": _in_range("damping_ratio"),
    "force_integral_gain": _in_range("force_integral_gain"),
    # slow ramps and approaches only make the runs longer; the fast ends are the hostile ones
    "force_rate_limit_n_per_s": _in_range("force_rate_limit_n_per_s", low=10.0),
    "approach_speed_mm_s": _in_range("approach_speed_mm_s", low=4.0),
    "safety_force_limit_n": _in_range("safety_force_limit_n"),
    "hold_damping_per_s": _in_range("hold_damping_per_s"),
    "max_speed_mm_s": _in_range("max_speed_mm_s", low=10.0),
    "contact_speed_limit_mm_s": _in_range("contact_speed_limit_mm_s"),
    "inertia_refresh_steps": st.integers(1, int(RANGES["controller.inertia_refresh_steps"].high)),
})

# ("force", setpoint N) presses in force mode; ("depth", mm) commands the probe that deep in pose mode at
# the plan's speeds; ("jab", mm) steps the pose command from the hover pose to that depth at once.
COMMAND = st.one_of(st.tuples(st.just("force"), st.floats(1.0, 200.0)),
                    st.tuples(st.just("depth"), st.floats(5.0, 50.0)),
                    st.tuples(st.just("jab"), st.floats(5.0, 50.0)))

HOVER_M = 0.006


def _plan(scenario, X_WI_surface, command):
    kind, value = command
    v_app = scenario.controller.approach_speed_mm_s * 1e-3
    if kind == "force":
        return make_press_plan(X_WI_surface, value, 2.5, hover_m=HOVER_M, contact_speed_m_s=v_app)
    if kind == "depth":
        return make_press_plan(X_WI_surface, 0.0, 1.0, hover_m=HOVER_M, depth_m=value * 1e-3,
                               contact_speed_m_s=v_app, approach_speed_m_s=0.05)
    X_hover, X_deep = X_WI_surface.copy(), X_WI_surface.copy()
    X_hover[:3, 3] -= HOVER_M * X_WI_surface[:3, 2]
    X_deep[:3, 3] += value * 1e-3 * X_WI_surface[:3, 2]
    return ProbeCommandPlan([0.0, 0.05, 3.0], [X_hover, X_deep, X_deep], [0.0, 0.0, 0.0],
                            ["approach", "press", "done"])


def run_bounded(scenario, command, max_time_s=4.0):
    """Runs one command on the station; returns (times, |F| samples, trip time or None, |F| at trip + 0.5 s)."""
    builder = DiagramBuilder()
    station, handles = MakeAcquisitionStation(scenario, return_handles=True)
    builder.AddSystem(station)
    X_WI_surface = handles.X_WPh @ probe_pose_from_vector(0.0, 0.0, 0.0)
    plan = _plan(scenario, X_WI_surface, command)
    q0 = SolveProbeIK(handles.control_plant, plan.pose(0.0))
    source = builder.AddSystem(ProbeCommandSource(plan))
    builder.Connect(source.GetOutputPort("X_WI_desired"), station.GetInputPort("X_WI_desired"))
    builder.Connect(source.GetOutputPort("contact_force_desired"), station.GetInputPort("contact_force_desired"))
    log = LogVectorOutput(station.GetOutputPort("wrench_measured"), builder, scenario.plant.time_step)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    station_context = station.GetMyMutableContextFromRoot(context)
    SetStationInitialConfiguration(station, station_context, q0)
    stop = station.GetOutputPort("safety_stopped")
    simulator.Initialize()
    end = min(plan.end_time_s, max_time_s)
    trip = None
    t = 0.0
    while t < end and trip is None:
        t = min(end, t + 0.05)
        simulator.AdvanceTo(t)
        if stop.Eval(station_context)[0] > 0.5:
            trip = float(np.asarray(station.GetOutputPort("controller_status").Eval(station_context))[3])
    relieved = None
    if trip is not None:
        simulator.AdvanceTo(trip + RELIEF_TIME_S)
        relieved = float(np.linalg.norm(station.GetOutputPort("wrench_measured").Eval(station_context)[3:]))
    data = log.FindLog(context)
    force = np.linalg.norm(data.data()[3:], axis=0)
    return data.sample_times(), force, trip, relieved


@settings(max_examples=6, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(gains=CONTROLLER, command=COMMAND)
def test_peak_force_and_relief_are_bounded_for_accepted_settings_and_commands(gains, command):
    scenario = load_scenario()
    scenario.controller = dataclasses.replace(scenario.controller, **gains)
    # the planning sections' speeds must stay within the drawn Cartesian limit to be accepted
    scenario.scan.speed_mm_s = min(scenario.scan.speed_mm_s, scenario.controller.max_speed_mm_s)
    scenario.fine_search.move_speed_mm_s = min(scenario.fine_search.move_speed_mm_s,
                                               scenario.controller.max_speed_mm_s)
    scenario.scan.contact_force_n = min(scenario.scan.contact_force_n, 0.5 * scenario.controller.safety_force_limit_n)
    validate_scenario(scenario)  # every drawn setting is one the loader accepts
    t, force, trip, relieved = run_bounded(scenario, command)
    assert force.max() <= PEAK_FORCE_BOUND_N, (gains, command, force.max())
    if trip is not None:
        after = (t >= trip) & (t <= trip + RELIEF_TIME_S)
        assert relieved < RELIEVED_FORCE_N or force[after].min() < RELIEVED_FORCE_N, (gains, command, relieved)


@pytest.mark.parametrize("command", [("force", 200.0), ("jab", 40.0)])
def test_hostile_commands_at_the_edges_of_the_ranges_stay_bounded(command):
    """The stiffest, fastest accepted controller against a 200 N setpoint and a 40 mm step command."""
    scenario = load_scenario()
    edge = {key.split(".", 1)[1]: RANGES[key].high for key in RANGES if key.startswith("controller.")
            and key.split(".", 1)[1] in ("translational_stiffness", "force_integral_gain",
                                         "force_rate_limit_n_per_s", "approach_speed_mm_s", "max_speed_mm_s",
                                         "contact_speed_limit_mm_s")}
    scenario.controller = dataclasses.replace(scenario.controller, **edge)
    scenario.phantom.hydroelastic_modulus_pa = RANGES["phantom.hydroelastic_modulus_pa"].high  # the stiffest
    scenario.scan.speed_mm_s = min(scenario.scan.speed_mm_s, scenario.controller.max_speed_mm_s)
    t, force, trip, relieved = run_bounded(validate_scenario(scenario), command)
    assert trip is not None  # both commands press past the limit: the latch must act
    assert force.max() <= PEAK_FORCE_BOUND_N
    assert force[t < trip - 0.01].max() <= scenario.controller.safety_force_limit_n + 1e-9
    assert relieved < RELIEVED_FORCE_N
