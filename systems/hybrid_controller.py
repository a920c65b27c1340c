"""Hybrid force/impedance controller of the iiwa holding the probe, with a latching 25 N safety stop.

The control law (all vectors in W, spatial vectors ordered [rotation; translation], about the probe's
imaging-frame origin Io):

- Operational-space inertia ``Lambda = (J M^-1 J^T)^-1`` of frame I, with ``M`` the joint-space mass
  matrix *including the reflected rotor inertia* (``drake:rotor_inertia * gear_ratio^2``).  ``M^-1``,
  ``Lambda`` and the damping ``D`` are refreshed every ``inertia_refresh_steps`` periods (default 5,
  10 ms: they change slowly at probe speeds) and held in discrete state in between; ``J`` is fresh
  every period.
- Cartesian impedance ``F_imp = K_sel e - D V`` with ``K = diag(K_r I3, K_t I3)`` (paper: 20 N m/rad,
  1000 N/m), ``e = [log(R_des R^T); p_des - p]`` and damping ``D = zeta (Lambda^1/2 K^1/2 + K^1/2
  Lambda^1/2)`` (critical for ``zeta = 1`` in each decoupled direction).
- Force mode (desired force > 0): the translational stiffness along the desired probe axis ``n = z_I``
  is removed (``K_sel``) and replaced by a force along ``n``: before contact a guarded approach
  ``f = D_nn v_app`` (terminal speed ``v_app``); after the measured force first exceeds the contact
  threshold, ``f = F_ref + k_i * integral(F_ref - F_meas)``, where ``F_ref`` moves toward the desired
  force at most at ``force_rate_limit`` N/s.  Pose mode (desired force 0): full impedance.
- ``tau = J^T F + C(q, v) v - tau_g(q) + N^T (K_n (q_0 - q) - D_n v) + tau_limits``, where ``N^T`` is the
  dynamically consistent nullspace projector, ``tau_limits`` pushes away from joint limits, and every
  joint torque is clamped to its effort limit.
- Safety: a measured force magnitude above ``safety_force_limit_n`` (25 N) latches the stop.  From then
  on the arm only compensates gravity and bias and is damped in joint space (``-c M v``): the tissue
  pushes the probe out (relieving the force) and the arm comes to rest.  The latch is discrete state; it
  is cleared only by a fresh Context or by :meth:`HybridForceImpedanceController.ResetSafetyStop`, which
  must be called explicitly (the station never calls it).

The arithmetic is in :func:`hybrid_wrench` and :func:`damping_from_inertia` (pure numpy, testable alone);
the LeafSystem evaluates the dynamics on its own *control plant* (arm + probe only, never the simulation
plant) once per period in a discrete update and holds the torque (one period of delay, as on hardware).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.framework import BasicVector, LeafSystem

from sonographer.scenario import ControllerConfig

# Discrete-state layout of the "status" group.
STATUS_CONTACTED, STATUS_FORCE_REF, STATUS_INTEGRAL, STATUS_TRIP_TIME, STATUS_TRIP_FORCE = range(5)
STATUS_SIZE = 5


def rotation_error(R_des: np.ndarray, R: np.ndarray) -> np.ndarray:
    """Rotation vector (axis * angle, rad, in W) of ``R_des R^T``: the rotation that takes R to R_des."""
    R_err = R_des @ R.T
    cos_angle = min(1.0, max(-1.0, 0.5 * (R_err[0, 0] + R_err[1, 1] + R_err[2, 2] - 1.0)))
    angle = math.acos(cos_angle)
    w = np.array([R_err[2, 1] - R_err[1, 2], R_err[0, 2] - R_err[2, 0], R_err[1, 0] - R_err[0, 1]])
    s = math.sin(angle)
    if s > 1e-6:
        return w * (angle / (2.0 * s))
    if angle < 1.0:  # small angle: w = 2 sin(angle) axis
        return 0.5 * w
    # angle near pi: w vanishes, take the axis from Drake's robust conversion
    angle_axis = RotationMatrix(R_err).ToAngleAxis()
    return angle_axis.axis() * angle_axis.angle()


def _sym_sqrt(A: np.ndarray) -> np.ndarray:
    w, U = np.linalg.eigh(A)
    return (U * np.sqrt(np.maximum(w, 0.0))) @ U.T


def damping_from_inertia(Lambda: np.ndarray, K_diag: np.ndarray, zeta: float) -> np.ndarray:
    """Cartesian damping ``D = zeta (Lambda^1/2 K^1/2 + K^1/2 Lambda^1/2)`` (6 x 6, symmetric).

    Args:
        Lambda: (6, 6) operational-space inertia, [kg m^2 | kg] blocks.
        K_diag: (6,) diagonal stiffness [K_r x3 (N m/rad), K_t x3 (N/m)].
        zeta: damping ratio (1 = critical).
    For a diagonal Lambda this is ``2 zeta sqrt(Lambda_ii K_ii)``, i.e. critical damping per axis.
    """
    return damping_from_inertia_sqrt(_sym_sqrt(Lambda), np.sqrt(K_diag), zeta)


def damping_from_inertia_sqrt(Lambda_sqrt: np.ndarray, K_sqrt: np.ndarray, zeta: float) -> np.ndarray:
    """:func:`damping_from_inertia` from ``Lambda^1/2`` (6, 6) and ``K^1/2`` (6,) directly."""
    return zeta * (Lambda_sqrt * K_sqrt[None, :] + K_sqrt[:, None] * Lambda_sqrt)


@dataclass
class ControllerState:
    """The controller's discrete memory (see module docstring)."""

    contacted: bool = False
    force_ref_N: float = 0.0
    integral_Ns: float = 0.0
    stopped: bool = False
    trip_time_s: float = -1.0
    trip_force_N: float = 0.0


