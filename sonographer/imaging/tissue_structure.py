"""Tissue structure of the scanner formation: smooth heterogeneity, rough boundaries, organ texture.

Used only by :mod:`sonographer.imaging.scanner` (presets with scanner settings), so the legacy images of
every phantom stay as they were.  Everything here is fixed in the phantom frame Ph (from the phantom's
texture seed), so a tissue point looks the same from every probe pose:

- :class:`SmoothField`: a periodic, smooth 3-D Gaussian random field in Ph (two channels: scatterer
  density modulation in dB and boundary displacement), sampled on a coarse grid of the acoustic image
  and interpolated up;
- :func:`organ_structure_db`: echogenicity changes inside organs, in dB per acoustic sample: medullary
  pyramids separated by cortex-bright columns in the kidney's medulla, layered fibre texture in the
  heart's myocardium.

Units: metres inside; dB where named.
"""

from __future__ import annotations

from functools import lru_cache

import cv2
import numpy as np
from scipy import ndimage

from sonographer.imaging.phantoms import GridPoints, HeartPhantom, KidneyPhantom, Phantom


@lru_cache(maxsize=8)
def _smooth_tile(seed: int, channels: int, n: int = 32) -> np.ndarray:
    """Periodic smooth Gaussian random tile float32 (channels, n, n, n), unit RMS, correlation ~2 voxels."""
    rng = np.random.default_rng([int(seed), 0x57A7])
    out = np.empty((channels, n, n, n), dtype=np.float32)
    for c in range(channels):
        f = ndimage.gaussian_filter(rng.standard_normal((n, n, n)), 1.5, mode="wrap")
        out[c] = f / f.std()
    out.setflags(write=False)
    return out


class SmoothField:
    """A smooth periodic random field fixed in Ph, sampled on an acoustic image.

    Args:
        seed: field seed (the phantom's texture seed).
        length_m: correlation length (about 2 voxels of the 32^3 tile span this), metres.
        channels: number of independent channels.
        coarse_step: (samples, lines) step of the coarse sampling grid.
    """

    def __init__(self, seed: int, length_m: float, channels: int = 2, coarse_step: tuple[int, int] = (8, 4)) -> None:
        self.tile = _smooth_tile(int(seed), int(channels))
        self.voxel_m = float(length_m) / 2.0
        self.coarse_step = coarse_step

    def sample(self, P_r: np.ndarray, P_c: np.ndarray) -> np.ndarray:
        """Field values float32 (channels, samples, lines) at the points ``P_r[i] + P_c[j]`` (metres, Ph)."""
        si, sj = self.coarse_step
        rows, cols = P_r.shape[0], P_c.shape[0]
        ri = np.unique(np.r_[np.arange(0, rows, si), rows - 1])
        cj = np.unique(np.r_[np.arange(0, cols, sj), cols - 1])
        pts = (P_r[ri, None, :] + P_c[None, cj, :]).reshape(-1, 3) / self.voxel_m   # voxel units
        coords = pts.T[::-1]   # (z, y, x) order of the tile axes
        out = np.empty((self.tile.shape[0], rows, cols), dtype=np.float32)
        for c in range(self.tile.shape[0]):
            coarse = ndimage.map_coordinates(self.tile[c], coords, order=1, mode="grid-wrap")
            coarse = coarse.reshape(ri.size, cj.size).astype(np.float32)
            out[c] = cv2.resize(coarse, (cols, rows), interpolation=cv2.INTER_LINEAR)
        return out


def _fibonacci_directions(n: int, seed: int) -> np.ndarray:
    """``n`` nearly evenly spread unit vectors (n, 3), rotated by a seeded random rotation."""
    k = np.arange(n) + 0.5
    phi = np.arccos(1 - 2 * k / n)
    theta = np.pi * (1 + 5 ** 0.5) * k
    d = np.stack([np.cos(theta) * np.sin(phi), np.sin(theta) * np.sin(phi), np.cos(phi)], axis=1)
    q, _ = np.linalg.qr(np.random.default_rng([int(seed), 0x9E7]).standard_normal((3, 3)))
    return d @ q.T


PYRAMIDS = 12
"""Medullary pyramids per kidney (a lamb kidney is unipyramidal-to-few; a human one has 8-18)."""


def organ_structure_db(phantom: Phantom, P_r: np.ndarray, P_c: np.ndarray, labels: np.ndarray,
                       noise: np.ndarray) -> np.ndarray | None:
    """Echogenicity change (dB, float32 (samples, lines)) from the organ's inner structure, or None.

    Kidney: the medulla splits into ``PYRAMIDS`` hypoechoic pyramids around the sinus, separated by
    columns as bright as the cortex (the medulla's echogenicity is raised to the cortex's there, over
    a soft 20 % margin); the sinus fat gets lobular brightness (+3 dB x the smooth field).  Heart: the
    myocardium gets layered fibre texture, +-2.5 dB bands 0.9 mm apart around the long axis whose phase
    wanders with the smooth field.  ``noise`` (samples, lines) is one channel of the smooth field.
    """
    if isinstance(phantom, KidneyPhantom):
        medulla, sinus, cortex = (phantom.tissue_index(n) for n in ("medulla", "sinus", "cortex"))
        is_med = labels == medulla
        out = np.zeros(labels.shape, dtype=np.float32)
        if is_med.any():
            X = phantom.X_PhO()
            x, y, z = GridPoints(P_r, P_c).components(X[:3, :3], X[:3, 3])
            a = np.asarray(phantom.semi_axes_m, dtype=np.float32)
            u = np.stack([x[is_med] / a[0], y[is_med] / a[1], z[is_med] / a[2]])
            u /= np.maximum(np.linalg.norm(u, axis=0), 1e-6)
            cos_max = (_fibonacci_directions(PYRAMIDS, phantom.texture.seed).astype(np.float32) @ u).max(axis=0)
            cos_edge = np.float32(np.cos(0.8 * np.sqrt(4 * np.pi / PYRAMIDS) / 2))
            column = np.clip((cos_edge - cos_max) / np.float32(0.2 * (1 - cos_edge)) + 0.5, 0.0, 1.0)
            lift = np.float32(phantom.tissues[cortex].echogenicity_db - phantom.tissues[medulla].echogenicity_db)
            out[is_med] = lift * column
        is_sinus = labels == sinus
        out[is_sinus] += np.float32(3.0) * noise[is_sinus]
        return out
    if isinstance(phantom, HeartPhantom):
        myo = labels == phantom.tissue_index("myocardium")
        if not myo.any():
            return None
        X = phantom.X_PhO()
        _, y, z = GridPoints(P_r, P_c).components(X[:3, :3], X[:3, 3])
        rho = np.sqrt(y[myo] ** 2 + (z[myo] / np.float32(phantom.vertical_scale)) ** 2)
        out = np.zeros(labels.shape, dtype=np.float32)
        out[myo] = np.float32(2.5) * np.cos(np.float32(2 * np.pi / 0.9e-3) * rho + np.float32(2.0) * noise[myo])
        return out
    return None
