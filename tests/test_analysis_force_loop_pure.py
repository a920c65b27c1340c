"""Pure parts of the force-loop analysis: step figures, multisine and frequency estimates, sensing models,
the scenario's sensing section, signal logs and robustness grids (no simulation)."""

import math

import numpy as np
import pytest

from sonographer.analysis.frequency import bandwidth_hz, design_multisine, frequency_response
from sonographer.analysis.robustness import Grid, apply_settings, load_grid, pair_maps
from sonographer.analysis.signal_log import write_signal_log
from sonographer.analysis.step_metrics import step_figures
from sonographer.errors import ConfigError
from sonographer.scenario import Scenario, load_scenario, validate_scenario
from sonographer.sensing import (ft_bias, lowpass_coefficient, normal_draw, torque_sample, wrench_from_torques)


def test_step_figures_of_a_first_order_response():
    tau = 0.1
    t = np.arange(0, 3, 0.001)
    y = np.where(t < 1.0, 2.0, 2.0 + 3.0 * (1 - np.exp(-(t - 1.0) / tau)))
    f = step_figures(t, y, 1.0, 3.0, 2.0, 5.0)
    assert f["rise_time_s"] == pytest.approx(tau * math.log(9), rel=0.02)  # 10 -> 90 %
    assert f["settling_time_s"] == pytest.approx(tau * math.log(50), rel=0.02)  # 2 % band
    assert f["overshoot_pct"] == pytest.approx(0.0, abs=1e-6)
    assert abs(f["steady_state_error_N"]) < 1e-6
    assert f["peak_force_N"] == pytest.approx(5.0, abs=1e-3)


def test_step_figures_of_a_downward_underdamped_step():
    zeta, wn = 0.5, 20.0
    t = np.arange(0, 2, 0.0005)
    wd = wn * math.sqrt(1 - zeta ** 2)
    s = 1 - np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta / math.sqrt(1 - zeta ** 2) * np.sin(wd * t))
    y = 10.0 - 5.0 * s  # 10 -> 5 N
    f = step_figures(t, y, 0.0, 2.0, 10.0, 5.0)
    assert f["overshoot_pct"] == pytest.approx(100 * math.exp(-math.pi * zeta / math.sqrt(1 - zeta ** 2)), rel=0.02)
    assert f["steady_state_error_N"] == pytest.approx(0.0, abs=1e-3)


def test_multisine_respects_its_rate_budget_and_excites_harmonics():
    m = design_multisine(5.0, 0.25, 40.0, 16, 4.0, 0.5, 12.0)
    assert m.max_rate_N_s <= 12.0 + 1e-9
    assert np.allclose(m.freqs_hz * 4.0, np.round(m.freqs_hz * 4.0))
    t = np.arange(0, 4.0, 0.002)
    assert np.max(np.abs(np.diff(m(t)))) / 0.002 <= 12.0
    assert abs(np.mean(m(t)) - 5.0) < 1e-9


def test_frequency_response_recovers_a_first_order_lowpass():
    dt, fc = 0.002, 5.0
    m = design_multisine(5.0, 0.25, 40.0, 12, 4.0, 0.5, 12.0)
    t = np.arange(0, 12.0, dt)
    u = m(t)
    a = lowpass_coefficient(fc, dt)
    y = np.empty_like(u)
    y[0] = u[0]
    for k in range(1, len(u)):
        y[k] = a * y[k - 1] + (1 - a) * u[k]
    H = frequency_response(t, u, y, m, 4.0, 2)
    z = np.exp(2j * np.pi * m.freqs_hz * dt)
    H_true = (1 - a) / (1 - a / z)
    assert np.allclose(H, H_true, rtol=1e-6, atol=1e-9)
    bw = bandwidth_hz(m.freqs_hz, H_true)
    assert bw == pytest.approx(fc, rel=0.1)


def test_noise_is_reproducible_and_independent_of_evaluation_order():
    a = normal_draw(7, 3, 100, 7)
    normal_draw(7, 3, 5, 7)
    assert np.array_equal(a, normal_draw(7, 3, 100, 7))
    assert not np.array_equal(a, normal_draw(7, 3, 101, 7))
    assert not np.array_equal(a, normal_draw(8, 3, 100, 7))
    assert np.all(np.abs(ft_bias(1, 0.3, 0.05)[3:]) <= 0.6 + 1e-12)


