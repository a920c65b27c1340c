"""Motion planning of the acquisition: the sweep plan, approach plans and smooth moves in contact.

Every function is pure and returns a :class:`~sonographer.planning.trajectories.ProbeCommandPlan`
(or a number or pose).  Poses ``X_WI`` are the probe's imaging frame I in the world W, (4, 4), metres;
z_I points out of the probe face into the tissue.  Speeds in m/s and rad/s, forces in N.
"""

from __future__ import annotations

import math

import numpy as np

from sonographer.geometry import PROBE_THICKNESS_M, PROBE_WIDTH_M
from sonographer.planning.scan_path import ScanPath
from sonographer.planning.trajectories import ProbeCommandPlan


def move_time(X_a: np.ndarray, X_b: np.ndarray, speed_m_s: float, turn_rad_s: float,
               minimum_s: float = 0.05) -> float:
    """Duration of a straight move between two poses at the given linear and angular speeds, s."""
    dp = float(np.linalg.norm(X_b[:3, 3] - X_a[:3, 3]))
    R = X_a[:3, :3].T @ X_b[:3, :3]
    angle = math.acos(max(-1.0, min(1.0, (np.trace(R) - 1.0) / 2.0)))
    return max(minimum_s, dp / speed_m_s, angle / turn_rad_s)


COMFORT_RZ_DEG = 45.0
"""R_z (deg) at which the default probe mount (135 deg on the flange) puts joint 7 near 0: the IK of a
downward probe over the default phantom gives q7 = 37 - 0.83 rz (deg) for rz in [-100, 160] deg."""


def mirror_to_band(vector: np.ndarray, center_rz: float = math.radians(COMFORT_RZ_DEG)) -> np.ndarray:
    """The pose vector of the same imaging plane with ``rz`` within +-90 deg of ``center_rz``.

    ``(x, y, z, rx, ry, rz)`` and ``(x, y, z, -rx, -ry, rz + pi)`` are the probe turned by 180 deg about
    its beam axis: the same plane, the image mirrored.  Picking the one nearer the arm's comfortable
    orientation keeps joint 7 away from its limits and avoids half-turns between phases.
    """
    v = np.array(vector, dtype=float)
    d = (v[5] - center_rz + math.pi) % (2 * math.pi) - math.pi
    if abs(d) > math.pi / 2:
        v[5] = v[5] + math.pi if d < 0 else v[5] - math.pi
        v[3], v[4] = -v[3], -v[4]
    v[5] = (v[5] + math.pi) % (2 * math.pi) - math.pi
    return v


def face_standoff(X_WI: np.ndarray, clearance_m: float) -> float:
    """Distance to back off along -z_I from ``X_WI`` (face centre on the surface) so that the lowest corner
    of the probe face (``PROBE_WIDTH_M`` x ``PROBE_THICKNESS_M``) is ``clearance_m`` above the surface's
    height at the centre: a tilted probe otherwise meets the tissue with an edge first, inside the
    pose-mode part of the descent."""
    R = np.asarray(X_WI, float)[:3, :3]
    corners = np.array([[sx * PROBE_WIDTH_M / 2, sy * PROBE_THICKNESS_M / 2, 0.0]
                        for sx in (-1, 1) for sy in (-1, 1)])
    lowest = float(np.min((corners @ R.T)[:, 2]))
    rise_per_m = max(1e-3, -float(R[2, 2]))  # height gained per metre along -z_I
    return (clearance_m - lowest) / rise_per_m


def along_axis(X: np.ndarray, distance_m: float) -> np.ndarray:
    """``X`` moved by ``distance_m`` along its own z_I (positive: into the tissue)."""
    out = X.copy()
    out[:3, 3] = X[:3, 3] + distance_m * X[:3, 2]
    return out


def smooth_move_plan(X_from: np.ndarray, X_to: np.ndarray, t0: float, force_N: float, speed_m_s: float,
                     turn_rad_s: float, knots: int = 8) -> ProbeCommandPlan:
    """A move in contact from ``X_from`` to ``X_to`` starting at ``t0`` with a smooth-step speed profile
    (``s = 3 tau^2 - 2 tau^3``, sampled at ``knots`` segments): the desired velocity, which the controller
    feeds forward, rises from and returns to zero instead of jumping.  Peak speeds are ``speed_m_s`` and
    ``turn_rad_s`` (the mean is two thirds of them)."""
    duration = 1.5 * move_time(X_from, X_to, speed_m_s, turn_rad_s)
    straight = ProbeCommandPlan(np.array([0.0, 1.0]), np.array([X_from, X_to]), np.array([force_N, force_N]),
                                ["press", "press"])
    tau = np.linspace(0.0, 1.0, knots + 1)
    progress = 3 * tau ** 2 - 2 * tau ** 3
    poses = np.array([straight.pose(float(p)) for p in progress])
    return ProbeCommandPlan(t0 + duration * tau, poses, np.full(len(tau), force_N), ["press"] * len(tau))


