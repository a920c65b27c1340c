"""The station's safety envelope: limits and the per-step arithmetic of the safety monitor (pure numpy).

The hybrid controller (systems/hybrid_controller.py) calls these functions every control period; they
hold no state of their own.  What they enforce (docs/station.md, "Safety envelope"):

- a reference governor: the pose the controller tracks moves toward the commanded pose at most at the
  Cartesian speed limits (:func:`step_toward_pose`), so a jump in the command cannot become a jump in
  the impedance error;
- force setpoints above the contact-force limit are clamped just above it (:func:`clamp_force_setpoint`),
  so such a command trips the latch at the limit instead of pressing harder;
- speed limiting into the contact (:func:`allowed_speed_into_contact`, :func:`contact_push_cap`): while
  the probe touches the tissue, the speed along the pushing direction is held below a ceiling that falls
  to :data:`LIMIT_SPEED_M_S` as the measured force approaches the limit, which bounds the force rate
  (``dF/dt = k_contact * v``) when the latch trips;
- a slow zone around the phantom (:class:`SlowZone`): within :data:`SLOW_ZONE_M` of the block, the
  probe face approaches it at most at the guarded approach speed (an impact's force spike grows with
  the speed), both in the reference and, by a brake, in the measured motion;
- the iiwa 7's published joint velocity limits (:func:`joint_speed_brake`) and torque limits
  (:data:`IIWA7_TORQUE_LIMITS_NM`, applied with :func:`clamp_torque`).

Units: SI (m, rad, s, N, N m).  Vectors are in the world frame W.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

FORCE_LIMIT_CEILING_N = 25.0
"""The contact-force limit of the latch may be lowered in a scenario, never raised above this, N."""

PEAK_FORCE_BOUND_N = 27.0
"""The envelope's bound on the peak contact-force magnitude of any accepted configuration and command, N."""

RELIEVED_FORCE_N = 2.0
RELIEF_TIME_S = 0.5
"""After a trip the force falls below :data:`RELIEVED_FORCE_N` within :data:`RELIEF_TIME_S`."""

IIWA7_VELOCITY_LIMITS_RAD_S = np.radians([98.0, 98.0, 100.0, 130.0, 140.0, 180.0, 180.0])
"""Published joint velocity limits of the KUKA LBR iiwa 7 R800, joints 1-7, rad/s."""

IIWA7_TORQUE_LIMITS_NM = np.array([176.0, 176.0, 110.0, 110.0, 110.0, 40.0, 40.0])
"""Published joint torque limits of the KUKA LBR iiwa 7 R800, joints 1-7, N m."""

NEAR_LIMIT_FRACTION = 0.6
"""Above this fraction of the force limit the allowed speed into the contact falls linearly."""

LIMIT_SPEED_M_S = 1.0e-3
"""Allowed speed into the contact at the force limit, m/s (with the stiffest accepted phantom, about
23 kN/m, a force rate of about 23 N/s: the force rises ~0.1 N in the two periods before the hold law acts)."""

SETPOINT_MARGIN_N = 1.0
"""A force setpoint above the limit is clamped to limit + this, so that it trips the latch, N."""

JOINT_SPEED_ONSET = 0.9
"""Joint braking starts at this fraction of each velocity limit."""

BRAKE_PERIODS = 4
"""Time constant of every velocity brake, in control periods (a per-period gain of 1/4: stable with the
one period of torque delay)."""


def clamp_force_setpoint(force_desired_N: float, limit_N: float) -> float:
    """The force setpoint the controller uses, N: non-finite or negative -> 0 (pose mode); above the
    limit -> ``limit_N + SETPOINT_MARGIN_N`` (the latch then trips at the limit)."""
    if not math.isfinite(force_desired_N) or force_desired_N <= 0.0:
        return 0.0
    return min(force_desired_N, limit_N + SETPOINT_MARGIN_N)


def axis_angle_rotation(w: np.ndarray) -> np.ndarray:
    """Rotation matrix (3, 3) of the rotation vector ``w`` (axis * angle, rad), Rodrigues' formula."""
    angle = float(np.linalg.norm(w))
    if angle < 1e-12:
        return np.eye(3)
    k = w / angle
    K = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + math.sin(angle) * K + (1.0 - math.cos(angle)) * (K @ K)


