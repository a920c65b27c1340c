"""The safety envelope's load-time half: range, type and finiteness checks of every scenario field,
duplicate YAML keys, empty and non-mapping files; and the pure limiter arithmetic (sonographer/safety.py)."""

import dataclasses
import math

import numpy as np
import pytest

from sonographer.errors import ConfigError
from sonographer.safety import (FORCE_LIMIT_CEILING_N, IIWA7_TORQUE_LIMITS_NM, IIWA7_VELOCITY_LIMITS_RAD_S,
                                LIMIT_SPEED_M_S, SETPOINT_MARGIN_N, allowed_speed_into_contact,
                                clamp_force_setpoint, contact_push_cap, joint_speed_brake, speed_brake_force,
                                step_toward_pose)
from sonographer.scenario import RANGES, Scenario, _scalar_fields, load_scenario, validate_scenario


def _load(tmp_path, text):
    path = tmp_path / "s.yaml"
    path.write_text(text)
    return load_scenario(path)


def _refused(tmp_path, text, *needles):
    with pytest.raises(ConfigError) as info:
        _load(tmp_path, text)
    message = str(info.value)
    assert "\n" not in message
    for needle in needles:
        assert needle in message, message
    return message


def test_every_numeric_field_has_a_range_and_the_defaults_lie_inside():
    scenario = Scenario()
    numeric = {key for key, kind, _ in _scalar_fields(scenario) if kind in (int, float)}
    assert numeric - set(RANGES) == set(), "numeric scenario fields without a range in RANGES"
    assert set(RANGES) - numeric == set(), "RANGES names fields that do not exist"
    validate_scenario(scenario)
    validate_scenario(load_scenario())


def test_force_limit_can_be_lowered_but_not_raised(tmp_path):
    assert _load(tmp_path, "controller: {safety_force_limit_n: 10}\n").controller.safety_force_limit_n == 10
    _refused(tmp_path, "controller: {safety_force_limit_n: 1000}\n", "controller.safety_force_limit_n",
             "1000", "[3, 25] N", "never raised above 25 N")
    assert RANGES["controller.safety_force_limit_n"].high == FORCE_LIMIT_CEILING_N == 25.0


@pytest.mark.parametrize("text, key, value, allowed", [
    ("controller: {translational_stiffness: 1.0e12}\n", "controller.translational_stiffness", "1e+12",
     "[10, 3000] N/m"),
    ("controller: {approach_speed_mm_s: 1.0e6}\n", "controller.approach_speed_mm_s", "1e+06", "[0.5, 10] mm/s"),
    ("controller: {damping_ratio: 0.01}\n", "controller.damping_ratio", "0.01", "[0.5, 2]"),
    ("controller: {max_speed_mm_s: 500}\n", "controller.max_speed_mm_s", "500", "[1, 50] mm/s"),
    ("controller: {force_rate_limit_n_per_s: 0}\n", "controller.force_rate_limit_n_per_s", "0", "(0, 30] N/s"),
    ("planner: {rz_max_deg: 1.0e9}\n", "planner.rz_max_deg", "1e+09", "[-360, 360] deg"),
    ("plant: {time_step: 0.01}\n", "plant.time_step", "0.01", "[0.0001, 0.002] s"),
    ("phantom: {hydroelastic_modulus_pa: 1.0e9}\n", "phantom.hydroelastic_modulus_pa", "1e+09", "or 0"),
    ("imaging: {rows: 100000}\n", "imaging.rows", "100000", "[8, 1024] px"),
    ("fine_search: {move_speed_mm_s: 1000}\n", "fine_search.move_speed_mm_s", "1000", "(0, 50] mm/s"),
    ("scan: {speed_mm_s: 80}\n", "scan.speed_mm_s", "80", "(0, 50] mm/s"),
])
def test_out_of_range_values_are_refused_naming_key_value_and_range(tmp_path, text, key, value, allowed):
    _refused(tmp_path, text, key, f"= {value} ", allowed)


@pytest.mark.parametrize("text, key", [
    ("controller: {rotational_stiffness: .nan}\n", "controller.rotational_stiffness"),
    ("controller: {hold_damping_per_s: .inf}\n", "controller.hold_damping_per_s"),
    ("fine_search: {settle_s: .inf}\n", "fine_search.settle_s"),
    ("planner: {rx_max_deg: -.inf}\n", "planner.rx_max_deg"),
    ("scan: {region_mm: [[0, 0], [.nan, 0], [1, 1]]}\n", "scan.region_mm"),
])
def test_non_finite_values_are_refused(tmp_path, text, key):
    message = _refused(tmp_path, text, key)
    assert "finite" in message or "non-finite" in message


def test_wrong_types_and_choices_are_refused(tmp_path):
    _refused(tmp_path, "controller: {translational_stiffness: stiff}\n", "translational_stiffness")
    _refused(tmp_path, "plant: {contact_model: point}\n", "plant.contact_model", "hydroelastic")
    _refused(tmp_path, "plant: {discrete_contact_approximation: tamsi}\n", "plant.discrete_contact_approximation")
    _refused(tmp_path, "scan: {compounding: median}\n", "scan.compounding")


