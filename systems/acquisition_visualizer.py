"""Meshcat drawing of the acquisition loop: sweep path, candidate poses coloured by reward, the chosen
plane and the live B-mode image on the probe's imaging plane.

Publish-only (no state): what it draws lives in Meshcat under ``/acquisition``.  The live image is a
vertex-coloured triangle mesh on the imaging plane (down-sampled to ``image_grid`` vertices a side);
Meshcat recordings keep transforms only, so the image is not animated in an HTML replay (the B-mode
video of ``sonographer scan`` has it).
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


def image_plane_mesh(X_WI: np.ndarray, geometry: ImageGeometry, image: np.ndarray, grid: int = 40):
    """Vertices (3, grid^2) in W, triangles (3, 2 (grid-1)^2) and vertex colours (3, grid^2) of an image
    drawn on its imaging plane."""
    rows, cols = image.shape
    r = np.linspace(0, rows - 1, grid)
    cidx = np.linspace(0, cols - 1, grid)
    grey = image[np.rint(r).astype(int)][:, np.rint(cidx).astype(int)].astype(float) / 255.0
    x = (cidx + 0.5) * geometry.dx - geometry.width_m / 2
    z = (r + 0.5) * geometry.dz
    Xg, Zg = np.meshgrid(x, z)
    p_I = np.stack([Xg.ravel(), np.zeros(Xg.size), Zg.ravel()])
    p_W = X_WI[:3, :3] @ p_I + X_WI[:3, 3:4]
    idx = np.arange(grid * grid).reshape(grid, grid)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel()
    faces = np.concatenate([np.stack([a, b, d]), np.stack([a, d, c])], axis=1)
    colors = np.repeat(grey.ravel()[None, :], 3, axis=0)
    return p_W, faces.astype(np.int32), colors


class AcquisitionVisualizer(LeafSystem):
    """Draws the acquisition into Meshcat.

    .. code-block:: yaml

        name: AcquisitionVisualizer
        input_ports:
        - bmode_image    # abstract np.uint8 (rows, cols)
        - X_WI           # abstract RigidTransform
        - coarse_ready   # (1,)
        - coarse_result  # abstract CoarseResult (or None)

    Args:
        meshcat: the Meshcat instance.
        path_W: the sweep path (drawn as a line at the surface).
        geometry: live image geometry (for the plane).
        publish_period_s: how often the live image is redrawn, s.
        n_candidates: how many of the best candidate (x, y) positions to draw.
    """

    def __init__(self, meshcat, path_W: ScanPath, geometry: ImageGeometry, publish_period_s: float = 0.2,
                 n_candidates: int = 400):
        super().__init__()
        self._meshcat, self._path, self._geometry, self._n = meshcat, path_W, geometry, n_candidates
        self._drawn_plan = False
        self.DeclareAbstractInputPort("bmode_image", AbstractValue.Make(np.zeros((1, 1), np.uint8)))
        self.DeclareAbstractInputPort("X_WI", AbstractValue.Make(RigidTransform()))
        self.DeclareVectorInputPort("coarse_ready", 1)
        self.DeclareAbstractInputPort("coarse_result", AbstractValue.Make(None))
        self.DeclarePeriodicPublishEvent(max(publish_period_s, 0.1), 0.0, self._publish)
        self.DeclareInitializationPublishEvent(self._draw_path)

    def _draw_path(self, context) -> None:
        pts = self._path.waypoints().T
        self._meshcat.SetLine(f"{PREFIX}/sweep_path", pts, 3.0, Rgba(0.1, 0.8, 0.2, 1.0))
        self._drawn_plan = False

    def _publish(self, context) -> None:
        image = np.asarray(self.GetInputPort("bmode_image").Eval(context))
        X_WI = self.GetInputPort("X_WI").Eval(context).GetAsMatrix4()
        if image.ndim == 2 and image.shape[0] > 1:
            v, f, col = image_plane_mesh(X_WI, self._geometry, image)
            self._meshcat.SetTriangleColorMesh(f"{PREFIX}/live_bmode", v, f, col)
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
