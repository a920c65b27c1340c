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
- Safety monitor, every period (arithmetic in :mod:`sonographer.safety`): the tracked reference pose moves
  toward the commanded pose at most at ``max_speed_mm_s`` / ``max_angular_speed_deg_s`` (a jump in the
  command becomes a bounded-speed move, and the velocity feedforward is the reference's); a force
  setpoint above the limit is clamped to 1 N above it; while in contact the robot's push along the
  pushing direction is capped so that the speed into the tissue stays below ``contact_speed_limit_mm_s``,
  falling to 1 mm/s as the force nears the limit (this bounds the force rate when the latch trips); a
  probe faster than 2 x ``max_speed_mm_s`` and joints faster than 0.9 x the iiwa 7's published
  velocity limits are braked; torques are clamped to the published torque limits.
- Safety: a measured force magnitude above ``safety_force_limit_n`` (25 N) latches the stop.  From then
  on the arm only compensates gravity and bias and is damped in joint space (``-c M v``): the tissue
  pushes the probe out (relieving the force) and the arm comes to rest.  The latch is discrete state; it
  is cleared only by a fresh Context or by :meth:`HybridForceImpedanceController.ResetSafetyStop`, which
  must be called explicitly (the station never calls it); it restarts the reference at the measured pose.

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

from sonographer.safety import (BRAKE_PERIODS, IIWA7_TORQUE_LIMITS_NM, IIWA7_VELOCITY_LIMITS_RAD_S, SlowZone,
                                allowed_speed_into_contact, clamp_force_setpoint, clamp_torque,
                                contact_push_cap, joint_speed_brake, speed_brake_force, step_toward_pose)
from sonographer.scenario import ControllerConfig

# Discrete-state layout of the "status" group.
STATUS_CONTACTED, STATUS_FORCE_REF, STATUS_INTEGRAL, STATUS_TRIP_TIME, STATUS_TRIP_FORCE = range(5)
STATUS_SIZE = 5
# Discrete-state layout of the "monitor" group: how many periods each limiter of the safety monitor acted.
(MONITOR_GOVERNOR, MONITOR_ZONE_REFERENCE, MONITOR_CONTACT_CAP, MONITOR_ZONE_BRAKE, MONITOR_SPEED_BRAKE,
 MONITOR_JOINT_BRAKE) = range(6)
MONITOR_SIZE = 6
MONITOR_NAMES = ("reference_governor", "slow_zone_reference", "contact_push_cap", "slow_zone_brake",
                 "probe_speed_brake", "joint_speed_brake")
ZONE_BRAKE_MARGIN_M_S = 0.002
"""The measured approach toward the phantom is braked above the slow zone's speed plus this, m/s (the
default press arrives at 7.0 mm/s for its 6 mm/s command: tracking overshoot is left alone)."""
MEASURED_SPEED_FACTOR = 2.0
"""The measured probe speed is braked above this multiple of ``max_speed_mm_s`` (the reference moves at
most at ``max_speed_mm_s``; the factor leaves room for tracking and for the first period's transient)."""


def rotation_error(R_des: np.ndarray, R: np.ndarray) -> np.ndarray:
    """Rotation vector (axis * angle, rad, in W) of ``R_des R^T``: the rotation that takes R to R_des."""
    R_err = R_des @ R.T
    # element arithmetic on plain floats (indexing a numpy array element by element costs more)
    (e00, e01, e02), (e10, e11, e12), (e20, e21, e22) = R_err.tolist()
    cos_angle = min(1.0, max(-1.0, 0.5 * (e00 + e11 + e22 - 1.0)))
    angle = math.acos(cos_angle)
    w0, w1, w2 = e21 - e12, e02 - e20, e10 - e01
    s = math.sin(angle)
    if s > 1e-6:
        f = angle / (2.0 * s)
        return np.array([w0 * f, w1 * f, w2 * f])
    if angle < 1.0:  # small angle: w = 2 sin(angle) axis
        return np.array([0.5 * w0, 0.5 * w1, 0.5 * w2])
    # angle near pi: w vanishes, take the axis from Drake's robust conversion
    angle_axis = RotationMatrix(R_err).ToAngleAxis()
    return angle_axis.axis() * angle_axis.angle()


def _cross3(a0: float, a1: float, a2: float, b0: float, b1: float, b2: float) -> tuple[float, float, float]:
    """Cross product ``a x b`` of two 3-vectors given as floats (np.cross has a large per-call overhead)."""
    return a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0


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
        - safety_monitor

    Ports:
        iiwa_state: (14,) [q; v] of the arm, rad and rad/s.
        X_WI_desired: abstract RigidTransform, desired pose of the imaging frame I in W.
        contact_force_desired: (1,) desired contact force along z_I, N; 0 selects pose mode.
        wrench_measured: (6,) [torque; force] exerted on the probe by the environment, about Io, in W.
        iiwa_torque: (7,) commanded joint torques, N m (held between updates).
        safety_stopped: (1,) 1 once the safety stop has latched, else 0.
        controller_status: (5,) [contacted, force_ref_N, integral_Ns, trip_time_s (-1: none),
            trip_force_N].
        safety_monitor: (6,) how many periods each limiter acted so far (:data:`MONITOR_NAMES`):
            [reference governor, slow zone on the reference, contact push cap, slow zone brake, probe
            speed brake, joint speed brake].

    Discrete state groups (in order): torque (7), stopped (1), status (5), nullspace posture q_0 (7),
    reference pose of the last period (12; while stopped, the commanded pose), held inertia quantities
    (122), monitor counts (6).

    ``slow_zone``: the phantom block (:class:`~sonographer.safety.SlowZone`) near which the approach
    speed is limited; None: no zone (a controller without a scene).
    """

    def __init__(self, control_plant, probe_frame_name: str = "probe_imaging",
                 config: ControllerConfig | None = None, period_s: float = 0.002,
                 q_nominal: np.ndarray | None = None, slow_zone: SlowZone | None = None):
        super().__init__()
        self._zone = slow_zone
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
        effort = np.array([control_plant.get_joint_actuator(i).effort_limit()
                           for i in control_plant.GetJointActuatorIndices()])
        # the published limits bound the command even if a model file carried larger ones
        self._tau_max = np.minimum(effort, IIWA7_TORQUE_LIMITS_NM)
        self._v_max = np.minimum(control_plant.GetVelocityUpperLimits(), IIWA7_VELOCITY_LIMITS_RAD_S)
        c = self._config
        self._max_step_m = c.max_speed_mm_s * 1e-3 * self._period
        self._max_step_rad = math.radians(c.max_angular_speed_deg_s) * self._period
        self._max_speed = c.max_speed_mm_s * 1e-3
        self._contact_speed = c.contact_speed_limit_mm_s * 1e-3
        self._brake_time = BRAKE_PERIODS * self._period
        self._K_diag = np.array([c.rotational_stiffness] * 3 + [c.translational_stiffness] * 3)
        self._K_sqrt = np.sqrt(self._K_diag)
        self._margin = np.radians(c.joint_limit_margin_deg)
        self._q_low_inner = self._q_lower + self._margin
        self._q_high_inner = self._q_upper - self._margin
        self._zeros = np.zeros(n)
        self._zero3 = np.zeros(3)
        self._eye6_eps = 1e-8 * np.eye(6)
        self._q_nominal = None if q_nominal is None else np.asarray(q_nominal, float).copy()

        self._state_port = self.DeclareVectorInputPort("iiwa_state", 2 * n)
        self._pose_port = self.DeclareAbstractInputPort("X_WI_desired", AbstractValue.Make(RigidTransform()))
        self._force_port = self.DeclareVectorInputPort("contact_force_desired", 1)
        self._wrench_port = self.DeclareVectorInputPort("wrench_measured", 6)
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
        self._monitor_index = self.DeclareDiscreteState(MONITOR_SIZE)
        self.DeclareStateOutputPort("iiwa_torque", self._tau_index)
        self.DeclareStateOutputPort("safety_stopped", self._stop_index)
        self.DeclareStateOutputPort("controller_status", self._status_index)
        self.DeclareStateOutputPort("safety_monitor", self._monitor_index)
        self.DeclareInitializationDiscreteUpdateEvent(self._initialize)
        self.DeclarePeriodicDiscreteUpdateEvent(self._period, 0.0, self._update)

    @property
    def config(self) -> ControllerConfig:
        """The controller gains."""
        return self._config

    def ResetSafetyStop(self, context) -> None:
        """Explicitly clears a latched safety stop in ``context`` (never called by the station).

        The reference pose restarts at the measured probe pose and moves toward the command at the
        governor's speed, so a command far from where the arm came to rest is not a step."""
        state = context.get_mutable_discrete_state()
        state.get_mutable_vector(self._stop_index).SetAtIndex(0, 0.0)
        status = state.get_mutable_vector(self._status_index)
        status.SetAtIndex(STATUS_TRIP_TIME, -1.0)
        status.SetAtIndex(STATUS_CONTACTED, 0.0)
        status.SetAtIndex(STATUS_INTEGRAL, 0.0)
        X = self._measured_pose(self.get_input_port(0).Eval(context))
        state.get_mutable_vector(self._prev_index).SetFromVector(
            np.concatenate([X.translation(), X.rotation().matrix().reshape(-1, order="F")]))

    def _measured_pose(self, x: np.ndarray) -> RigidTransform:
        self._plant.SetPositionsAndVelocities(self._plant_context, x)
        return self._plant.CalcRelativeTransform(self._plant_context, self._world, self._frame_I)

    def _initialize(self, context, discrete_state) -> None:
        x = self.get_input_port(0).Eval(context)
        q0 = x[:self._nq] if self._q_nominal is None else self._q_nominal
        discrete_state.get_mutable_vector(self._qnom_index).SetFromVector(q0)
        # the reference starts at the command if that is where the probe is (within one governor step),
        # else at the measured pose (a command far away is then approached at the speed limits)
        X_ref = self.get_input_port(1).Eval(context)
        X_meas = self._measured_pose(x)
        p_cmd, R_cmd = X_ref.translation(), X_ref.rotation().matrix()
        if not (np.all(np.isfinite(p_cmd)) and np.all(np.isfinite(R_cmd))
                and np.linalg.norm(p_cmd - X_meas.translation()) <= self._max_step_m
                and np.linalg.norm(rotation_error(R_cmd, X_meas.rotation().matrix())) <= self._max_step_rad):
            X_ref = X_meas
        discrete_state.get_mutable_vector(self._prev_index).SetFromVector(
            np.concatenate([X_ref.translation(), X_ref.rotation().matrix().reshape(-1, order="F")]))
        self._compute(context, discrete_state, q0, initializing=True)

    def _update(self, context, discrete_state) -> None:
        q_nom = context.get_discrete_state(self._qnom_index).value()
        self._compute(context, discrete_state, q_nom)

    def _compute(self, context, discrete_state, q_nom: np.ndarray, initializing: bool = False) -> None:
        c = self._config
        nq = self._nq
        x = self._state_port.Eval(context)
        q, v = x[:nq], x[nq:]
        wrench = self._wrench_port.Eval(context)
        discrete = context.get_discrete_state()
        stopped = discrete.get_vector(self._stop_index).GetAtIndex(0) > 0.5
        status = discrete.get_vector(self._status_index).value()
        mem = ControllerState(contacted=status[STATUS_CONTACTED] > 0.5, force_ref_N=status[STATUS_FORCE_REF],
                              integral_Ns=status[STATUS_INTEGRAL], stopped=stopped,
                              trip_time_s=status[STATUS_TRIP_TIME], trip_force_N=status[STATUS_TRIP_FORCE])
        # the reference of the last period (the initialization event has just seeded it)
        prev = discrete_state.get_vector(self._prev_index).value().copy()
        monitor = discrete.get_vector(self._monitor_index).value().copy()

        plant, pc = self._plant, self._plant_context
        plant.SetPositionsAndVelocities(pc, x)
        M = plant.CalcMassMatrix(pc)
        Cv = plant.CalcBiasTerm(pc)
        tau_g = plant.CalcGravityGeneralizedForces(pc)

        f_env = wrench[3:]
        fx, fy, fz = f_env.tolist()
        force_norm = math.sqrt(fx * fx + fy * fy + fz * fz)
        if not mem.stopped and force_norm > c.safety_force_limit_n:
            mem.stopped = True
            mem.trip_time_s = context.get_time()
            mem.trip_force_N = force_norm

        # the command; a non-finite one holds the last reference in pose mode
        X_cmd = self._pose_port.Eval(context)
        p_cmd, R_cmd = X_cmd.translation(), X_cmd.rotation().matrix()
        f_cmd = float(self._force_port.Eval(context)[0])
        p_prev, R_prev = prev[:3], prev[3:].reshape(3, 3, order="F")
        if not (np.isfinite(p_cmd).all() and np.isfinite(R_cmd).all()):
            p_cmd, R_cmd, f_cmd = p_prev, R_prev, 0.0

        if mem.stopped:
            tau = Cv - tau_g - c.hold_damping_per_s * (M @ v)
            mem.contacted = False
            mem.integral_Ns = 0.0
            # keep tracking the commanded pose while stopped (ResetSafetyStop restarts the reference at
            # the measured pose)
            p_ref, R_ref = p_cmd, R_cmd
        else:
            X_WI = plant.CalcRelativeTransform(pc, self._world, self._frame_I)
            J = plant.CalcJacobianSpatialVelocity(pc, JacobianWrtVariable.kV, self._frame_I, self._zero3,
                                                  self._world, self._world)
            f_des = clamp_force_setpoint(f_cmd, c.safety_force_limit_n)
            # reference governor: the tracked pose moves toward the command at bounded speeds
            w_step = rotation_error(R_cmd, R_prev)
            p_ref, R_ref, limited = step_toward_pose(p_prev, R_prev, p_cmd, R_cmd, w_step,
                                                     self._max_step_m, self._max_step_rad)
            if limited:
                monitor[MONITOR_GOVERNOR] += 1.0
                w_step = rotation_error(R_ref, R_prev)
            if self._zone is not None:
                p_ref = self._zone_limit_reference(p_ref, R_ref, p_prev, w_step, monitor)
            R, p_WI = X_WI.rotation().matrix(), X_WI.translation()
            e = np.empty(6)
            e[:3] = rotation_error(R_ref, R)
            e[3:] = p_ref - p_WI
            V_des = np.empty(6)
            if initializing:
                # The first period's velocity feedforward is differenced against the state's default (the
                # zero pose), as in the run that tests/data/station_press_regression.json pins: it commands
                # the torque limits for that one period (docs/station.md, "Known limits").
                start = discrete.get_vector(self._prev_index).value()
                V_des[:3] = rotation_error(R_ref, start[3:].reshape(3, 3, order="F")) / self._period
                V_des[3:] = (p_ref - start[:3]) / self._period
            else:
                V_des[:3] = w_step / self._period
                V_des[3:] = (p_ref - p_prev) / self._period
            Jv = J @ v
            V = Jv - V_des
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
            n = R_ref[:, 2]
            f_meas = -float(n @ f_env)
            F = hybrid_wrench(e, V, D, self._K_diag, n, f_des > 0.0, mem, f_meas, f_des, c, self._period)
            self._limit_wrench(F, Jv, f_env, force_norm, J, Minv_JT, monitor, p_WI, R)
            # dynamically consistent nullspace projector N^T = I - J^T (Lambda J M^-1), applied as
            # matrix-vector products: J^T (Lambda ((M^-1 J^T)^T tau))
            tau_posture = c.nullspace_stiffness * (q_nom - q) - c.nullspace_damping * v
            tau_null = tau_posture - J.T @ (Lambda @ (Minv_JT.T @ tau_posture))
            tau = J.T @ F + tau_null + Cv - tau_g + self._limit_torque(q, v)
        brake = joint_speed_brake(v, np.diag(M), self._brake_time, self._v_max)
        if brake is not None:
            tau = tau + brake
            monitor[MONITOR_JOINT_BRAKE] += 1.0
        tau = clamp_torque(tau, self._tau_max)

        if not mem.stopped:
            if age == 0:
                inertia_new = np.empty(122)
                inertia_new[1:50], inertia_new[50:86], inertia_new[86:122] = Minv.ravel(), Lambda.ravel(), D.ravel()
            else:
                inertia_new = inertia.copy()
            inertia_new[0] = age + 1
            discrete_state.get_mutable_vector(self._inertia_index).SetFromVector(inertia_new)
        prev_out = discrete_state.get_mutable_vector(self._prev_index)
        prev_out.SetFromVector(np.concatenate([p_ref, R_ref.reshape(-1, order="F")]))
        discrete_state.get_mutable_vector(self._monitor_index).SetFromVector(monitor)
        discrete_state.get_mutable_vector(self._tau_index).SetFromVector(tau)
        discrete_state.get_mutable_vector(self._stop_index).SetAtIndex(0, 1.0 if mem.stopped else 0.0)
        discrete_state.get_mutable_vector(self._status_index).SetFromVector(
            [1.0 if mem.contacted else 0.0, mem.force_ref_N, mem.integral_Ns, mem.trip_time_s, mem.trip_force_N])

    def _zone_limit_reference(self, p_ref: np.ndarray, R_ref: np.ndarray, p_prev: np.ndarray,
                              w_step: np.ndarray, monitor: np.ndarray) -> np.ndarray:
        """The reference position with its approach toward the phantom limited inside the slow zone."""
        zone = self._zone
        distance, toward, r = zone.nearest(p_ref, R_ref)
        if not 0.0 < distance < zone.zone_m:  # inside the block the contact push cap governs
            return p_ref
        d0, d1, d2 = (p_ref - p_prev).tolist()
        c0, c1, c2 = _cross3(*w_step.tolist(), *r.tolist())
        n0, n1, n2 = toward.tolist()
        approach = (d0 + c0) * n0 + (d1 + c1) * n1 + (d2 + c2) * n2
        allowed = zone.speed_m_s * self._period
        if approach <= allowed * (1.0 + 1e-9):
            return p_ref
        monitor[MONITOR_ZONE_REFERENCE] += 1.0
        return p_ref - (approach - allowed) * toward

    def _mass_along(self, d: np.ndarray, J: np.ndarray, Minv_JT: np.ndarray) -> float:
        """Effective mass of the probe for a force along the unit vector ``d`` (3,) at Io, kg."""
        return 1.0 / float(d @ (J[3:] @ Minv_JT[:, 3:]) @ d)

    def _limit_wrench(self, F: np.ndarray, V_W: np.ndarray, f_env_W: np.ndarray, force_norm: float,
                      J: np.ndarray, Minv_JT: np.ndarray, monitor: np.ndarray, p_WI: np.ndarray,
                      R_WI: np.ndarray) -> None:
        """Safety monitor on the task wrench ``F`` (6,), in place: the slow zone brake, the contact push
        cap and the probe speed brake.

        Args:
            V_W: (6,) measured spatial velocity of I in W [w; v].
            f_env_W: (3,) force of the environment on the probe in W, N; ``force_norm`` its magnitude.
            J, Minv_JT: (6, 7) Jacobian of I and (7, 6) ``M^-1 J^T`` (effective masses).
            monitor: (6,) counts, incremented for each limiter that acts.
            p_WI, R_WI: (3,) position and (3, 3) orientation of I in W (the measured pose).
        """
        c = self._config
        v_W = V_W[3:]
        w0, w1, w2, v0, v1, v2 = V_W.tolist()
        zone = self._zone
        if zone is not None:
            distance, toward, r = zone.nearest(p_WI, R_WI)
            if 0.0 < distance < zone.zone_m:  # the approach; in contact the push cap governs
                c0, c1, c2 = _cross3(w0, w1, w2, *r.tolist())
                n0, n1, n2 = toward.tolist()
                speed_toward = (v0 + c0) * n0 + (v1 + c1) * n1 + (v2 + c2) * n2
                if speed_toward > zone.speed_m_s + ZONE_BRAKE_MARGIN_M_S:
                    push = float(toward @ F[3:])
                    balance = max(0.0, -float(toward @ f_env_W))
                    cap = contact_push_cap(balance, speed_toward, zone.speed_m_s,
                                           self._mass_along(toward, J, Minv_JT), self._brake_time)
                    if push > cap:
                        F[3:] -= (push - cap) * toward
                        monitor[MONITOR_ZONE_BRAKE] += 1.0
        if force_norm > c.contact_threshold_n:
            u = -f_env_W / force_norm  # the direction the robot pushes into the tissue
            speed_in = float(u @ v_W)
            allowed = allowed_speed_into_contact(force_norm, c.safety_force_limit_n, self._contact_speed)
            push = float(u @ F[3:])
            if push > force_norm:  # the cap can act only when the push exceeds the contact force
                mass = self._mass_along(u, J, Minv_JT)
                cap = contact_push_cap(force_norm, speed_in, allowed, mass, self._brake_time)
                if push > cap:
                    F[3:] -= (push - cap) * u
                    monitor[MONITOR_CONTACT_CAP] += 1.0
        limit = MEASURED_SPEED_FACTOR * self._max_speed
        speed = math.sqrt(v0 * v0 + v1 * v1 + v2 * v2)
        if speed > limit:
            F[3:] += speed_brake_force(v_W, limit, self._mass_along(v_W / speed, J, Minv_JT), self._brake_time)
            monitor[MONITOR_SPEED_BRAKE] += 1.0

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
