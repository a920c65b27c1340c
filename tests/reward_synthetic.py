"""Test helper: tiny synthetic "vessel" demonstrations (no B-mode simulator needed).

A dark cylinder of radius 3 mm, 20 mm deep, runs along x of the target frame T.  Each image (rows x cols
pixels, 20 mm deep, 37.5 mm wide) is the probe's x-z plane at its pose, with seeded speckle-like noise;
pixels inside the cylinder are dark.  ``gain`` scales brightness (a stand-in for another gain setting).
"""

import numpy as np

from sonographer.demos.expert import ExpertConfig, plan_demonstration
from sonographer.geometry import ImageGeometry, probe_pose_from_vector
from sonographer.models.datasets import Demonstration

TARGET = probe_pose_from_vector(0.0, 0.0, 0.0)


def render(X_TI: np.ndarray, geometry: ImageGeometry, rng: np.random.Generator, depth_m: float = 0.012,
           radius_m: float = 0.003, gain: float = 1.0) -> np.ndarray:
    p = geometry.pixel_centers_in(X_TI)  # in T, z up (out of the tissue)
    dist = np.hypot(p[..., 1], p[..., 2] + depth_m)
    tissue = 150.0 * rng.rayleigh(0.8, size=dist.shape)
    image = np.where(dist < radius_m, 15.0, tissue) * gain
    return np.clip(image, 0, 255).astype(np.uint8)


def make_demos(count: int, seed: int = 0, rows: int = 32, cols: int = 32, phantom: str = "synthetic",
               gain: float = 1.0, depth_m: float = 0.012, off_target=()):
    geometry = ImageGeometry(depth_m=0.020, rows=rows, cols=cols)
    config = ExpertConfig(rate_hz=10.0, hold_s=0.5)
    demos = []
    for k in range(count):
        plan = plan_demonstration(TARGET, "line", seed=seed * 1000 + k, config=config, off_target=k in off_target)
        rng = np.random.default_rng(seed * 7919 + k)
        frames = np.stack([render(X, geometry, rng, depth_m=depth_m, gain=gain) for X in plan.X_PhI])
        demos.append(Demonstration(name=f"{phantom}_{k:02d}", path=None, frames=frames, X_RefI=plan.X_PhI,
                                   timestamps_s=plan.timestamps_s, contact_force_N=plan.contact_force_N,
                                   phantom=phantom))
    return demos
