"""Probe command trajectories: a pose path plus a force schedule, as knots in time.

A :class:`ProbeCommandPlan` is a list of knots ``(t_k, X_WI_k, F_k, phase_k)``: the pose moves
linearly in position and by slerp in orientation from knot k to knot k+1 (with the time scaling of
``profile_k``), and the desired force is ``F_k`` (piecewise constant) over that segment.
:func:`make_press_plan` builds the press scenario's plan.  Plans are immutable once built (their
arrays are never written after construction), so several simulation contexts can share one.

Frames: ``X_WI`` is the probe's imaging frame I in the world W (see :mod:`sonographer.geometry`);
times in s, forces in N, lengths in m.
"""

from __future__ import annotations

import bisect
from dataclasses import dataclass, field

import numpy as np
from pydrake.common.eigen_geometry import Quaternion
from pydrake.math import RotationMatrix

SEGMENT_PHASES = ("approach", "press", "slide", "hold", "retract", "done")
"""Names a plan's segments may carry."""


def _read_only(a: np.ndarray) -> np.ndarray:
    """``a`` (owned by the caller of this helper) flagged read-only, so a shared plan cannot be changed."""
    a.setflags(write=False)
    return a


def _quat_wxyz(R: np.ndarray) -> np.ndarray:
    """The unit quaternion (w, x, y, z) of a (3, 3) rotation matrix."""
    q = RotationMatrix(R).ToQuaternion()
    return np.array([q.w(), q.x(), q.y(), q.z()])


def _slerp(q0: np.ndarray, q1: np.ndarray, s: float) -> np.ndarray:
    """Spherical interpolation from unit quaternion ``q0`` (s = 0) to ``q1`` (s = 1) along the shorter arc."""
    d = float(q0 @ q1)
    if d < 0:
        q1, d = -q1, -d
    if d > 0.9995:
        q = q0 + s * (q1 - q0)
        return q / np.linalg.norm(q)
    theta = np.arccos(d)
    return (np.sin((1 - s) * theta) * q0 + np.sin(s * theta) * q1) / np.sin(theta)


