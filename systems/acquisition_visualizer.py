"""Meshcat drawing of the acquisition loop: the sweep path, the candidate poses coloured by reward and
the chosen plane.  (The live B-mode image on the probe plane is drawn by the station's
UsImageSynthesizer when the station gets the Meshcat.)

Publish-only (no state): what it draws lives in Meshcat under ``/acquisition``.
"""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import Box, Rgba
from pydrake.math import RigidTransform
from pydrake.perception import BaseField, Fields, PointCloud
from pydrake.systems.framework import LeafSystem

from sonographer.geometry import ImageGeometry
from sonographer.planning.scan_path import ScanPath

PREFIX = "/acquisition"


def reward_colors(values: np.ndarray) -> np.ndarray:
    """(3, N) RGB in [0, 1] for rewards (N,): a blue -> yellow ramp over the values' range."""
    v = np.asarray(values, float)
    lo, hi = float(np.min(v)), float(np.max(v))
    s = (v - lo) / (hi - lo) if hi > lo else np.ones_like(v)
    blue, yellow = np.array([0.15, 0.2, 0.8]), np.array([1.0, 0.9, 0.1])
    return (blue[:, None] * (1 - s) + yellow[:, None] * s)


class AcquisitionVisualizer(LeafSystem):
    """Draws the acquisition into Meshcat.

    .. code-block:: yaml

        name: AcquisitionVisualizer
        input_ports:
        - coarse_ready   # (1,)
        - coarse_result  # abstract CoarseResult (or None)

    Args:
        meshcat: the Meshcat instance.
        path_W: the sweep path (drawn as a line at the surface).
        geometry: live image geometry (for the chosen plane's size).
        publish_period_s: how often the planner's readiness is checked, s.
        n_candidates: how many of the best candidate (x, y) positions to draw.
    """

    def __init__(self, meshcat, path_W: ScanPath, geometry: ImageGeometry, publish_period_s: float = 0.2,
                 n_candidates: int = 400):
        super().__init__()
        self._meshcat, self._path, self._geometry, self._n = meshcat, path_W, geometry, n_candidates
        self._drawn_plan = False
        self.DeclareVectorInputPort("coarse_ready", 1)
        self.DeclareAbstractInputPort("coarse_result", AbstractValue.Make(None))
        self.DeclarePeriodicPublishEvent(max(publish_period_s, 0.1), 0.0, self._publish)
        self.DeclareInitializationPublishEvent(self._draw_path)

    def _draw_path(self, context) -> None:
        pts = self._path.waypoints().T
        self._meshcat.SetLine(f"{PREFIX}/sweep_path", pts, 3.0, Rgba(0.1, 0.8, 0.2, 1.0))
        self._drawn_plan = False

    def _publish(self, context) -> None:
        if not self._drawn_plan and self.GetInputPort("coarse_ready").Eval(context)[0] > 0.5:
            self._draw_plan(context)
            self._drawn_plan = True

    def _draw_plan(self, context) -> None:
        result = self.GetInputPort("coarse_result").Eval(context)
        if result is None:
            return
        # Best smoothed reward of each (x, y) over the orientations.
        best_xy = np.nanmax(np.where(result.grid.valid, result.smoothed, -np.inf), axis=(2, 3))
        ij = np.argwhere(np.isfinite(best_xy))
        values = best_xy[tuple(ij.T)]
        order = np.argsort(-values)[: self._n]
        ij, values = ij[order], values[order]
        cloud = PointCloud(len(values), Fields(BaseField.kXYZs | BaseField.kRGBs))
        xyz = np.stack([result.grid.xs[ij[:, 0]], result.grid.ys[ij[:, 1]],
                        np.full(len(values), result.grid.surface_z_m + 0.002)])
        cloud.mutable_xyzs()[:] = xyz
        cloud.mutable_rgbs()[:] = np.clip(reward_colors(values) * 255, 0, 255).astype(np.uint8)
        self._meshcat.SetObject(f"{PREFIX}/candidates", cloud, point_size=0.003)
        g = self._geometry
        self._meshcat.SetObject(f"{PREFIX}/chosen_plane", Box(g.width_m, 0.0008, g.depth_m), Rgba(1.0, 0.3, 0.1, 0.5))
        X_plane = result.pose.copy()
        X_plane[:3, 3] = result.pose[:3, 3] + result.pose[:3, 2] * g.depth_m / 2
        self._meshcat.SetTransform(f"{PREFIX}/chosen_plane", RigidTransform(X_plane))
