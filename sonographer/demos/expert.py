"""A scripted, human-like expert that searches for the standard plane (trajectory generation only).

The expert moves the probe the way a person searches: it starts away from the target (laterally offset,
turned about the vertical, slightly tilted), sweeps across the target and overshoots it, comes back to
it (revisiting the target region), optionally fans the probe to one side and the other (tilts about its
long axis, pivoting about the target's depth so that the target stays in view, as a sonographer rocks
the probe), turns the probe into alignment with a small overshoot in rotation,
then comes to rest and holds still with a slight tremor.  Its final pose scatters like a person's:
about 0.5 mm laterally, 1.5 deg about the vertical and 1 deg in tilt around the target pose; for a
"line" target (a vessel) it stops anywhere along the vessel.  A demonstration can be told to end off
target (a lapse: 6-10 mm to the side and 15-30 deg turned), which cleaning must reject.

Poses are built as offsets in the target frame T (the probe's imaging frame at the phantom's target
pose ``X_PhT = phantom.target_pose_Ph()``, see :mod:`sonographer.imaging.phantoms`):
``X_PhI = X_PhT @ X_TI`` with ``X_TI`` = translation ``(dx, dy, 0)`` in T (metres; x along the probe's
long axis at the target, y across it; the probe face stays on the surface plane) and rotation
``Rz(rz) Rx(rx) Ry(ry)`` in T (radians; rz about the beam axis, i.e. about the vertical; rx tilt about
the long axis; ry about the short axis).  Motion between waypoints follows minimum-jerk profiles.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sonographer.geometry import make_transform, rot_x, rot_y, rot_z

OFFSET_NAMES = ("dx", "dy", "rx", "ry", "rz")


@dataclass
class ExpertConfig:
    """How the scripted expert searches (units: metres, radians, seconds, newtons).

    Attributes:
        rate_hz: frame rate of the recorded trajectory (50 Hz as a B-mode stream).
        start_lateral_m: range of the starting lateral offset |dy| (sign random).
        start_yaw_rad: range of the starting |rz|.
        start_tilt_sigma_rad: standard deviation of the starting tilt rx and ry.
        overshoot_m: range of the lateral overshoot past the target.
        yaw_overshoot_rad: range of the rotational overshoot before settling.
        final_lateral_sigma_m, final_yaw_sigma_rad, final_tilt_sigma_rad: scatter of the final pose.
        final_along_sigma_m: scatter along the long axis for "point" targets.
        line_along_range_m: for "line" targets the final position along the vessel is uniform in +-this.
        speed_m_s, speed_rad_s: typical speeds (a move lasts distance / speed, at least ``min_move_s``).
        min_move_s: shortest move, s.  pause_s: range of pauses between moves, s.  hold_s: final hold, s.
        tremor_m, tremor_rad: standard deviation of the tremor while holding.
        contact_force_N: commanded contact force; force_sigma_N its slow variation during the search.
        off_target_lateral_m, off_target_yaw_rad: ranges of the final offset of an off-target demonstration.
        fan_tilt_rad: range of the tilt |rx| of the two fanning waypoints after the revisit (one to each
            side, in random order), e.g. 6-14 deg; ``(0, 0)`` (the default, the expert of the shipped
            checkpoints) leaves the fan out.  Fanned demonstrations did not teach the reward to tell a
            tilted plane through an organ's long axis from the standard plane (docs/reward.md), so the
            fan is opt-in.
    """

    rate_hz: float = 50.0
    start_lateral_m: tuple[float, float] = (0.012, 0.022)
    start_yaw_rad: tuple[float, float] = (np.deg2rad(25.0), np.deg2rad(75.0))
    start_tilt_sigma_rad: float = np.deg2rad(4.0)
    overshoot_m: tuple[float, float] = (0.003, 0.007)
    yaw_overshoot_rad: tuple[float, float] = (np.deg2rad(5.0), np.deg2rad(12.0))
    final_lateral_sigma_m: float = 0.0005
    final_yaw_sigma_rad: float = np.deg2rad(1.5)
    final_tilt_sigma_rad: float = np.deg2rad(1.0)
    final_along_sigma_m: float = 0.0007
    line_along_range_m: float = 0.010
    speed_m_s: float = 0.010
    speed_rad_s: float = np.deg2rad(30.0)
    min_move_s: float = 0.8
    pause_s: tuple[float, float] = (0.1, 0.5)
    hold_s: float = 1.0
    tremor_m: float = 0.00005
    tremor_rad: float = np.deg2rad(0.1)
    contact_force_N: float = 5.0
    force_sigma_N: float = 0.5
    off_target_lateral_m: tuple[float, float] = (0.006, 0.010)
    off_target_yaw_rad: tuple[float, float] = (np.deg2rad(15.0), np.deg2rad(30.0))
    fan_tilt_rad: tuple[float, float] = (0.0, 0.0)


@dataclass
class ExpertPlan:
    """A planned demonstration.

    Attributes:
        timestamps_s: (N,) frame times from 0 at ``rate_hz``.
        X_PhI: (N, 4, 4) probe imaging-frame poses in the phantom frame, metres.
        contact_force_N: (N,) commanded contact force.
        offsets: (N, 5) the (dx, dy, rx, ry, rz) offsets to the target pose (metres, radians).
        waypoints: (K, 5) the waypoint offsets the expert moved through (the last is the final pose).
        off_target: whether this demonstration was told to end off target.
    """

    timestamps_s: np.ndarray
    X_PhI: np.ndarray
    contact_force_N: np.ndarray
    offsets: np.ndarray
    waypoints: np.ndarray
    off_target: bool


def offset_pose(X_PhT: np.ndarray, offset: np.ndarray) -> np.ndarray:
    """``X_PhI = X_PhT @ X_TI`` for one offset (dx, dy, rx, ry, rz) (see the module docstring)."""
    dx, dy, rx, ry, rz = offset
    return X_PhT @ make_transform(rot_z(rz) @ rot_x(rx) @ rot_y(ry), np.array([dx, dy, 0.0]))


def _min_jerk(s: np.ndarray) -> np.ndarray:
    return 10 * s**3 - 15 * s**4 + 6 * s**5


def _signed(rng: np.random.Generator, bounds: tuple[float, float], sign: float | None = None) -> float:
    sign = rng.choice([-1.0, 1.0]) if sign is None else sign
    return float(sign * rng.uniform(*bounds))


def _beam_T(offset: np.ndarray) -> np.ndarray:
    """Beam direction z_I (3,) in T of the probe at ``offset`` (dx, dy, rx, ry, rz)."""
    _, _, rx, ry, rz = offset
    return (rot_z(rz) @ rot_x(rx) @ rot_y(ry))[:, 2]


def fan_waypoints(revisit: np.ndarray, tilts_rad: tuple[float, float], pivot_depth_m: float) -> np.ndarray:
    """Two fanning waypoints (2, 5) from the ``revisit`` offset (5,): its tilt rx replaced by
    ``tilts_rad`` (radians), and its face centre moved on the surface so that the beam axis still passes
    through the pivot, the point of the revisit's beam axis ``pivot_depth_m`` below the surface (metres).
    The probe rocks about the target and keeps it in view, as a sonographer fans.
    """
    revisit = np.asarray(revisit, dtype=float)
    b = _beam_T(revisit)
    pivot = np.array([revisit[0], revisit[1], 0.0]) + (pivot_depth_m / b[2]) * b
    out = np.repeat(revisit[None], 2, axis=0)
    for k, tilt in enumerate(tilts_rad):
        out[k, 2] = tilt
        b = _beam_T(out[k])
        out[k, :2] = (pivot - (pivot_depth_m / b[2]) * b)[:2]
    return out


def plan_waypoints(target_kind: str, rng: np.random.Generator, config: ExpertConfig = ExpertConfig(),
                   off_target: bool = False, pivot_depth_m: float = 0.0) -> np.ndarray:
    """The search's waypoint offsets (K, 5): start, overshoot, revisit, two fanning tilts (unless
    ``config.fan_tilt_rad`` is (0, 0); pivoting at ``pivot_depth_m`` below the face, metres), yaw
    overshoot, final."""
    c = config
    lateral_sign = rng.choice([-1.0, 1.0])
    yaw_sign = rng.choice([-1.0, 1.0])
    if target_kind == "line":
        along_final = float(rng.uniform(-c.line_along_range_m, c.line_along_range_m))
        along_start = float(rng.uniform(-c.line_along_range_m, c.line_along_range_m))
    else:
        along_final = float(rng.normal(0.0, c.final_along_sigma_m))
        along_start = float(rng.normal(0.0, 0.004))
    final = np.array([
        along_final,
        rng.normal(0.0, c.final_lateral_sigma_m),
        rng.normal(0.0, c.final_tilt_sigma_rad),
        rng.normal(0.0, c.final_tilt_sigma_rad),
        rng.normal(0.0, c.final_yaw_sigma_rad),
    ])
    if off_target:
        final[1] = _signed(rng, c.off_target_lateral_m)
        final[4] = _signed(rng, c.off_target_yaw_rad)
    start = np.array([along_start, lateral_sign * rng.uniform(*c.start_lateral_m),
                      rng.normal(0.0, c.start_tilt_sigma_rad), rng.normal(0.0, c.start_tilt_sigma_rad),
                      yaw_sign * rng.uniform(*c.start_yaw_rad)])
    overshoot = start.copy()
    overshoot[1] = -lateral_sign * rng.uniform(*c.overshoot_m)
    overshoot[0] = start[0] + 0.4 * (final[0] - start[0])
    overshoot[2:4] *= 0.5
    overshoot[4] = start[4] * rng.uniform(0.3, 0.6)
    revisit = final.copy()
    revisit[1] = final[1] + rng.normal(0.0, 0.0015)
    revisit[2:4] = final[2:4] + rng.normal(0.0, np.deg2rad(2.0), 2)
    revisit[4] = start[4] * rng.uniform(0.1, 0.3)
    turn = final.copy()
    turn[4] = final[4] - yaw_sign * rng.uniform(*c.yaw_overshoot_rad)
    if max(c.fan_tilt_rad) <= 0.0:
        return np.stack([start, overshoot, revisit, turn, final])
    fan_sign = rng.choice([-1.0, 1.0])
    tilts = (fan_sign * rng.uniform(*c.fan_tilt_rad), -fan_sign * rng.uniform(*c.fan_tilt_rad))
    fans = fan_waypoints(revisit, tilts, pivot_depth_m)
    return np.concatenate([np.stack([start, overshoot, revisit]), fans, np.stack([turn, final])])


def plan_demonstration(X_PhT: np.ndarray, target_kind: str, seed: int, config: ExpertConfig = ExpertConfig(),
                       off_target: bool = False, pivot_depth_m: float = 0.0) -> ExpertPlan:
    """Plans one demonstration toward the target pose ``X_PhT`` (4, 4); equal seeds give equal plans.

    ``pivot_depth_m``: depth of the target below the probe face (metres), the pivot of the fanning
    tilts (0 = tilt about the face)."""
    rng = np.random.default_rng(seed)
    c = config
    waypoints = plan_waypoints(target_kind, rng, c, off_target, pivot_depth_m)
    dt = 1.0 / c.rate_hz
    samples = [waypoints[:1]]
    for a, b in zip(waypoints[:-1], waypoints[1:]):
        duration = max(c.min_move_s, float(np.linalg.norm(b[:2] - a[:2])) / c.speed_m_s,
                       float(np.max(np.abs(b[2:] - a[2:]))) / c.speed_rad_s)
        duration *= rng.uniform(0.85, 1.25)
        n = max(2, int(round(duration / dt)))
        s = _min_jerk(np.arange(1, n + 1) / n)[:, None]
        samples.append(a + s * (b - a))
        pause = int(round(rng.uniform(*c.pause_s) / dt))
        samples.append(np.repeat(b[None], pause, axis=0))
    hold = int(round(c.hold_s / dt))
    tremor = np.concatenate([rng.normal(0.0, c.tremor_m, (hold, 2)), rng.normal(0.0, c.tremor_rad, (hold, 3))], 1)
    samples.append(waypoints[-1] + tremor)
    offsets = np.concatenate(samples)
    offsets[-1] = waypoints[-1]  # the demonstration ends exactly at its final pose
    n = len(offsets)
    X_PhI = np.stack([offset_pose(X_PhT, o) for o in offsets])
    # Contact force: a slow random variation about the command (a person does not press evenly).
    knots = rng.normal(0.0, c.force_sigma_N, max(2, n // 50 + 2))
    force = c.contact_force_N + np.interp(np.arange(n), np.linspace(0, n - 1, len(knots)), knots)
    return ExpertPlan(timestamps_s=np.arange(n) * dt, X_PhI=X_PhI, contact_force_N=force, offsets=offsets,
                      waypoints=waypoints, off_target=off_target)