def hybrid_wrench(e: np.ndarray, V: np.ndarray, D: np.ndarray, K_diag: np.ndarray, n: np.ndarray,
                  force_mode: bool, state: ControllerState, force_measured_N: float, force_desired_N: float,
                  config: ControllerConfig, dt: float) -> np.ndarray:
    """Task-space wrench ``F_W`` (6,) [torque N m; force N] the robot applies at Io, and advances ``state``.

    Args:
        e: (6,) pose error [rotation vector, rad; p_des - p, m] in W.
        V: (6,) spatial velocity error of I in W [w; v], measured minus desired.
        D: (6, 6) damping; K_diag: (6,) stiffness diagonal [K_r x3; K_t x3].
        n: (3,) unit probe axis z_I (desired) in W: the force-controlled direction.
        force_mode: regulate the force along ``n`` (True) or hold the full pose (False).
        state: controller memory, updated in place (contact flag, force reference, integral).
        force_measured_N: measured contact force along ``n`` (positive when pressing), N.
        force_desired_N: desired contact force, N.
        config: gains; dt: period, s.
    """
    F = -D @ V
    F[:3] += K_diag[:3] * e[:3]
    if not force_mode:
        state.contacted = False
        state.integral_Ns = 0.0
        state.force_ref_N = max(force_measured_N, 0.0)
        F[3:] += K_diag[3] * e[3:]
        return F
    # translational stiffness only orthogonal to n
    e_t = e[3:] - n * float(n @ e[3:])
    F[3:] += K_diag[3] * e_t
    if not state.contacted and force_measured_N >= min(config.contact_threshold_n, force_desired_N):
        state.contacted = True
        state.force_ref_N = force_measured_N
    if state.contacted:
        step = config.force_rate_limit_n_per_s * dt
        state.force_ref_N += min(step, max(-step, force_desired_N - state.force_ref_N))
        state.integral_Ns += (state.force_ref_N - force_measured_N) * dt
        limit = 0.5 * config.safety_force_limit_n / max(config.force_integral_gain, 1e-9)
        state.integral_Ns = min(limit, max(-limit, state.integral_Ns))
        f_n = state.force_ref_N + config.force_integral_gain * state.integral_Ns
    else:
        D_nn = float(n @ D[3:, 3:] @ n)
        f_n = D_nn * config.approach_speed_mm_s * 1e-3
    F[3:] += n * f_n
    return F