def step_toward_pose(p_ref: np.ndarray, R_ref: np.ndarray, p_cmd: np.ndarray, R_cmd: np.ndarray,
                     w_err: np.ndarray, max_step_m: float, max_step_rad: float
                     ) -> tuple[np.ndarray, np.ndarray, bool]:
    """One period of the reference governor.

    Args:
        p_ref, R_ref: the reference pose of the last period (3,), (3, 3) in W.
        p_cmd, R_cmd: the commanded pose (3,), (3, 3) in W.
        w_err: (3,) rotation vector of ``R_cmd R_ref^T`` (in W), rad.
        max_step_m, max_step_rad: largest translation and rotation of the reference in one period.
    Returns:
        ``(p, R, limited)``: the new reference, equal to the command (the same arrays) when it lies
        within one step, else one step toward it; ``limited`` says which.
    """
    limited = False
    d = p_cmd - p_ref
    # norms of 3-vectors on plain floats (np.linalg.norm's call overhead exceeds the arithmetic)
    d0, d1, d2 = d.tolist()
    dist = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
    p = p_cmd
    if dist > max_step_m:
        p = p_ref + d * (max_step_m / dist)
        limited = True
    R = R_cmd
    w0, w1, w2 = np.asarray(w_err, float).tolist()
    angle = math.sqrt(w0 * w0 + w1 * w1 + w2 * w2)
    if angle > max_step_rad:
        R = axis_angle_rotation(w_err * (max_step_rad / angle)) @ R_ref
        limited = True
    return p, R, limited


def allowed_speed_into_contact(force_norm_N: float, limit_N: float, contact_speed_m_s: float) -> float:
    """Largest speed along the pushing direction while in contact, m/s.

    ``contact_speed_m_s`` up to ``NEAR_LIMIT_FRACTION * limit_N``, then falling linearly to
    :data:`LIMIT_SPEED_M_S` at the limit (and staying there above it).
    """
    near = NEAR_LIMIT_FRACTION * limit_N
    top = max(contact_speed_m_s, LIMIT_SPEED_M_S)
    if force_norm_N <= near:
        return top
    s = min(1.0, (force_norm_N - near) / (limit_N - near))
    return top + s * (LIMIT_SPEED_M_S - top)


def contact_push_cap(force_norm_N: float, speed_in_m_s: float, allowed_m_s: float, mass_kg: float,
                     brake_time_s: float) -> float:
    """Largest push of the robot along the pushing direction, N: the contact force it balances plus the
    force that brings the speed into the contact to ``allowed_m_s`` within ``brake_time_s``.

    Args:
        force_norm_N: measured contact-force magnitude, N.
        speed_in_m_s: measured probe speed along the pushing direction (into the tissue), m/s.
        allowed_m_s: :func:`allowed_speed_into_contact`.
        mass_kg: effective mass of the probe along that direction, kg.
        brake_time_s: time constant of the brake, s.
    """
    return force_norm_N + mass_kg * (allowed_m_s - speed_in_m_s) / brake_time_s


def speed_brake_force(v: np.ndarray, max_speed_m_s: float, mass_kg: float, brake_time_s: float) -> np.ndarray:
    """Force (3,) that brings a translational velocity ``v`` (3,) above ``max_speed_m_s`` back to it, N
    (zeros below the limit)."""
    speed = float(np.linalg.norm(v))
    if speed <= max_speed_m_s:
        return np.zeros(3)
    return -(mass_kg * (speed - max_speed_m_s) / (brake_time_s * speed)) * v


def joint_speed_brake(v: np.ndarray, M_diag: np.ndarray, brake_time_s: float,
                      v_max: np.ndarray = IIWA7_VELOCITY_LIMITS_RAD_S) -> np.ndarray | None:
    """Joint torques (7,) that brake every joint faster than ``JOINT_SPEED_ONSET * v_max`` back to that
    speed within ``brake_time_s`` (N m, using the diagonal of the mass matrix with rotor inertia);
    None when no joint is that fast."""
    onset = JOINT_SPEED_ONSET * v_max
    excess = np.abs(v) - onset
    if excess.max() <= 0.0:
        return None
    return -np.sign(v) * np.maximum(excess, 0.0) * M_diag / brake_time_s


def clamp_torque(tau: np.ndarray, tau_max: np.ndarray) -> np.ndarray:
    """``tau`` clamped to ``[-tau_max, tau_max]`` per joint, N m."""
    return np.minimum(np.maximum(tau, -tau_max), tau_max)


