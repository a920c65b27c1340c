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

import os
from dataclasses import dataclass, field
from pathlib import Path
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


# ----------------------------------------------------------------------------------------------- files
def write_volume(volume: Volume, path: str | os.PathLike, compress: bool = True,
                 inputs: tuple[str | os.PathLike, ...] = ()) -> Path:
    """Writes ``volume`` as ``.mha`` (MetaImage) or ``.nrrd``, origin and spacing in mm, atomically.

    Both open in 3D Slicer and SimpleITK at the right place: the grid axes are the reference frame's
    axes (identity direction; MetaImage ``AnatomicalOrientation = RAI``, NRRD
    ``space: left-posterior-superior``, the LPS convention both use).  ``inputs`` are paths the output
    must not overwrite.  The ``covered`` mask is not stored; :func:`read_volume` rebuilds it as
    ``data > 0``.
    """
    from sonographer.reporting import check_output_path
    from sonographer.tracked import fileio

    path = check_output_path(path, inputs)
    kind = fileio.file_kind(path)
    origin_mm = volume.origin_m * 1000.0
    spacing_mm = volume.spacing_m * 1000.0
    if kind == "mha":
        return fileio.write_metaimage(path, volume.data, spacing=tuple(spacing_mm), offset=tuple(origin_mm),
                                      fields={"ElementNumberOfChannels": "1"}, compress=compress,
                                      kinds="domain domain domain")
    directions = " ".join("(" + ",".join(fileio.format_number(spacing_mm[i] if i == j else 0.0) for j in range(3)) + ")"
                          for i in range(3))
    fields = {"space": "left-posterior-superior", "space directions": directions,
              "kinds": "domain domain domain",
              "space origin": "(" + ",".join(fileio.format_number(v) for v in origin_mm) + ")"}
    return fileio.write_nrrd(path, volume.data, fields=fields, compress=compress)


def _parse_vector(path: Path, text: str) -> list[float]:
    try:
        return [float(v) for v in text.replace("(", " ").replace(")", " ").replace(",", " ").split()]
    except ValueError:
        raise DataError(f"{path}: cannot parse numbers from {text!r}") from None


def write_covered_mask(volume: Volume, path: str | os.PathLike, inputs: tuple[str | os.PathLike, ...] = ()) -> Path:
    """Writes ``volume.covered`` as a uint8 label volume (1 = covered) on the same grid (.mha/.nrrd)."""
    mask = Volume(data=volume.covered.astype(np.uint8), origin_m=volume.origin_m, spacing_m=volume.spacing_m)
    return write_volume(mask, path, inputs=inputs)


def read_volume(path: str | os.PathLike, mask_path: str | os.PathLike | None = None) -> Volume:
    """Reads an axis-aligned 3-D ``.mha``/``.mhd``/``.nrrd`` volume (mm in the file, metres in the result).

    ``covered`` is read from ``mask_path`` (a label volume from :func:`write_covered_mask`, non-zero =
    covered, same grid) when given, else ``data > 0``.  Raises :class:`DataError` for a file that is not
    3-D or not axis-aligned, or a mask on another grid.
    """
    volume = _read_volume(Path(path))
    if mask_path is not None:
        mask = _read_volume(Path(mask_path))
        if mask.data.shape != volume.data.shape or not np.allclose(mask.origin_m, volume.origin_m, atol=1e-9) \
                or not np.allclose(mask.spacing_m, volume.spacing_m, rtol=1e-9):
            raise DataError(f"{mask_path}: mask grid {mask.shape_xyz} differs from the volume's {volume.shape_xyz}")
        volume.covered = mask.data != 0
    return volume


def _read_volume(path: Path) -> Volume:
    from sonographer.tracked import fileio

    if fileio.file_kind(path) == "mha":
        header, data = fileio.read_metaimage(path)
        if data.ndim != 3:
            raise DataError(f"{path}: expected a 3-D volume, got {data.ndim}-D data")
        spacing = _parse_vector(path, header.get("ElementSpacing", "1 1 1"))
        origin = _parse_vector(path, header.get("Offset", header.get("Origin", header.get("Position", "0 0 0"))))
        direction = _parse_vector(path, header.get("TransformMatrix", "1 0 0 0 1 0 0 0 1"))
        if len(direction) != 9 or not np.allclose(np.reshape(direction, (3, 3)), np.eye(3), atol=1e-9):
            raise DataError(f"{path}: volume axes are rotated (TransformMatrix {direction}); only "
                            "axis-aligned volumes are supported")
    else:
        fields, _, data = fileio.read_nrrd(path)
        if data.ndim != 3:
            raise DataError(f"{path}: expected a 3-D volume, got {data.ndim}-D data")
        if "space directions" in fields:
            directions = np.reshape(_parse_vector(path, fields["space directions"]), (-1, 3))
        elif "spacings" in fields:  # a NRRD without a world space gives per-axis spacings
            directions = np.diag(_parse_vector(path, fields["spacings"]))
        else:
            directions = np.eye(3)
        if directions.shape != (3, 3) or not np.allclose(directions, np.diag(np.diag(directions)), atol=1e-12) \
                or np.any(np.diag(directions) <= 0):
            raise DataError(f"{path}: volume axes are not axis-aligned with positive spacing "
                            f"(space directions {fields.get('space directions')!r})")
        spacing = list(np.diag(directions))
        origin = _parse_vector(path, fields.get("space origin", "(0,0,0)"))
    if len(spacing) != 3 or len(origin) != 3:
        raise DataError(f"{path}: spacing {spacing} / origin {origin} must have 3 values")
    return Volume(data=data, origin_m=np.asarray(origin) / 1000.0, spacing_m=np.asarray(spacing) / 1000.0,
                  metadata={"source": str(path)})


def compare_volumes(a: Volume, b: Volume, tolerance: int = 2) -> dict[str, Any]:
    """Voxel-by-voxel agreement of two volumes on the same grid (the PLUS/IGSIO test measures).

    Returns a dict with ``same_grid`` and, where the sizes match, ``identical_fraction``,
    ``within_tolerance_fraction`` (|a - b| <= ``tolerance`` grey levels), the same two over the voxels
    non-zero in either volume (``nonempty_*``), ``max_abs_difference``, ``mean_abs_difference``,
    and the grid offsets ``origin_difference_mm`` / ``spacing_difference_mm``.
    """
    report: dict[str, Any] = {
        "size_a": list(a.shape_xyz), "size_b": list(b.shape_xyz),
        "origin_difference_mm": ((b.origin_m - a.origin_m) * 1000.0).tolist(),
        "spacing_difference_mm": ((b.spacing_m - a.spacing_m) * 1000.0).tolist(),
        "tolerance_grey_levels": int(tolerance),
    }
    report["same_grid"] = bool(a.data.shape == b.data.shape)
    if not report["same_grid"]:
        return report
    diff = np.abs(a.data.astype(np.int64) - b.data.astype(np.int64))
    nonempty = (a.data != 0) | (b.data != 0)
    report.update({
        "voxels": int(diff.size),
        "identical_fraction": float(np.mean(diff == 0)),
        "within_tolerance_fraction": float(np.mean(diff <= tolerance)),
        "nonempty_voxels": int(nonempty.sum()),
        "nonempty_identical_fraction": float(np.mean(diff[nonempty] == 0)) if nonempty.any() else 1.0,
        "nonempty_within_tolerance_fraction": float(np.mean(diff[nonempty] <= tolerance)) if nonempty.any() else 1.0,
        "max_abs_difference": int(diff.max()) if diff.size else 0,
        "mean_abs_difference": float(diff.mean()) if diff.size else 0.0,
    })
    return report
