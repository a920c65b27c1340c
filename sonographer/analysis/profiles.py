"""Command plans for the analysis runs: contact, then a sequence of force set points, a force excitation
or a lateral pose step (pure numpy; played by :func:`sonographer.diagrams.press.RunPlan`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sonographer.planning.trajectories import ProbeCommandPlan


@dataclass(frozen=True)
class ContactApproach:
    """How the analysis runs reach contact.

    Attributes:
        hover_m: start height of the face above the surface, m (pose mode).
        standoff_m: force mode (guarded approach) starts this far above the surface, m.
        speed_m_s: pose-mode descent speed, m/s (the guarded approach speed of the controller).
    """

    hover_m: float = 0.006
    standoff_m: float = 0.002
    speed_m_s: float = 0.006

    @property
    def descent_s(self) -> float:
        """Duration of the pose-mode descent, s."""
        return (self.hover_m - self.standoff_m) / self.speed_m_s


HOLD_KNOT_S = 1e-4
"""A pose step is a knot this long (less than one control period) before the new pose."""


def _at(X_WI_surface: np.ndarray, offset_along_n: float, shift_W: np.ndarray | None = None) -> np.ndarray:
    X = np.array(X_WI_surface, float, copy=True)
    X[:3, 3] = X[:3, 3] + offset_along_n * X[:3, 2] + (0.0 if shift_W is None else shift_W)
    return X


def force_segments_plan(X_WI_surface: np.ndarray, segments: list[tuple[float, float]],
                        approach: ContactApproach = ContactApproach(),
                        shifts_W: list[np.ndarray] | None = None) -> ProbeCommandPlan:
    """Descend to the standoff point, then hold force ``F_k`` for ``duration_k`` for each segment.

    Args:
        X_WI_surface: (4, 4) probe pose with its face on the surface.
        segments: ``[(duration_s, force_N), ...]``; the first includes the contact.
        approach: the descent.
        shifts_W: optional (3,) pose offset in W per segment (a lateral step: the pose of segment k is
            the standoff pose shifted by ``shifts_W[k]``).
    Returns:
        The plan; segment k starts at ``approach.descent_s + sum(durations[:k])``.
    """
    if not segments or any(d <= 0 or f < 0 for d, f in segments):
        raise ValueError("force segments need positive durations and non-negative forces")
    t = 0.0
    times, poses, forces, phases = [t], [_at(X_WI_surface, -approach.hover_m)], [0.0], ["approach"]
    t += approach.descent_s
    for k, (duration, force) in enumerate(segments):
        shift = None if shifts_W is None else np.asarray(shifts_W[k], float)
        pose = _at(X_WI_surface, -approach.standoff_m, shift)
        times.append(t), poses.append(pose), forces.append(force), phases.append("press")
        if shifts_W is not None and k + 1 < len(segments):
            # hold the pose to the end of the segment: the next pose is a step, not a ramp (the plan
            # interpolates between knots)
            times.append(t + duration - HOLD_KNOT_S), poses.append(pose), forces.append(force), phases.append("press")
        t += duration
    times.append(t), poses.append(poses[-1]), forces.append(segments[-1][1]), phases.append("done")
    return ProbeCommandPlan(np.array(times), np.array(poses), np.array(forces), phases)


def segment_starts(plan: ProbeCommandPlan) -> np.ndarray:
    """Start times of the force segments (the "press" knots, without the hold knots of pose steps) of a
    :func:`force_segments_plan`, s."""
    starts = [t for t, p in zip(plan.times_s, plan.phases) if p == "press"]
    return np.array([t for k, t in enumerate(starts) if k + 1 >= len(starts) or starts[k + 1] - t > 2 * HOLD_KNOT_S])


def sampled_force_plan(X_WI_surface: np.ndarray, lead: list[tuple[float, float]], t_signal_s: np.ndarray,
                       force_signal_N: np.ndarray, approach: ContactApproach = ContactApproach()) -> ProbeCommandPlan:
    """A :func:`force_segments_plan` whose ``lead`` segments are followed by a sampled force signal (one
    knot per sample, held until the next: the excitation of a frequency-response run).

    Args:
        t_signal_s: (K,) increasing sample times relative to the end of the settling press before the
            excitation, s.
        force_signal_N: (K,) desired force at those times, N (each >= 0).
    """
    base = force_segments_plan(X_WI_surface, lead, approach)
    start = base.times_s[-1]
    X = base.X_WI[-1]
    times = list(base.times_s[:-1]) + list(start + np.asarray(t_signal_s, float))
    forces = list(base.forces_N[:-1]) + list(np.asarray(force_signal_N, float))
    times.append(times[-1] + (t_signal_s[1] - t_signal_s[0]))
    forces.append(forces[-1])
    poses = list(base.X_WI[:-1]) + [X] * (len(t_signal_s) + 1)
    phases = list(base.phases[:-1]) + ["press"] * len(t_signal_s) + ["done"]
    return ProbeCommandPlan(np.array(times), np.array(poses), np.array(forces), phases)