SLOW_ZONE_M = 0.010
"""Within this distance outside the phantom, the probe face may approach it at most at the guarded approach
speed (``controller.approach_speed_mm_s``), m: an impact at the 50 mm/s Cartesian limit gave 53 N on the
gel; 10 mm/s stays below 25 N on the stiffest accepted phantom.  It is smaller than the command plans'
own slow zones (12-13 mm), which they cover at the approach speed."""


@dataclass(frozen=True)
class SlowZone:
    """The phantom block, around which the approach speed is limited.

    Attributes:
        X_PhW: (4, 4) pose of the world in the phantom frame Ph (centre of the top surface).
        half_extents_m: (3,) half length, width and height of the block; it spans z in [-height, 0] in Ph.
        points_I: (K, 3) points of the probe face in the imaging frame I (its corners and centre), m.
        zone_m: the zone's width outside the block, m.
        speed_m_s: the largest speed of any face point toward the block inside the zone, m/s.
    """

    X_PhW: np.ndarray
    half_extents_m: np.ndarray
    points_I: np.ndarray
    zone_m: float = SLOW_ZONE_M
    speed_m_s: float = 0.006

    def __post_init__(self) -> None:
        # plain-float copies of the arrays: the query below runs every control period on a handful of
        # points, where numpy's per-call overhead would exceed the arithmetic (derived constants only)
        X = np.asarray(self.X_PhW, float)
        object.__setattr__(self, "_R_PhW", tuple(tuple(row) for row in X[:3, :3].tolist()))
        object.__setattr__(self, "_p_PhW", tuple(X[:3, 3].tolist()))
        object.__setattr__(self, "_half", tuple(np.asarray(self.half_extents_m, float).tolist()))
        object.__setattr__(self, "_points_I", tuple(tuple(p) for p in np.asarray(self.points_I, float).tolist()))

    def nearest(self, p_WI: np.ndarray, R_WI: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
        """The face point nearest the block: ``(distance m (0 inside), unit direction toward the block in
        W (3,), its offset from Io in W (3,))``.

        Args:
            p_WI: (3,) position of Io in W, m; R_WI: (3, 3) orientation of I in W.
        Of face points at equal distance, the first in ``points_I`` is taken.
        """
        (R00, R01, R02), (R10, R11, R12), (R20, R21, R22) = self._R_PhW
        t0, t1, t2 = self._p_PhW
        hx, hy, hz = self._half
        p0, p1, p2 = p_WI.tolist()
        (W00, W01, W02), (W10, W11, W12), (W20, W21, W22) = R_WI.tolist()
        best = None
        for a, b, c in self._points_I:
            # offset of the face point from Io in W, then the point in Ph relative to the block's centre
            o0 = a * W00 + b * W01 + c * W02
            o1 = a * W10 + b * W11 + c * W12
            o2 = a * W20 + b * W21 + c * W22
            s0, s1, s2 = p0 + o0, p1 + o1, p2 + o2
            q0 = s0 * R00 + s1 * R01 + s2 * R02 + t0
            q1 = s0 * R10 + s1 * R11 + s2 * R12 + t1
            q2 = s0 * R20 + s1 * R21 + s2 * R22 + t2 + hz
            e0, e1, e2 = abs(q0) - hx, abs(q1) - hy, abs(q2) - hz
            u0, u1, u2 = max(e0, 0.0), max(e1, 0.0), max(e2, 0.0)
            distance = math.sqrt(u0 * u0 + u1 * u1 + u2 * u2)
            if best is None or distance < best[0]:
                best = (distance, (q0, q1, q2), (e0, e1, e2), (u0, u1, u2), (o0, o1, o2))
        distance, q, excess, outside, offset = best
        if distance > 0.0:
            toward_Ph = [-math.copysign(outside[i] / distance, q[i]) if outside[i] > 0.0 else 0.0
                         for i in range(3)]
        else:  # inside: deeper through the nearest face
            axis = max(range(3), key=excess.__getitem__)
            toward_Ph = [0.0, 0.0, 0.0]
            toward_Ph[axis] = 1.0 if q[axis] < 0.0 else -1.0
        d0, d1, d2 = toward_Ph
        toward_W = np.array([R00 * d0 + R10 * d1 + R20 * d2, R01 * d0 + R11 * d1 + R21 * d2,
                             R02 * d0 + R12 * d1 + R22 * d2])
        return distance, toward_W, np.array(offset)