def test_joint_torque_estimate_inverts_the_jacobian_and_adds_the_payload_error():
    rng = np.random.default_rng(0)
    J = rng.normal(size=(6, 7))
    W = np.array([0.1, -0.2, 0.05, 1.0, 2.0, -5.0])
    assert np.allclose(wrench_from_torques(J, J.T @ W, 0.0), W)
    est = torque_sample(J, np.eye(7), np.zeros(7), W, 0, 0, 0.0, 0.01, 0.0, 0.0)
    assert est[5] - W[5] == pytest.approx(0.01 * 9.81)
    noisy = np.array([torque_sample(J, np.eye(7), np.zeros(7), W, 0, k, 0.1, 0.0, 0.0, 0.0) for k in range(400)])
    assert 0.0 < np.std(noisy[:, 5]) < 1.0


def test_sensing_section_defaults_and_ranges(tmp_path):
    assert Scenario().sensing.mode == "ideal"
    validate_scenario(Scenario())
    for text, needle in (("sensing: {mode: magic}\n", "sensing.mode"),
                         ("sensing: {delay_periods: 50}\n", "sensing.delay_periods = 50 is outside"),
                         ("sensing: {payload_mass_error_kg: 1.0}\n", "sensing.payload_mass_error_kg"),
                         ("sensing: {torque_noise_std_nm: .nan}\n", "finite"),
                         ("sensing: {filter: 3}\n", "unknown key 'sensing.filter'")):
        f = tmp_path / "s.yaml"
        f.write_text(text)
        with pytest.raises(ConfigError, match=needle.replace(".", r"\.").replace("'", ".")):
            load_scenario(f)
    f = tmp_path / "ok.yaml"
    f.write_text("sensing: {mode: joint_torque, delay_periods: 2}\n")
    assert load_scenario(f).sensing.delay_periods == 2


def test_signal_log_round_trip(tmp_path):
    path = write_signal_log(tmp_path / "a.npz", {"t": np.arange(3.0), "force_true": np.array([0.0, 1.0, 2.0]),
                                                 "q": np.zeros((3, 7))}, ["approach", "press"])
    log = np.load(path)
    assert np.array_equal(log["force_true"], [0, 1, 2]) and log["q"].shape == (3, 7)
    assert "force_true [N]: true force along z_I" in list(log["signals"])
    with pytest.raises(ValueError):
        write_signal_log(tmp_path / "b.npz", {"force_true": np.zeros(3)}, [])
    with pytest.raises(ValueError):
        write_signal_log(tmp_path / "c.npz", {"t": np.zeros(3), "q": np.zeros((2, 7))}, [])


def test_grid_cells_and_pair_maps(tmp_path):
    f = tmp_path / "g.yaml"
    f.write_text("axes:\n  controller.force_integral_gain: [2, 4]\n  phantom.hydroelastic_modulus_pa: [1.0e5, 2.5e6]\n"
                 "  sensing.delay_periods: [0, 1, 2]\nfixed: {sensing.mode: joint_torque}\n")
    g = load_grid(f)
    assert g.shape == (2, 2, 3) and len(g.cells()) == 12
    assert g.cells()[-1] == {"sensing.mode": "joint_torque", "controller.force_integral_gain": 4,
                             "phantom.hydroelastic_modulus_pa": 2.5e6, "sensing.delay_periods": 2}
    results = [{"overshoot_pct": float(k), "stable": k != 5, "margin_N": 20.0 - k} for k in range(12)]
    maps = pair_maps(g, results)
    v, s, m = maps[("controller.force_integral_gain", "sensing.delay_periods")]
    assert v.shape == (2, 3) and v[1, 2] == 11.0 and v[0, 0] == 3.0  # worst over the moduli
    assert not s[0, 2] and s[0, 0]  # cell 5 = (0, 1, 2) unstable
    assert m[0, 0] == pytest.approx(17.0)
    f.write_text("axes:\n  controller.force_integral_gain: [2, 400]\n")
    with pytest.raises(ConfigError, match="force_integral_gain = 400 is outside"):
        load_grid(f)
    with pytest.raises(ConfigError, match="unknown scenario key"):
        apply_settings(Scenario(), {"controller.gain": 1.0})
    assert isinstance(Grid(axes={"a.b": [1]}).cells(), list)