def make_sweep_plan(path_W: ScanPath, X_WI_start: np.ndarray, force_N: float, speed_m_s: float,
                    hover_m: float, travel_speed_m_s: float = 0.04, turn_rad_s: float = math.radians(15),
                    standoff_m: float = 0.003, press_s: float = 1.0, contact_speed_m_s: float = 0.006,
                    slow_zone_m: float = 0.010) -> ProbeCommandPlan:
    """The sweep as a probe command plan: travel above the first line, press, sweep every line, retract.

    Args:
        path_W: the scan path with its points on the phantom surface in W.
        X_WI_start: (4, 4) the probe's pose when the plan starts.
        force_N: contact force while on the tissue, N.
        speed_m_s: speed along the lines (and across between lines), m/s.
        hover_m: height above the surface after the sweep, m; moves in the air (which turn the probe)
            run half a probe width higher.
        travel_speed_m_s, turn_rad_s: speeds of the moves in the air.
        standoff_m: pose mode ends this far above the surface; force mode makes the contact.
        press_s: time to make contact and settle before the first line, s.
        contact_speed_m_s, slow_zone_m: the last ``slow_zone_m`` of the descent to the standoff point
            runs at ``contact_speed_m_s`` (the station's guarded approach speed), so the force loop
            does not have to brake the arm from travel speed (docs/station.md).

    Phases: "approach" in the air, "press", "slide" along the lines (frames are recorded there),
    "retract" back to the hover height, "done".  The probe sweeps with its long axis along the path's
    step direction, turned round where that is nearer the arm's comfortable orientation
    (:func:`mirror_to_band`).
    """
    surface = path_W.waypoint_poses(rz=mirror_to_band(np.array([0, 0, 0, 0, 0, path_W.rz]))[5])
    times, poses, forces, phases = [0.0], [np.asarray(X_WI_start, float)], [0.0], ["approach"]

    def knot(dt: float, X: np.ndarray, force: float, phase: str) -> None:
        times.append(times[-1] + dt)
        poses.append(X)
        forces.append(force)
        phases.append(phase)

    travel_m = hover_m + PROBE_WIDTH_M / 2
    above = along_axis(surface[0], -travel_m)
    knot(move_time(poses[-1], above, travel_speed_m_s, turn_rad_s), above, 0.0, "approach")
    for dt, X in _descent(surface[0], travel_m, standoff_m, travel_speed_m_s, contact_speed_m_s, slow_zone_m):
        knot(dt, X, 0.0, "approach")
    phases[-1], forces[-1] = "press", force_N
    standoff = poses[-1]
    knot(press_s, standoff, force_N, "slide")
    for X in surface[1:]:
        target = along_axis(X, -standoff_m)
        knot(move_time(poses[-1], target, speed_m_s, turn_rad_s), target, force_N, "slide")
    phases[-1] = "retract"
    forces[-1] = 0.0
    knot(hover_m / travel_speed_m_s, along_axis(surface[-1], -hover_m), 0.0, "done")
    return ProbeCommandPlan(np.array(times), np.array(poses), np.array(forces), phases)


def _descent(X_surface: np.ndarray, hover_m: float, standoff_m: float, travel_speed_m_s: float,
             contact_speed_m_s: float, slow_zone_m: float) -> list[tuple[float, np.ndarray]]:
    """(duration, pose) knots from ``hover_m`` above ``X_surface`` down to ``standoff_m`` above it: fast
    to ``standoff_m + slow_zone_m``, then at the contact speed."""
    out = []
    slow_start = min(hover_m, standoff_m + slow_zone_m)
    if hover_m > slow_start:
        out.append(((hover_m - slow_start) / travel_speed_m_s, along_axis(X_surface, -slow_start)))
    out.append(((slow_start - standoff_m) / contact_speed_m_s, along_axis(X_surface, -standoff_m)))
    return out


def make_approach_plan(X_from: np.ndarray, X_target: np.ndarray, force_N: float, hover_m: float,
                       travel_speed_m_s: float = 0.04, turn_rad_s: float = math.radians(15),
                       standoff_m: float = 0.003, press_s: float = 1.5, contact_speed_m_s: float = 0.006,
                       slow_zone_m: float = 0.010) -> ProbeCommandPlan:
    """Lift to ``hover_m`` + half the probe width above the surface, travel above ``X_target`` (turning on
    the way: the extra half width keeps the probe's ends off the tissue whatever the turn), descend (the
    last ``slow_zone_m`` at ``contact_speed_m_s``), press with ``force_N`` for ``press_s``.

    Times start at 0; the last knot is the end of the press.
    """
    X_from = np.asarray(X_from, float)
    travel_m = hover_m + PROBE_WIDTH_M / 2
    lifted = X_from.copy()
    lifted[2, 3] = max(X_from[2, 3], X_target[2, 3] + travel_m)
    above = along_axis(X_target, -travel_m)
    times, poses = [0.0], [X_from]
    for X in (lifted, above):
        times.append(times[-1] + move_time(poses[-1], X, travel_speed_m_s, turn_rad_s))
        poses.append(X)
    for dt, X in _descent(X_target, travel_m, standoff_m, travel_speed_m_s, contact_speed_m_s, slow_zone_m):
        times.append(times[-1] + dt)
        poses.append(X)
    times.append(times[-1] + press_s)
    poses.append(poses[-1])
    forces = [0.0] * (len(poses) - 2) + [force_N, force_N]
    phases = ["approach"] * (len(poses) - 2) + ["press", "press"]
    return ProbeCommandPlan(np.array(times), np.array(poses), np.array(forces), phases)


def face_command(X_goal: np.ndarray, correction_W: np.ndarray, clearance_m: float) -> np.ndarray:
    """The force-mode command (4, 4) for a face goal ``X_goal`` (face centre on the surface): backed off
    along -z_I until the face's lowest corner is ``clearance_m`` above the surface (like an approach's
    last knot: in force mode the position along z_I is the force loop's, and a jump there would enter
    the velocity feedforward), then shifted by ``correction_W`` (3,), m, across z_I."""
    X = along_axis(X_goal, -face_standoff(X_goal, clearance_m))
    X[:3, 3] += correction_W
    return X


def lateral_error(X_goal: np.ndarray, p_W_measured: np.ndarray) -> np.ndarray:
    """The goal's face centre minus the measured face centre ``p_W_measured`` (3,), with the part along
    the goal's z_I (the force axis) removed: (3,), W, m."""
    e = X_goal[:3, 3] - p_W_measured
    z = X_goal[:3, 2]
    return e - float(e @ z) * z
