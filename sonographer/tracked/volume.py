"""A compounded 3-D ultrasound volume on an axis-aligned regular grid in a reference frame.

The grid lives in a reference frame ``Ref`` (the phantom frame Ph, the world W, or a PLUS
``Reference`` coordinate system).  Voxel ``(i, j, k)`` (x, y, z indices) has its centre at

    p_RefV = origin_m + (i * dx, j * dy, k * dz)        metres

and is stored at ``data[k, j, i]`` (the order of ``SimpleITK.GetArrayFromImage``).  The grid axes are
the axes of ``Ref`` (no rotation).  ``covered[k, j, i]`` is True where the voxel received image data
(directly or by hole filling); uncovered voxels hold 0 in ``data``.

The paper's 2-D projection mask ``M_v`` is the x-y footprint of the covered region:
:meth:`Volume.projection_mask` collapses ``covered`` along z.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from sonographer.errors import DataError


@dataclass(frozen=True)
class ProjectionMask:
    """The x-y footprint of a volume's covered voxels (the paper's ``M_v``).

    Attributes:
        mask: bool (ny, nx), indexed ``[j, i]``; True where any voxel of column (i, j) is covered.
        origin_m: (2,) x, y of the centre of cell (0, 0) in the reference frame, metres.
        spacing_m: (2,) (dx, dy) cell size, metres.
    """

    mask: np.ndarray
    origin_m: np.ndarray
    spacing_m: np.ndarray

    def contains(self, p_xy: np.ndarray) -> np.ndarray:
        """True for each x-y point (shape (..., 2), metres, reference frame) that falls in a masked cell.

        A point maps to the cell whose centre is nearest; points outside the grid are False.
        """
        p = np.asarray(p_xy, dtype=float)
        ij = np.rint((p - self.origin_m) / self.spacing_m).astype(np.int64)
        ny, nx = self.mask.shape
        inside = (ij[..., 0] >= 0) & (ij[..., 0] < nx) & (ij[..., 1] >= 0) & (ij[..., 1] < ny)
        out = np.zeros(p.shape[:-1], dtype=bool)
        out[inside] = self.mask[ij[..., 1][inside], ij[..., 0][inside]]
        return out


@dataclass
class Volume:
    """An axis-aligned scalar volume in a reference frame, SI units.

    Attributes:
        data: (nz, ny, nx) array indexed ``[k, j, i]`` = [z, y, x] (uint8 for B-mode volumes; float
            arrays are allowed for intermediate results).
        origin_m: (3,) centre of voxel (0, 0, 0) in the reference frame (x, y, z), metres.
        spacing_m: (3,) voxel size (dx, dy, dz), metres, all > 0.
        covered: bool, same shape as ``data``: True where the voxel received data.  Defaults to
            ``data > 0`` when not given.
        metadata: free-form provenance (source file, compounding settings, ...), JSON-serialisable.
    """

    data: np.ndarray
    origin_m: np.ndarray
    spacing_m: np.ndarray
    covered: np.ndarray | None = None
    metadata: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.data = np.asarray(self.data)
        if self.data.ndim != 3:
            raise DataError(f"volume data must be 3-D [z, y, x], got shape {self.data.shape}")
        self.origin_m = np.asarray(self.origin_m, dtype=float).reshape(3)
        self.spacing_m = np.asarray(self.spacing_m, dtype=float).reshape(3)
        if not np.all(np.isfinite(self.origin_m)):
            raise DataError(f"volume origin must be finite, got {self.origin_m}")
        if not np.all(np.isfinite(self.spacing_m)) or np.any(self.spacing_m <= 0):
            raise DataError(f"volume spacing must be positive, got {self.spacing_m}")
        if self.covered is None:
            self.covered = self.data > 0
        else:
            self.covered = np.asarray(self.covered, dtype=bool)
            if self.covered.shape != self.data.shape:
                raise DataError(f"covered mask shape {self.covered.shape} differs from data shape "
                                f"{self.data.shape}")

    @property
    def shape_xyz(self) -> tuple[int, int, int]:
        """Grid size as (nx, ny, nz)."""
        nz, ny, nx = self.data.shape
        return nx, ny, nz

    @property
    def extent_m(self) -> np.ndarray:
        """(2, 3): the first and last voxel centres in the reference frame, metres."""
        last = self.origin_m + (np.array(self.shape_xyz) - 1) * self.spacing_m
        return np.stack([self.origin_m, last])

    def index_to_point(self, ijk: np.ndarray) -> np.ndarray:
        """Reference-frame points (..., 3), metres, of (fractional) voxel indices (..., 3) as (i, j, k)."""
        return self.origin_m + np.asarray(ijk, dtype=float) * self.spacing_m

    def point_to_index(self, p_Ref: np.ndarray) -> np.ndarray:
        """Fractional voxel indices (..., 3) as (i, j, k) of reference-frame points (..., 3), metres."""
        return (np.asarray(p_Ref, dtype=float) - self.origin_m) / self.spacing_m

    def projection_mask(self) -> ProjectionMask:
        """The x-y footprint of the covered voxels (``M_v``): covered anywhere along z."""
        return ProjectionMask(mask=self.covered.any(axis=0), origin_m=self.origin_m[:2].copy(),
                              spacing_m=self.spacing_m[:2].copy())

    def covered_fraction(self) -> float:
        """Fraction of voxels that received data."""
        return float(self.covered.mean()) if self.covered.size else 0.0
