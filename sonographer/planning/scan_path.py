"""Multi-line sweep path over a parallelogram region of interest (paper eq. 13).

The operator picks three points ``P1, P2, P3`` on the surface, in order (clockwise or anti-clockwise);
the region is the parallelogram with corners ``P1, P2, P3, P1 + P3 - P2`` (``P2`` is the shared corner).
The probe moves parallel to the longer of the two edges ``P2->P1`` and ``P2->P3`` and steps across the
shorter edge between lines.  With ``u`` the unit vector along the shorter edge of length ``L``, probe
footprint width ``w_p`` and overlap ``eps0`` the paper's key points are

    P_k = P2 + L/2 * u                                  if w_p >= L   (one line through the middle)
    P_k = P2 + ((1/2 + j) w_p - j eps0) * u             otherwise,

We number lines ``j = 0 .. n-1`` (the paper writes ``j = 1 ..``, which would leave the first
``w_p - eps0`` of the region unswept) with the smallest ``n`` whose strips cover ``L``:
``n = ceil((L - eps0) / (w_p - eps0))``.  The last line is clamped to ``L - w_p/2`` so that the footprint
never leaves the region (its overlap with the previous line is then larger than ``eps0``).

The probe's long axis (x_I) lies along ``u`` and the beam points straight down, so each line sweeps a
strip of the parallelogram exactly ``w_p`` wide along ``u``; lines alternate direction (boustrophedon).
All points are 3-vectors in one frame (W or Ph), metres; the path is returned in that frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sonographer.errors import SonographerError
from sonographer.geometry import PROBE_WIDTH_M, probe_pose_from_vector


@dataclass(frozen=True)
class ScanPath:
    """A planned multi-line sweep.

    Attributes:
        lines: (n, 2, 3) start and end of each line of the probe-face centre, metres, in the frame of the
            region points, in the order the probe visits them (directions alternate).
        rz: rotation of the probe about the vertical (pose-vector ``rz``, radians) that puts its long axis
            along the shorter edge.
        sweep_direction: (3,) unit vector along the longer edge (the direction of the first line).
        step_direction: (3,) unit vector along the shorter edge (from one line to the next).
        offsets_m: (n,) distance of each line from ``P2`` along ``step_direction``, metres.
    """

    lines: np.ndarray
    rz: float
    sweep_direction: np.ndarray
    step_direction: np.ndarray
    offsets_m: np.ndarray

    @property
    def length_m(self) -> float:
        """Total path length: the lines plus the straight steps between them, metres."""
        pts = self.waypoints()
        return float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum())

    def waypoints(self) -> np.ndarray:
        """(2n, 3) corner points of the path in visiting order, metres."""
        return self.lines.reshape(-1, 3).copy()

    def waypoint_poses(self, z_offset_m: float = 0.0, rz: float | None = None) -> np.ndarray:
        """(2n, 4, 4) probe poses ``X_AI`` at the waypoints, beam down, long axis along the step direction.

        ``z_offset_m`` is added to each waypoint's height (e.g. negative to press into the surface);
        ``rz`` overrides :attr:`rz` (``rz + pi`` sweeps the same strips with the probe turned round).
        """
        pts = self.waypoints()
        rz = self.rz if rz is None else float(rz)
        return np.stack([probe_pose_from_vector(p[0], p[1], p[2] + z_offset_m, 0.0, 0.0, rz) for p in pts])


def parallelogram_corners(p1: np.ndarray, p2: np.ndarray, p3: np.ndarray) -> np.ndarray:
    """(4, 3) corners ``P1, P2, P3, P1 + P3 - P2`` of the region given by three points, metres."""
    p1, p2, p3 = (np.asarray(p, dtype=float).reshape(3) for p in (p1, p2, p3))
    return np.stack([p1, p2, p3, p1 + p3 - p2])


def plan_scan_path(p1: np.ndarray, p2: np.ndarray, p3: np.ndarray, probe_width_m: float = PROBE_WIDTH_M,
                   overlap_m: float = 0.005) -> ScanPath:
    """Plans the multi-line sweep of paper eq. 13 over the parallelogram ``P1, P2, P3``.

    Args:
        p1, p2, p3: (3,) surface points in one frame, metres; ``p2`` is the corner shared by both edges.
        probe_width_m: probe footprint width ``w_p`` along its long axis, metres.
        overlap_m: overlap ``eps0`` between neighbouring strips, metres, ``0 <= eps0 < w_p``.

    Returns:
        The :class:`ScanPath` in the frame of the points.

    Raises:
        SonographerError: for degenerate regions (coincident or collinear points) or a bad width/overlap.
    """
    p1, p2, p3 = (np.asarray(p, dtype=float).reshape(3) for p in (p1, p2, p3))
    if not np.all(np.isfinite(np.stack([p1, p2, p3]))):
        raise SonographerError("scan region points must be finite numbers")
    if not probe_width_m > 0:
        raise SonographerError(f"probe width must be positive, got {probe_width_m}")
    if not 0 <= overlap_m < probe_width_m:
        raise SonographerError(f"scan overlap must be in [0, probe width {probe_width_m * 1e3:.1f} mm), "
                               f"got {overlap_m * 1e3:.1f} mm")
    e1, e3 = p1 - p2, p3 - p2
    l1, l3 = float(np.linalg.norm(e1)), float(np.linalg.norm(e3))
    if min(l1, l3) < 1e-6:
        raise SonographerError("scan region points coincide; pick three distinct surface points")
    if np.linalg.norm(np.cross(e1 / l1, e3 / l3)) < 1e-3:
        raise SonographerError("scan region points are collinear; they must span a parallelogram")
    if l1 >= l3:
        long_edge, short_edge, short_len = e1, e3, l3
    else:
        long_edge, short_edge, short_len = e3, e1, l1
    u = short_edge / short_len
    if probe_width_m >= short_len:
        offsets = np.array([short_len / 2])
    else:
        n = max(1, math.ceil((short_len - overlap_m) / (probe_width_m - overlap_m) - 1e-9))
        j = np.arange(n, dtype=float)
        offsets = (0.5 + j) * probe_width_m - j * overlap_m
        offsets = np.minimum(offsets, short_len - probe_width_m / 2)
    lines = np.empty((len(offsets), 2, 3))
    for k, offset in enumerate(offsets):
        start = p2 + offset * u
        end = start + long_edge
        lines[k] = (start, end) if k % 2 == 0 else (end, start)
    rz = float(math.atan2(u[1], u[0]))
    return ScanPath(lines=lines, rz=rz, sweep_direction=long_edge / np.linalg.norm(long_edge),
                    step_direction=u, offsets_m=offsets)


def check_region_on_surface(points_Ph: np.ndarray, box_size_m: np.ndarray, tolerance_m: float = 0.002,
                            margin_m: float = 0.0) -> None:
    """Raises :class:`SonographerError` unless every point lies on the phantom's top surface.

    Args:
        points_Ph: (k, 3) points in the phantom frame Ph (origin at the top-surface centre, z up), metres.
        box_size_m: (3,) length (x), width (y), height (z) of the phantom block, metres.
        tolerance_m: how far off the surface plane z = 0 a point may be, metres.
        margin_m: how far inside the top face's edges each point must be, metres.
    """
    pts = np.atleast_2d(np.asarray(points_Ph, dtype=float))
    half = np.asarray(box_size_m, dtype=float)[:2] / 2 - margin_m
    for k, p in enumerate(pts):
        if abs(p[2]) > tolerance_m:
            raise SonographerError(f"scan region point {k + 1} is {p[2] * 1e3:+.1f} mm off the phantom surface "
                                   f"(z must be 0 in the phantom frame)")
        if abs(p[0]) > half[0] + 1e-9 or abs(p[1]) > half[1] + 1e-9:
            raise SonographerError(
                f"scan region point {k + 1} ({p[0] * 1e3:.1f}, {p[1] * 1e3:.1f}) mm is off the phantom's top "
                f"surface (|x| <= {half[0] * 1e3:.1f} mm, |y| <= {half[1] * 1e3:.1f} mm)")


def check_region_reachable(points_W: np.ndarray, shoulder_W: np.ndarray = np.array([0.0, 0.0, 0.34]),
                           reach_m: float = 0.80, min_reach_m: float = 0.25) -> None:
    """Raises :class:`SonographerError` unless every point lies in the arm's reachable shell.

    A cheap necessary check before any IK: the probe face must be within ``[min_reach_m, reach_m]`` of the
    iiwa's shoulder (joint 2 axis, 0.34 m above the base).  ``reach_m`` = J2-J4 + J4-J6 + J6-flange +
    probe length, less a margin for pointing the probe down (defaults for an iiwa 7 with a 0.1 m probe).
    """
    pts = np.atleast_2d(np.asarray(points_W, dtype=float))
    for k, p in enumerate(pts):
        d = float(np.linalg.norm(p - shoulder_W))
        if d > reach_m or d < min_reach_m:
            raise SonographerError(
                f"scan region point {k + 1} at ({p[0]:.3f}, {p[1]:.3f}, {p[2]:.3f}) m in W is out of the "
                f"robot's reach ({d:.3f} m from the shoulder; reachable {min_reach_m:.2f}-{reach_m:.2f} m); "
                f"move the phantom or the region")
