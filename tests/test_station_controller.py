"""Pure parts of the hybrid force/impedance controller, the probe sensor and the command plan."""

import numpy as np
import pytest

from sonographer.geometry import probe_pose_from_vector, rot_x, rot_z
from sonographer.scenario import ControllerConfig
from sonographer.systems.hybrid_controller import (ControllerState, damping_from_inertia, hybrid_wrench,
                                                   rotation_error)
from sonographer.planning.trajectories import ProbeCommandPlan, make_press_plan
from sonographer.systems.probe_sensor import wrench_about_point


def _axis_rotation(axis, angle):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


@pytest.mark.parametrize("angle", [1e-7, 0.01, 0.5, 2.0, np.pi - 1e-4])
def test_rotation_error_is_axis_times_angle(angle):
    rng = np.random.default_rng(3)
    R = rot_z(0.3) @ rot_x(0.2)
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    R_des = _axis_rotation(axis, angle) @ R
    np.testing.assert_allclose(rotation_error(R_des, R), axis * angle, atol=1e-6)


def test_damping_is_critical_for_diagonal_inertia():
    Lam = np.diag([0.1, 0.2, 0.3, 4.0, 5.0, 6.0])
    K = np.array([20.0, 20.0, 20.0, 1000.0, 1000.0, 1000.0])
    D = damping_from_inertia(Lam, K, 1.0)
    np.testing.assert_allclose(D, np.diag(2 * np.sqrt(np.diag(Lam) * K)), rtol=1e-12)


def test_damping_is_symmetric_positive_definite_for_a_full_inertia():
    rng = np.random.default_rng(0)
    A = rng.normal(size=(6, 6))
    Lam = A @ A.T + 0.5 * np.eye(6)
    D = damping_from_inertia(Lam, np.array([20.0] * 3 + [1000.0] * 3), 0.7)
    np.testing.assert_allclose(D, D.T, atol=1e-10)
    assert np.linalg.eigvalsh(D).min() > 0


def _common():
    D = np.diag([1.0, 1.0, 1.0, 100.0, 100.0, 100.0])
    K = np.array([20.0] * 3 + [1000.0] * 3)
    n = np.array([0.0, 0.0, -1.0])
    return D, K, n, ControllerConfig()


def test_pose_mode_is_spring_damper():
    D, K, n, c = _common()
    e = np.array([0.01, -0.02, 0.03, 0.001, 0.002, -0.003])
    V = np.array([0.1, 0.0, 0.0, 0.0, 0.01, 0.0])
    F = hybrid_wrench(e, V, D, K, n, False, ControllerState(), 0.0, 0.0, c, 0.002)
    np.testing.assert_allclose(F, K * e - D @ V)


def test_force_mode_removes_stiffness_along_probe_axis_and_guards_the_approach():
    D, K, n, c = _common()
    e = np.array([0.0, 0.0, 0.0, 0.001, 0.0, 0.05])  # 50 mm error along z must not pull
    state = ControllerState()
    F = hybrid_wrench(e, np.zeros(6), D, K, n, True, state, 0.0, 5.0, c, 0.002)
    assert not state.contacted
    # guarded approach: force D_nn * v_app along n (= -z), nothing from the 50 mm error
    np.testing.assert_allclose(F[3:], [1.0, 0.0, -100.0 * c.approach_speed_mm_s * 1e-3])


def test_force_reference_is_rate_limited_after_contact():
    D, K, n, c = _common()
    state = ControllerState()
    dt = 0.002
    hybrid_wrench(np.zeros(6), np.zeros(6), D, K, n, True, state, 1.0, 40.0, c, dt)  # contact at 1 N
    assert state.contacted
    refs = []
    for _ in range(100):
        hybrid_wrench(np.zeros(6), np.zeros(6), D, K, n, True, state, 1.0, 40.0, c, dt)
        refs.append(state.force_ref_N)
    np.testing.assert_allclose(np.diff(refs), c.force_rate_limit_n_per_s * dt, rtol=1e-9)
    assert state.integral_Ns > 0  # measured below the reference: the integral grows


def test_wrench_about_point_closed_form():
    f = np.array([[0.0, 0.0, 5.0], [0.0, 1.0, 0.0]])
    p = np.array([[0.1, 0.0, 0.0], [0.0, 0.0, 0.2]])
    tau = np.array([[0.0, 0.0, 0.01], [0.0, 0.0, 0.0]])
    w = wrench_about_point(f, p, tau, np.zeros(3))
    np.testing.assert_allclose(w[3:], [0.0, 1.0, 5.0])
    np.testing.assert_allclose(w[:3], [0.0, -0.5, 0.01] + np.cross([0, 0, 0.2], [0, 1.0, 0]))


def test_press_plan_phases_and_interpolation():
    X = probe_pose_from_vector(0.5, 0.1, 0.06)
    plan = make_press_plan(X, 5.0, 2.0, hover_m=0.03, slide_m=0.04, slide_speed_m_s=0.01)
    assert plan.phases[0] == "approach" and plan.phase(plan.end_time_s) == "done"
    start, end = plan.phase_window("slide")
    assert end - start == pytest.approx(4.0 + 0.4)  # 40 mm at 10 mm/s plus the speed ramps
    mid = plan.pose(0.5 * (start + end))
    np.testing.assert_allclose(mid[:3, 3], X[:3, 3] + 0.02 * X[:3, 0] - 0.002 * X[:3, 2], atol=1e-12)
    assert plan.force(0.5 * (start + end)) == 5.0 and plan.force(0.0) == 0.0
    np.testing.assert_allclose(plan.pose(0.0)[:3, 3], X[:3, 3] - 0.03 * X[:3, 2])


def test_plan_slerps_orientation():
    X0 = probe_pose_from_vector(0.5, 0.0, 0.1)
    X1 = probe_pose_from_vector(0.5, 0.0, 0.1, rz=np.pi / 2)
    plan = ProbeCommandPlan([0.0, 1.0], [X0, X1], [0.0, 0.0], ["approach", "done"])
    np.testing.assert_allclose(plan.pose(0.5)[:3, :3], probe_pose_from_vector(0, 0, 0, rz=np.pi / 4)[:3, :3],
                               atol=1e-12)
    with pytest.raises(ValueError):
        ProbeCommandPlan([0.0, 0.0], [X0, X1], [0.0, 0.0])
    with pytest.raises(ValueError, match="unknown phase"):
        ProbeCommandPlan([0.0, 1.0], [X0, X1], [0.0, 0.0], ["sweep", "done"])