@dataclass
class ProbeCommandPlan:
    """Knots of a probe command (see module docstring).

    Attributes:
        times_s: (K,) increasing knot times, s.
        X_WI: (K, 4, 4) desired probe poses at the knots.
        forces_N: (K,) desired contact force on the segment that starts at each knot, N (0: pose mode).
        phases: (K,) phase name of the segment that starts at each knot (one of :data:`SEGMENT_PHASES`).
        profiles: (K,) time scaling of the segment that starts at each knot: "linear" (constant
            speed), "accel" (speed rising linearly from 0, s -> s^2) or "decel" (falling to 0,
            s -> 2 s - s^2); default all "linear".

    The arrays are copied on construction and read-only afterwards.
    """

    times_s: np.ndarray
    X_WI: np.ndarray
    forces_N: np.ndarray
    phases: list[str] = field(default_factory=list)
    profiles: list[str] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.times_s = _read_only(np.array(self.times_s, float))
        self.X_WI = _read_only(np.array(self.X_WI, float).reshape(-1, 4, 4))
        self.forces_N = _read_only(np.array(self.forces_N, float))
        self.phases = list(self.phases) if self.phases else ["press"] * len(self.times_s)
        self.profiles = list(self.profiles) if self.profiles else ["linear"] * len(self.times_s)
        if not (len(self.times_s) == len(self.X_WI) == len(self.forces_N) == len(self.phases) == len(self.profiles)):
            raise ValueError("ProbeCommandPlan: times, poses, forces, phases and profiles must have equal lengths")
        unknown = sorted({p for p in self.phases if p not in SEGMENT_PHASES})
        if unknown:  # the phase output would fail mid-simulation
            raise ValueError(f"ProbeCommandPlan: unknown phase(s) {unknown}; use names from {SEGMENT_PHASES}")
        if any(p not in ("linear", "accel", "decel") for p in self.profiles):
            raise ValueError("ProbeCommandPlan: profiles must be 'linear', 'accel' or 'decel'")
        if np.any(np.diff(self.times_s) <= 0):
            raise ValueError("ProbeCommandPlan: knot times must increase")
        self._quats = np.array([_quat_wxyz(X[:3, :3]) for X in self.X_WI])
        self._times_list = [float(t) for t in self.times_s]
        self._same_rotation = [bool(np.allclose(self.X_WI[k, :3, :3], self.X_WI[min(k + 1, len(self.X_WI) - 1), :3, :3],
                                                atol=1e-12)) for k in range(len(self.X_WI))]

    @property
    def end_time_s(self) -> float:
        """Time of the last knot, s."""
        return float(self.times_s[-1])

    def segment(self, t: float) -> int:
        """Index of the knot whose segment contains ``t`` (clamped to the ends)."""
        return min(max(bisect.bisect_right(self._times_list, t) - 1, 0), len(self._times_list) - 1)

    def pose(self, t: float) -> np.ndarray:
        """Desired ``X_WI`` (4, 4) at time ``t``."""
        k = self.segment(t)
        if k >= len(self.times_s) - 1:
            return self.X_WI[-1].copy()
        s = min(1.0, max(0.0, (t - self._times_list[k]) / (self._times_list[k + 1] - self._times_list[k])))
        profile = self.profiles[k]
        if profile == "accel":
            s = s * s
        elif profile == "decel":
            s = s * (2.0 - s)
        X = np.eye(4)
        X[:3, 3] = (1 - s) * self.X_WI[k, :3, 3] + s * self.X_WI[k + 1, :3, 3]
        if self._same_rotation[k]:
            X[:3, :3] = self.X_WI[k, :3, :3]
        else:
            q = _slerp(self._quats[k], self._quats[k + 1], s)
            X[:3, :3] = RotationMatrix(Quaternion(q)).matrix()
        return X

    def force(self, t: float) -> float:
        """Desired contact force at time ``t``, N."""
        return float(self.forces_N[self.segment(t)])

    def phase(self, t: float) -> str:
        """Phase name at time ``t`` ("done" after the last knot)."""
        return "done" if t >= self.times_s[-1] else self.phases[self.segment(t)]

    def phase_window(self, name: str) -> tuple[float, float] | None:
        """(start, end) time of the first run of segments named ``name``, or None."""
        idx = [k for k, p in enumerate(self.phases[:-1]) if p == name]
        if not idx:
            return None
        k0 = idx[0]
        k1 = k0
        while k1 + 1 < len(self.phases) - 1 and self.phases[k1 + 1] == name:
            k1 += 1
        return float(self.times_s[k0]), float(self.times_s[k1 + 1])