def test_cross_field_limits_are_refused(tmp_path):
    _refused(tmp_path, "controller: {safety_force_limit_n: 8}\nscan: {contact_force_n: 10}\n",
             "scan.contact_force_n", "below controller.safety_force_limit_n")
    _refused(tmp_path, "controller: {max_speed_mm_s: 10}\n", "scan.speed_mm_s", "controller.max_speed_mm_s")
    _refused(tmp_path, "planner: {rz_step_deg: 0.5, rz_min_deg: -360, rz_max_deg: 360, rx_step_deg: 0.5}\n",
             "planner.rz_*/rx_*", "cells")


def test_duplicate_keys_are_refused_at_any_depth(tmp_path):
    _refused(tmp_path, "controller:\n  safety_force_limit_n: 25\n  safety_force_limit_n: 900\n",
             "'safety_force_limit_n' twice", "lines 2 and 3")
    _refused(tmp_path, "plant: {time_step: 0.002}\nplant: {time_step: 0.001}\n", "'plant' twice")


def test_empty_and_non_mapping_files_say_so(tmp_path):
    _refused(tmp_path, "", "is empty")
    _refused(tmp_path, "# only a comment\n", "is empty")
    _refused(tmp_path, "- plant\n- phantom\n", "must be a mapping", "list")
    _refused(tmp_path, "42\n", "must be a mapping", "int")
    _refused(tmp_path, "controller:\n", "section 'controller' is empty")


def test_scenarios_built_in_code_are_checked_by_the_station():
    from sonographer.diagrams.station import MakeAcquisitionStation

    scenario = load_scenario()
    scenario.controller = dataclasses.replace(scenario.controller, safety_force_limit_n=1000.0)
    with pytest.raises(ConfigError, match="controller.safety_force_limit_n"):
        MakeAcquisitionStation(scenario)


def test_published_iiwa7_limits():
    np.testing.assert_allclose(np.degrees(IIWA7_VELOCITY_LIMITS_RAD_S), [98, 98, 100, 130, 140, 180, 180])
    np.testing.assert_allclose(IIWA7_TORQUE_LIMITS_NM, [176, 176, 110, 110, 110, 40, 40])


def test_force_setpoint_is_clamped_above_the_limit():
    assert clamp_force_setpoint(5.0, 25.0) == 5.0
    assert clamp_force_setpoint(200.0, 25.0) == 25.0 + SETPOINT_MARGIN_N
    assert clamp_force_setpoint(float("nan"), 25.0) == 0.0 and clamp_force_setpoint(-3.0, 25.0) == 0.0


def test_reference_governor_passes_small_steps_and_limits_large_ones():
    R = np.eye(3)
    p, R_out, limited = step_toward_pose(np.zeros(3), R, np.array([1e-5, 0, 0]), R, np.zeros(3), 1e-4, 1e-3)
    assert not limited and p[0] == 1e-5 and R_out is R
    p, _, limited = step_toward_pose(np.zeros(3), R, np.array([0.03, 0.04, 0.0]), R, np.zeros(3), 1e-4, 1e-3)
    assert limited and np.linalg.norm(p) == pytest.approx(1e-4) and p[1] / p[0] == pytest.approx(4 / 3)
    w = np.array([0.0, 0.0, 0.5])
    c, s = math.cos(0.5), math.sin(0.5)
    R_cmd = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])
    _, R_step, limited = step_toward_pose(np.zeros(3), R, np.zeros(3), R_cmd, w, 1.0, 0.01)
    assert limited and math.atan2(R_step[1, 0], R_step[0, 0]) == pytest.approx(0.01)


def test_speed_into_contact_falls_to_the_limit_speed_near_the_limit():
    top = 0.02
    assert allowed_speed_into_contact(5.0, 25.0, top) == top
    assert allowed_speed_into_contact(25.0, 25.0, top) == pytest.approx(LIMIT_SPEED_M_S)
    assert allowed_speed_into_contact(40.0, 25.0, top) == pytest.approx(LIMIT_SPEED_M_S)
    mid = allowed_speed_into_contact(20.0, 25.0, top)
    assert LIMIT_SPEED_M_S < mid < top
    # the cap balances the contact force and brakes the excess speed within the brake time
    assert contact_push_cap(20.0, 0.011, 0.001, 27.0, 0.008) == pytest.approx(20.0 - 27.0 * 0.01 / 0.008)


def test_brakes_act_only_above_their_limits():
    assert np.all(speed_brake_force(np.array([0.01, 0, 0]), 0.1, 10.0, 0.01) == 0)
    f = speed_brake_force(np.array([0.2, 0, 0]), 0.1, 10.0, 0.01)
    assert f[0] == pytest.approx(-10.0 * 0.1 / 0.01) and f[1] == 0
    v = 0.5 * IIWA7_VELOCITY_LIMITS_RAD_S
    assert joint_speed_brake(v, np.ones(7), 0.01) is None
    v[5] = -IIWA7_VELOCITY_LIMITS_RAD_S[5]
    tau = joint_speed_brake(v, np.ones(7), 0.01)
    assert tau[5] == pytest.approx(0.1 * IIWA7_VELOCITY_LIMITS_RAD_S[5] / 0.01) and np.all(np.delete(tau, 5) == 0)