class HybridForceImpedanceController(LeafSystem):
    """Hybrid force/impedance controller with a latching safety stop (see module docstring).

    .. code-block:: yaml

        name: HybridForceImpedanceController
        input_ports:
        - iiwa_state
        - X_WI_desired
        - contact_force_desired
        - wrench_measured
        output_ports:
        - iiwa_torque
        - safety_stopped
        - controller_status

    Ports:
        iiwa_state: (14,) [q; v] of the arm, rad and rad/s.
        X_WI_desired: abstract RigidTransform, desired pose of the imaging frame I in W.
        contact_force_desired: (1,) desired contact force along z_I, N; 0 selects pose mode.
        wrench_measured: (6,) [torque; force] exerted on the probe by the environment, about Io, in W.
        iiwa_torque: (7,) commanded joint torques, N m (held between updates).
        safety_stopped: (1,) 1 once the safety stop has latched, else 0.
        controller_status: (5,) [contacted, force_ref_N, integral_Ns, trip_time_s (-1: none),
            trip_force_N].

    Discrete state groups (in order): torque (7), stopped (1), status (5), nullspace posture q_0 (7),
    previous desired pose (12), held inertia quantities (122).
    """

    def __init__(self, control_plant, probe_frame_name: str = "probe_imaging",
                 config: ControllerConfig | None = None, period_s: float = 0.002,
                 q_nominal: np.ndarray | None = None):
        super().__init__()
        self._config = config or ControllerConfig()
        self._period = float(period_s)
        self._plant = control_plant
        self._plant_context = control_plant.CreateDefaultContext()
        self._frame_I = control_plant.GetFrameByName(probe_frame_name)
        self._world = control_plant.world_frame()
        n = control_plant.num_positions()
        if n != 7 or control_plant.num_velocities() != 7:
            raise ValueError("the control plant must have exactly the 7 arm joints as its state")
        self._nq = n
        self._q_lower = control_plant.GetPositionLowerLimits()
        self._q_upper = control_plant.GetPositionUpperLimits()
        self._tau_max = np.array([control_plant.get_joint_actuator(i).effort_limit()
                                  for i in control_plant.GetJointActuatorIndices()])
        c = self._config
        self._K_diag = np.array([c.rotational_stiffness] * 3 + [c.translational_stiffness] * 3)
        self._K_sqrt = np.sqrt(self._K_diag)
        self._margin = np.radians(c.joint_limit_margin_deg)
        self._q_low_inner = self._q_lower + self._margin
        self._q_high_inner = self._q_upper - self._margin
        self._zeros = np.zeros(n)
        self._eye6_eps = 1e-8 * np.eye(6)
        self._q_nominal = None if q_nominal is None else np.asarray(q_nominal, float).copy()

        self.DeclareVectorInputPort("iiwa_state", 2 * n)
        self.DeclareAbstractInputPort("X_WI_desired", AbstractValue.Make(RigidTransform()))
        self.DeclareVectorInputPort("contact_force_desired", 1)
        self.DeclareVectorInputPort("wrench_measured", 6)
        self._tau_index = self.DeclareDiscreteState(n)
        self._stop_index = self.DeclareDiscreteState(1)
        status0 = np.zeros(STATUS_SIZE)
        status0[STATUS_TRIP_TIME] = -1.0
        self._status_index = self.DeclareDiscreteState(BasicVector(status0))
        self._qnom_index = self.DeclareDiscreteState(n)
        # previous desired pose [p (3); R column-major (9)], to feed forward the desired velocity
        self._prev_index = self.DeclareDiscreteState(12)
        # held operational-space quantities [age (steps), M^-1 (49), Lambda (36), D (36)], refreshed
        # every `inertia_refresh_steps` periods (age 0: refresh now)
        self._inertia_index = self.DeclareDiscreteState(122)
        self.DeclareStateOutputPort("iiwa_torque", self._tau_index)
        self.DeclareStateOutputPort("safety_stopped", self._stop_index)
        self.DeclareStateOutputPort("controller_status", self._status_index)
        self.DeclareInitializationDiscreteUpdateEvent(self._initialize)
        self.DeclarePeriodicDiscreteUpdateEvent(self._period, 0.0, self._update)

    @property
    def config(self) -> ControllerConfig:
        """The controller gains."""
        return self._config

    def ResetSafetyStop(self, context) -> None:
        """Explicitly clears a latched safety stop in ``context`` (never called by the station)."""
        state = context.get_mutable_discrete_state()
        state.get_mutable_vector(self._stop_index).SetAtIndex(0, 0.0)
        status = state.get_mutable_vector(self._status_index)
        status.SetAtIndex(STATUS_TRIP_TIME, -1.0)
        status.SetAtIndex(STATUS_CONTACTED, 0.0)

    def _initialize(self, context, discrete_state) -> None:
        x = self.get_input_port(0).Eval(context)
        q0 = x[:self._nq] if self._q_nominal is None else self._q_nominal
        discrete_state.get_mutable_vector(self._qnom_index).SetFromVector(q0)
        X_des = self.get_input_port(1).Eval(context)
        discrete_state.get_mutable_vector(self._prev_index).SetFromVector(
            np.concatenate([X_des.translation(), X_des.rotation().matrix().reshape(-1, order="F")]))
        self._compute(context, discrete_state, q0)

    def _update(self, context, discrete_state) -> None:
        q_nom = context.get_discrete_state(self._qnom_index).value()
        self._compute(context, discrete_state, q_nom)

    def _compute(self, context, discrete_state, q_nom: np.ndarray) -> None:
        c = self._config
        nq = self._nq
        x = self.get_input_port(0).Eval(context)
        q, v = x[:nq], x[nq:]
        wrench = self.get_input_port(3).Eval(context)
        discrete = context.get_discrete_state()
        stopped = discrete.get_vector(self._stop_index).GetAtIndex(0) > 0.5
        status = discrete.get_vector(self._status_index).value()
        mem = ControllerState(contacted=status[STATUS_CONTACTED] > 0.5, force_ref_N=status[STATUS_FORCE_REF],
                              integral_Ns=status[STATUS_INTEGRAL], stopped=stopped,
                              trip_time_s=status[STATUS_TRIP_TIME], trip_force_N=status[STATUS_TRIP_FORCE])

        plant, pc = self._plant, self._plant_context
        plant.SetPositionsAndVelocities(pc, x)
        M = plant.CalcMassMatrix(pc)
        Cv = plant.CalcBiasTerm(pc)
        tau_g = plant.CalcGravityGeneralizedForces(pc)

        force_norm = float(np.linalg.norm(wrench[3:]))
        if not mem.stopped and force_norm > c.safety_force_limit_n:
            mem.stopped = True
            mem.trip_time_s = context.get_time()
            mem.trip_force_N = force_norm

        if mem.stopped:
            tau = Cv - tau_g - c.hold_damping_per_s * (M @ v)
            mem.contacted = False
            mem.integral_Ns = 0.0
        else:
            X_WI = plant.CalcRelativeTransform(pc, self._world, self._frame_I)
            J = plant.CalcJacobianSpatialVelocity(pc, JacobianWrtVariable.kV, self._frame_I, np.zeros(3),
                                                  self._world, self._world)
            X_des = self.get_input_port(1).Eval(context)
            f_des = float(self.get_input_port(2).Eval(context)[0])
            R = X_WI.rotation().matrix()
            R_des = X_des.rotation().matrix()
            e = np.empty(6)
            e[:3] = rotation_error(R_des, R)
            e[3:] = X_des.translation() - X_WI.translation()
            prev = discrete.get_vector(self._prev_index).value()
            V_des = np.empty(6)
            V_des[:3] = rotation_error(R_des, prev[3:].reshape(3, 3, order="F")) / self._period
            V_des[3:] = (X_des.translation() - prev[:3]) / self._period
            V = J @ v - V_des
            inertia = discrete.get_vector(self._inertia_index).value()
            age = int(inertia[0])
            if age <= 0 or age >= c.inertia_refresh_steps:
                Minv = np.linalg.inv(M)
                # one eigendecomposition of Lambda^-1 gives both Lambda and Lambda^1/2
                w, U = np.linalg.eigh(J @ Minv @ J.T + self._eye6_eps)
                Lambda = (U / w) @ U.T
                D = damping_from_inertia_sqrt((U / np.sqrt(w)) @ U.T, self._K_sqrt, c.damping_ratio)
                age = 0
            else:
                Minv = inertia[1:50].reshape(7, 7)
                Lambda = inertia[50:86].reshape(6, 6)
                D = inertia[86:122].reshape(6, 6)
            Minv_JT = Minv @ J.T
            n = R_des[:, 2]
            f_meas = -float(n @ wrench[3:])
            F = hybrid_wrench(e, V, D, self._K_diag, n, f_des > 0.0, mem, f_meas, f_des, c, self._period)
            # dynamically consistent nullspace projector N^T = I - J^T (Lambda J M^-1)
            Jbar_T = Lambda @ Minv_JT.T
            tau_posture = c.nullspace_stiffness * (q_nom - q) - c.nullspace_damping * v
            tau_null = tau_posture - J.T @ (Jbar_T @ tau_posture)
            tau = J.T @ F + tau_null + Cv - tau_g + self._limit_torque(q, v)
        tau = np.minimum(np.maximum(tau, -self._tau_max), self._tau_max)

        if not mem.stopped:
            if age == 0:
                inertia_new = np.empty(122)
                inertia_new[1:50], inertia_new[50:86], inertia_new[86:122] = Minv.ravel(), Lambda.ravel(), D.ravel()
            else:
                inertia_new = inertia.copy()
            inertia_new[0] = age + 1
            discrete_state.get_mutable_vector(self._inertia_index).SetFromVector(inertia_new)
        else:
            # keep tracking the desired pose while stopped, so that the velocity feedforward after an
            # explicit ResetSafetyStop is not a finite difference over the whole stop
            X_des = self.get_input_port(1).Eval(context)
            R_des = X_des.rotation().matrix()
        prev_out = discrete_state.get_mutable_vector(self._prev_index)
        prev_out.SetFromVector(np.concatenate([X_des.translation(), R_des.reshape(-1, order="F")]))
        discrete_state.get_mutable_vector(self._tau_index).SetFromVector(tau)
        discrete_state.get_mutable_vector(self._stop_index).SetAtIndex(0, 1.0 if mem.stopped else 0.0)
        discrete_state.get_mutable_vector(self._status_index).SetFromVector(
            [1.0 if mem.contacted else 0.0, mem.force_ref_N, mem.integral_Ns, mem.trip_time_s, mem.trip_force_N])

    def _limit_torque(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Repulsion (and damping) inside ``joint_limit_margin_deg`` of each position limit."""
        c = self._config
        low = self._q_low_inner - q
        high = q - self._q_high_inner
        if low.max() <= 0.0 and high.max() <= 0.0:
            return self._zeros
        tau = c.joint_limit_stiffness * (np.maximum(low, 0.0) - np.maximum(high, 0.0))
        near = (low > 0) | (high > 0)
        tau[near] -= 2.0 * np.sqrt(c.joint_limit_stiffness) * v[near]
        return tau
