"""Regression tests on the analysis runs' diagram outputs: force steps (ideal sensing) and the joint-torque
estimate at its documented defaults, pinned in tests/data/analysis_regression.json (regenerate with
``python scripts/make_analysis_regression.py`` only after an intentional change); and the linear model's
low-frequency gain against the simulated one on both phantoms (slow).

Tolerances: forces +-0.005 N (as the station's press regression), rise and settling times +-0.01 s,
overshoot +-0.5 percentage points, steady-state errors +-0.005 N; LogVectorOutput logs are bit-identical
on one machine, other CPUs differ in the last digits only.
"""

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

DATA = Path(__file__).parent / "data" / "analysis_regression.json"
_spec = importlib.util.spec_from_file_location("make_analysis_regression",
                                               Path(__file__).parents[1] / "scripts" / "make_analysis_regression.py")
gen = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(gen)


@pytest.fixture(scope="module")
def pinned():
    return json.loads(DATA.read_text())


@pytest.fixture(scope="module")
def ideal():
    return gen.ideal_run()


@pytest.fixture(scope="module")
def sensed():
    return gen.sensed_run()


def test_step_figures_match_the_pinned_run(ideal, pinned):
    assert len(ideal.steps) == len(pinned["steps"]) == 2
    for got, want in zip(ideal.steps, pinned["steps"]):
        for key, tol in (("rise_time_s", 0.01), ("settling_time_s", 0.01), ("overshoot_pct", 0.5),
                         ("steady_state_error_N", 0.005), ("peak_force_N", 0.005)):
            assert got[key] is not None and got[key] == pytest.approx(want[key], abs=tol), key
    assert np.allclose(gen.samples(ideal, pinned["sample_times_s"]), pinned["forces_N"], atol=0.005)
    assert not ideal.safety_stopped


def test_step_figures_meet_the_design_targets(ideal):
    for step in ideal.steps:  # well damped, no steady-state error, settled within the hold
        assert step["overshoot_pct"] < 15.0
        assert abs(step["steady_state_error_N"]) < 0.1  # within 1 % of 10 N after the 1 s hold
        assert step["settling_time_s"] < 1.0
    assert ideal.max_force_N < 25.0


def test_joint_torque_estimate_holds_the_press_and_matches_the_pinned_run(sensed, pinned):
    s = gen.settled(sensed)
    assert abs(s["mean_true_N"] - 5.0) <= 0.3 and s["std_true_N"] < 0.2  # the requirement, on the TRUE force
    assert abs(s["mean_sensed_N"] - 5.0) < 0.05  # the loop regulates what it senses
    assert s["std_sensed_N"] > 1e-3  # the estimate is noisy: the sensing system is in the loop
    assert s["max_force_N"] < 25.0 and not sensed.safety_stopped
    for key in ("mean_true_N", "std_true_N", "mean_sensed_N", "std_sensed_N", "max_force_N"):
        assert s[key] == pytest.approx(pinned["sensed"][key], abs=0.005), key
    assert np.allclose(gen.samples(sensed, pinned["sample_times_s"][:5]), pinned["sensed_forces_N"], atol=0.005)


@pytest.fixture(scope="module")
def equilibria():
    """The settled 5 N press of a built-in scenario, computed once per module."""
    from sonographer.analysis.linearize import equilibrium_from_press
    from sonographer.scenario import load_scenario

    cache = {}

    def get(name: str):
        if name not in cache:
            cache[name] = (load_scenario(name), equilibrium_from_press(load_scenario(name), 5.0))
        return cache[name]

    return get


def _low_frequency_check(scenario, lin, amplitude_N: float):
    from sonographer.analysis.linearize import linear_report
    from sonographer.analysis.runs import run_force_frequency

    sim = run_force_frequency(scenario, 5.0, f_min_hz=0.5, f_max_hz=4.0, n_freqs=3, period_s=2.0, periods=1,
                              settle_s=1.0, amplitude_N=amplitude_N)
    assert not sim.rate_limited and not any(sim.monitor_periods.values())  # no limiter shaped the response
    assert set(sim.monitor_periods) == {"reference_governor", "slow_zone_reference", "contact_push_cap",
                                        "slow_zone_brake", "probe_speed_brake", "joint_speed_brake"}
    report = linear_report(lin, sim.freqs_hz)
    assert report["stable"]
    return report, sim


@pytest.mark.slow
@pytest.mark.parametrize("name", ["default", "kidney"])
def test_linear_model_predicts_the_simulated_low_frequency_gain(name, equilibria):
    """The secant linear model (the default) against a 0.5 N multisine, on the gel (default) and the wax
    (kidney).  Tolerance: 2 % on |H| at the lowest excited frequency (0.5 Hz), 5 degrees on its phase."""
    from sonographer.analysis.linearize import linearize_loop

    scenario, eq = equilibria(name)
    report, sim = _low_frequency_check(scenario, linearize_loop(scenario, eq=eq), 0.5)
    assert report["plant_linearization"] == "secant"
    assert report["magnitude"][0] == pytest.approx(abs(sim.H[0]), rel=0.02)
    assert abs(report["phase_deg"][0] - np.degrees(np.angle(sim.H[0]))) < 5.0


@pytest.mark.slow
def test_taylor_model_predicts_the_small_signal_gain_on_the_gel(equilibria):
    """On the gel the contact force is nearly flat in a friction band a few micrometres wide around the
    settled press: the exact local (Taylor) model predicts a 0.002 N multisine (0.2 um of motion), which
    stays inside it.  Tolerances: 2 % on |H| at 0.5 Hz, 5 degrees; the band's local stiffness is below a
    third of the secant one."""
    from sonographer.analysis.linearize import contact_stiffness, linearize_loop

    scenario, eq = equilibria("default")
    report, sim = _low_frequency_check(scenario, linearize_loop(scenario, eq=eq, plant_steps=None), 0.002)
    assert report["plant_linearization"] == "taylor"
    assert report["magnitude"][0] == pytest.approx(abs(sim.H[0]), rel=0.02)
    assert abs(report["phase_deg"][0] - np.degrees(np.angle(sim.H[0]))) < 5.0
    k = contact_stiffness(scenario, eq)
    assert 0.0 < k["contact_stiffness_local_N_m"] < k["contact_stiffness_secant_N_m"] / 3.0


def test_ideal_sensing_wires_the_true_wrench_and_the_others_insert_the_sensing_system():
    from sonographer.diagrams.station import MakeAcquisitionStation
    from sonographer.scenario import load_scenario

    scenario = load_scenario("default")
    station, h = MakeAcquisitionStation(scenario, return_handles=True)
    assert h.sensing is None and not station.HasSubsystemNamed("force_sensing")
    scenario.sensing.mode = "wrist_ft"
    station, h = MakeAcquisitionStation(scenario, return_handles=True)
    assert h.sensing is not None and station.HasSubsystemNamed("force_sensing")
    assert station.HasOutputPort("wrench_sensed") and station.HasOutputPort("contact_force_sensed")