def make_press_plan(X_WI_surface: np.ndarray, force_N: float, press_s: float, *, hover_m: float = 0.03,
                    standoff_m: float = 0.002, approach_speed_m_s: float = 0.02, slide_m: float = 0.0,
                    slide_speed_m_s: float = 0.01, slide_direction_W: np.ndarray | None = None,
                    hold_s: float = 0.5, depth_m: float = 0.0, slow_zone_m: float = 0.010,
                    contact_speed_m_s: float = 0.01, slide_ramp_s: float = 0.4) -> ProbeCommandPlan:
    """The press scenario: hover above the surface point, approach, press, optionally slide, retract.

    Args:
        X_WI_surface: (4, 4) probe pose with the face on the phantom surface where the press starts.
        force_N: desired contact force, N.  With ``force_N == 0`` and ``depth_m > 0`` the probe is
            instead commanded (pose mode, pure impedance) ``depth_m`` into the phantom.
        press_s: time spent pressing before the slide (or the retract), s.
        hover_m: start height above the surface along -z_I, m.
        standoff_m: the pose-mode approach ends this far above the surface; force mode then makes
            the guarded contact, m.
        approach_speed_m_s: approach and retract speed, m/s.
        slide_m, slide_speed_m_s: slide length (m) and speed (m/s) along ``slide_direction_W``
            (default: x_I, the probe's long axis), while keeping the force.
        hold_s: time spent pressing after the slide, s.
        depth_m: see ``force_N``.
        slow_zone_m, contact_speed_m_s: the last ``slow_zone_m`` before the standoff point (and the
            whole pose-mode descent below it) are covered at ``contact_speed_m_s``, so that the probe
            meets the surface no faster than the controller's guarded approach.
        slide_ramp_s: the slide speeds up and slows down over this time (constant acceleration),
            so the slide starts and stops without a velocity step; the slide lasts
            ``slide_m / slide_speed_m_s + slide_ramp_s``.
    """
    X_s = np.asarray(X_WI_surface, float)
    n = X_s[:3, 2]  # z_I, into the tissue

    def at(offset_along_n: float, shift: np.ndarray | None = None) -> np.ndarray:
        X = X_s.copy()
        X[:3, 3] = X_s[:3, 3] + offset_along_n * n + (0 if shift is None else shift)
        return X

    t = 0.0
    times, poses, forces, phases = [t], [at(-hover_m)], [0.0], ["approach"]
    profiles: list[str] = []
    slow_start = min(hover_m, standoff_m + slow_zone_m)
    t += (hover_m - slow_start) / approach_speed_m_s
    if hover_m > slow_start:
        times.append(t), poses.append(at(-slow_start)), forces.append(0.0), phases.append("approach")
    if force_N > 0:
        t += (slow_start - standoff_m) / contact_speed_m_s
        times.append(t), poses.append(at(-standoff_m)), forces.append(force_N), phases.append("press")
        t += press_s
        shift = np.zeros(3)
        if slide_m > 0:
            d = X_s[:3, 0] if slide_direction_W is None else np.asarray(slide_direction_W, float)
            d = d - n * (n @ d)
            d /= np.linalg.norm(d)
            # speed ramps up over ramp_s and down over ramp_s (each covering v ramp_s / 2)
            ramp_s = min(slide_ramp_s, slide_m / slide_speed_m_s)
            ramp_m = 0.5 * slide_speed_m_s * ramp_s
            for distance, duration, profile in ((0.0, ramp_s, "accel"),
                                                (ramp_m, slide_m / slide_speed_m_s - ramp_s, "linear"),
                                                (slide_m - ramp_m, ramp_s, "decel")):
                if duration <= 1e-9:
                    continue
                times.append(t), poses.append(at(-standoff_m, d * distance)), forces.append(force_N)
                phases.append("slide"), profiles.append(profile)
                t += duration
            shift = d * slide_m
            times.append(t), poses.append(at(-standoff_m, shift)), forces.append(force_N), phases.append("hold")
            t += hold_s
        times.append(t), poses.append(at(-standoff_m, shift)), forces.append(0.0), phases.append("retract")
        t += (hover_m - standoff_m) / approach_speed_m_s
        times.append(t), poses.append(at(-hover_m, shift)), forces.append(0.0), phases.append("done")
    else:
        t += slow_start / contact_speed_m_s
        times.append(t), poses.append(at(0.0)), forces.append(0.0), phases.append("press")
        t += depth_m / approach_speed_m_s
        times.append(t), poses.append(at(depth_m)), forces.append(0.0), phases.append("press")
        t += press_s
        times.append(t), poses.append(at(depth_m)), forces.append(0.0), phases.append("retract")
        t += (hover_m + depth_m) / approach_speed_m_s
        times.append(t), poses.append(at(-hover_m)), forces.append(0.0), phases.append("done")
    profiles = profiles_for(phases, profiles)
    return ProbeCommandPlan(np.array(times), np.array(poses), np.array(forces), phases, profiles)


def profiles_for(phases: list[str], slide_profiles: list[str]) -> list[str]:
    """Profiles for knots: the slide knots take ``slide_profiles`` in order, all others "linear"."""
    out, it = [], iter(slide_profiles)
    for phase in phases:
        out.append(next(it, "linear") if phase == "slide" else "linear")
    return out
