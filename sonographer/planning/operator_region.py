"""The operator's scan region: three surface points over the target, as an operator would pick them.

The paper's operator selects three points ``P1, P2, P3`` on the surface over the anatomy of interest
(the parallelogram ``P1, P2, P3, P1 + P3 - P2`` of paper eq. 13, see :mod:`sonographer.planning.scan_path`).
This module plays that operator for every built-in and randomized phantom from what can be seen from
outside the block, never from the target's standard plane or standard pose:

- a vessel phantom: where the target vessel enters and leaves the block (the holes on its side faces),
  seen in top view as a line; the region is a strip along that line, as wide as the vessel plus the
  operator's worst error and a margin, and never wider than what keeps the other vessel's centreline
  (its holes are seen too) outside;
- an organ phantom: the organ's rough extent seen from above (its top-view footprint, sampled from the
  phantom's labels on a 1 mm grid), boxed with edges along the block's edges and grown by the
  operator's worst error and a margin.

The operator is imprecise: the region's centre is moved by up to ``position_error_mm`` (uniform in a
disc) and the region turned about it by up to ``yaw_error_deg`` (uniform), drawn from ``seed``; equal
seeds give equal regions.  The region's size already allows for the worst error, so the target's
footprint stays inside for every draw.

Frames and units: points in the phantom frame Ph (origin at the top-surface centre, z up), metres;
the options are given in mm and degrees (they are edge values, as in the scenario's ``scan`` section).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sonographer.errors import SonographerError

FOOTPRINT_STEP_M = 0.001
"""Grid step of the sampled top-view footprint of an organ, metres."""


@dataclass(frozen=True)
class OperatorRegionConfig:
    """How the simulated operator picks the region.

    Attributes:
        position_error_mm: largest offset of the region's centre from where it was meant to be, mm.
        yaw_error_deg: largest turn of the region about its centre, degrees.
        margin_mm: extra room beyond the target's footprint and the worst error, on every side, mm.
        vessel_half_length_mm: half the length of the vessel's stretch the region is meant to cover
            (centred between the vessel's entry and exit), mm.
        other_vessel_clearance_mm: least distance kept, for every draw, between the region and the
            other vessel's centreline in top view, mm.
        edge_clearance_mm: least distance from the region's corners to the top face's edges, mm.
    """

    position_error_mm: float = 3.0
    yaw_error_deg: float = 5.0
    margin_mm: float = 3.0
    vessel_half_length_mm: float = 40.0
    other_vessel_clearance_mm: float = 2.0
    edge_clearance_mm: float = 2.0

    def validate(self) -> None:
        """Raises :class:`SonographerError` for negative or non-finite values."""
        for name in ("position_error_mm", "yaw_error_deg", "margin_mm", "vessel_half_length_mm",
                     "other_vessel_clearance_mm", "edge_clearance_mm"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise SonographerError(f"operator region {name} must be a finite number >= 0, got {value}")
        if self.yaw_error_deg >= 45.0:
            raise SonographerError(f"operator region yaw_error_deg must be below 45, got {self.yaw_error_deg}")
        if self.vessel_half_length_mm <= 0:
            raise SonographerError("operator region vessel_half_length_mm must be positive")


@dataclass(frozen=True)
class Footprint:
    """What the operator sees of the target in top view (phantom frame Ph, x-y, metres).

    Attributes:
        center: (2,) centre the operator aims at, metres.
        axis: (2,) unit direction of the region's first edge (the vessel's line; x_Ph for organs).
        half_along: half extent of the footprint along ``axis``, metres.
        half_across: half extent across ``axis``, metres.
        points: (K, 2) points of the footprint (corners of the vessel's strip; cell centres of an organ).
        half_across_limit: largest half width across ``axis`` that keeps the other vessel's centreline
            out for every draw, metres (``inf`` with one target only).
    """

    center: np.ndarray
    axis: np.ndarray
    half_along: float
    half_across: float
    points: np.ndarray
    half_across_limit: float = math.inf


def _side_crossings(p0: np.ndarray, d: np.ndarray, half_xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Where the top-view line ``p0 + t d`` leaves the face ``|x| <= hx, |y| <= hy``: (2,) entry and exit."""
    ts = []
    for i in range(2):
        if abs(d[i]) > 1e-12:
            ts += [(-half_xy[i] - p0[i]) / d[i], (half_xy[i] - p0[i]) / d[i]]
    ts = np.sort(np.asarray(ts))
    inside = [t for t in ts if np.all(np.abs(p0 + t * d) <= half_xy + 1e-9)]
    if len(inside) < 2:
        raise SonographerError("a vessel does not cross the phantom's top-view outline")
    return p0 + min(inside) * d, p0 + max(inside) * d


def _vessel_line(vessel, half_xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Top-view entry and exit (2,) of a vessel, from its holes in the block's side faces."""
    d = np.asarray(vessel.direction(), dtype=float)[:2]
    if np.linalg.norm(d) < 1e-9:
        raise SonographerError("a vertical vessel has no top-view line")
    d = d / np.linalg.norm(d)
    return _side_crossings(np.asarray(vessel.center_Ph, dtype=float)[:2], d, half_xy)


def target_footprint(phantom, config: OperatorRegionConfig | None = None) -> Footprint:
    """The target's top-view footprint as an operator sees it from outside (see the module docstring).

    Args:
        phantom: a :class:`~sonographer.imaging.phantoms.Phantom` (vessel or organ).
        config: the operator's settings (the vessel's half length and the clearances).
    """
    from sonographer.imaging.phantoms import OrganPhantom, VesselPhantom

    config = config or OperatorRegionConfig()
    half_xy = np.asarray(phantom.box_size_m, dtype=float)[:2] / 2
    if isinstance(phantom, VesselPhantom):
        if not phantom.vessels:
            raise SonographerError(f"phantom {phantom.name} has no vessel to scan")
        entry, exit_ = _vessel_line(phantom.vessels[phantom.target_index], half_xy)
        axis = (exit_ - entry) / np.linalg.norm(exit_ - entry)
        if axis[0] < 0:
            axis = -axis
        normal = np.array([-axis[1], axis[0]])
        center = (entry + exit_) / 2
        half_along = min(config.vessel_half_length_mm * 1e-3, float(np.linalg.norm(exit_ - entry)) / 2)
        radius = phantom.vessels[phantom.target_index].diameter_m / 2
        points = np.array([center + s * half_along * axis + c * radius * normal
                           for s in (-1, 1) for c in (-1, 1)])
        limit = math.inf
        room = _along_room_m(config, radius)
        worst = _worst_error_m(config, half_along + room)
        for k, other in enumerate(phantom.vessels):
            if k == phantom.target_index:
                continue
            a, b = _vessel_line(other, half_xy)
            samples = a + np.linspace(0.0, 1.0, 201)[:, None] * (b - a)
            rel = samples - center
            near = np.abs(rel @ axis) <= half_along + room + worst
            if not np.any(near):
                continue
            gap = float(np.min(np.abs(rel[near] @ normal)))
            limit = min(limit, gap - worst - config.other_vessel_clearance_mm * 1e-3)
        return Footprint(center, axis, half_along, radius, points, limit)
    if isinstance(phantom, OrganPhantom):
        step = FOOTPRINT_STEP_M
        xs = np.arange(-half_xy[0] + step / 2, half_xy[0], step)
        ys = np.arange(-half_xy[1] + step / 2, half_xy[1], step)
        gx, gy = np.meshgrid(xs, ys, indexing="ij")
        top = np.column_stack([gx.ravel(), gy.ravel(), np.zeros(gx.size)])
        depths = np.arange(-step / 2, -float(phantom.box_size_m[2]), -step)
        depth = np.column_stack([np.zeros_like(depths), np.zeros_like(depths), depths])
        labels = phantom.labels_grid(top, depth)
        organ = np.any(labels >= 2, axis=1)  # 0 air, 1 the block's wax: anything else is the organ
        if not np.any(organ):
            raise SonographerError(f"phantom {phantom.name} shows no organ in top view")
        points = top[organ, :2]
        lo, hi = points.min(axis=0) - step / 2, points.max(axis=0) + step / 2
        half = (hi - lo) / 2
        return Footprint((lo + hi) / 2, np.array([1.0, 0.0]), float(half[0]), float(half[1]), points)
    raise SonographerError(f"phantom {phantom.name} ({phantom.kind}) has no target for an operator region")


def _along_room_m(config: OperatorRegionConfig, half_across_m: float) -> float:
    """Room added along the region's first edge beyond a footprint ``half_across_m`` wide: the worst
    offset, the worst turn of the footprint's side edges and the margin, m."""
    return ((config.position_error_mm + config.margin_mm) * 1e-3
            + half_across_m * math.sin(math.radians(config.yaw_error_deg)))


def _worst_error_m(config: OperatorRegionConfig, reach_m: float) -> float:
    """Largest displacement of a point ``reach_m`` from the region's centre under the worst draw, m."""
    return config.position_error_mm * 1e-3 + 2 * reach_m * math.sin(math.radians(config.yaw_error_deg) / 2)


def operator_region_Ph(phantom, seed: int = 0, config: OperatorRegionConfig | None = None) -> np.ndarray:
    """(3, 3) scan region points ``P1, P2, P3`` on the top surface of ``phantom``, phantom frame Ph, metres.

    ``P2`` is the shared corner; ``P2 -> P1`` runs along the footprint's axis (the vessel's line, x_Ph for
    organs) and ``P2 -> P3`` across it.  The region is the footprint grown by the operator's worst error
    and ``margin_mm``, then moved and turned by one draw of the operator's error from ``seed``.

    Raises:
        SonographerError: a phantom without a target, bad settings, or a region that cannot hold the
            target and keep the other vessel out (the error settings are too large for this phantom).
    """
    config = config or OperatorRegionConfig()
    config.validate()
    fp = target_footprint(phantom, config)
    half_along = fp.half_along + _along_room_m(config, fp.half_across)
    reach = math.hypot(fp.half_along, fp.half_across)
    half_across = fp.half_across + _worst_error_m(config, reach) + config.margin_mm * 1e-3
    if fp.half_across_limit < half_across:
        half_across = fp.half_across_limit
        if half_across < fp.half_across + _worst_error_m(config, reach):
            raise SonographerError(
                f"phantom {phantom.name}: no operator region holds the target and keeps the other vessel out "
                f"with a {config.position_error_mm:g} mm / {config.yaw_error_deg:g} deg operator error")
    rng = np.random.default_rng([int(seed) & 0xFFFFFFFF, 7310])
    radius = config.position_error_mm * 1e-3 * math.sqrt(rng.uniform())
    angle = rng.uniform(0.0, 2 * math.pi)
    yaw = math.radians(config.yaw_error_deg) * rng.uniform(-1.0, 1.0)
    center = fp.center + radius * np.array([math.cos(angle), math.sin(angle)])
    c, s = math.cos(yaw), math.sin(yaw)
    axis = np.array([[c, -s], [s, c]]) @ fp.axis
    normal = np.array([-axis[1], axis[0]])
    corners = np.array([center + half_along * axis - half_across * normal,
                        center - half_along * axis - half_across * normal,
                        center - half_along * axis + half_across * normal])
    half_xy = np.asarray(phantom.box_size_m, dtype=float)[:2] / 2 - config.edge_clearance_mm * 1e-3
    fourth = corners[0] + corners[2] - corners[1]
    if np.any(np.abs(np.vstack([corners, fourth])) > half_xy + 1e-9):
        raise SonographerError(f"phantom {phantom.name}: the operator region leaves the top face "
                               f"(less {config.edge_clearance_mm:g} mm)")
    return np.column_stack([corners, np.zeros(3)])


def region_contains(points_Ph: np.ndarray, xy: np.ndarray, tolerance_m: float = 0.0) -> np.ndarray:
    """True (K,) where top-view points ``xy`` (K, 2), metres, lie in the parallelogram ``P1, P2, P3``
    (``points_Ph`` (3, 2 or 3) in Ph), grown by ``tolerance_m`` along both edge directions."""
    p = np.asarray(points_Ph, dtype=float)[:, :2]
    e1, e3 = p[0] - p[1], p[2] - p[1]
    A = np.column_stack([e1, e3])
    ab = np.linalg.solve(A, (np.asarray(xy, dtype=float).reshape(-1, 2) - p[1]).T).T
    tol = np.array([tolerance_m / np.linalg.norm(e1), tolerance_m / np.linalg.norm(e3)])
    return np.all((ab >= -tol) & (ab <= 1 + tol), axis=1)


def region_mm(points_Ph: np.ndarray) -> list[list[float]]:
    """``[[x, y], [x, y], [x, y]]`` in mm (the scenario's ``scan.region_mm``) of three points in Ph, metres."""
    return [[round(float(p[0]) * 1e3, 3), round(float(p[1]) * 1e3, 3)] for p in np.asarray(points_Ph)[:, :2]]
