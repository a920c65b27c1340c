"""Virtual slices of a compounded volume for a batch of probe poses, and the footprint-in-mask test.

:func:`slice_volume` returns the images a probe would see in a 3-D volume (trilinear interpolation)
on the same pixel grid as the live synthesizer (:class:`~sonographer.geometry.ImageGeometry`).  Two
exact paths:

- **vertical planes** (beam z_I along -z of the reference frame, long axis horizontal: the coarse
  planner's (x, y, yaw) slices): trilinear interpolation factorises into bilinear interpolation of
  4 voxel columns per image column and linear interpolation along z per image row, a few hundred
  microseconds per 256 x 256 image;
- **any other plane**: full trilinear interpolation with precomputed index arithmetic in numpy, run
  down the beam on the same z-contiguous copy.

Pixels outside the volume's grid (or between its last voxel centres and the border) read
``fill_value``.
"""

from __future__ import annotations

import numpy as np

from sonographer.errors import DataError, SonographerError
from sonographer.geometry import PROBE_WIDTH_M, ImageGeometry
from sonographer.tracked.volume import ProjectionMask, Volume


def _check_volume(volume: Volume) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    data = np.asarray(volume.data)
    if data.ndim != 3 or min(data.shape) < 2:
        raise DataError(f"volume data must be 3-D [z, y, x] with at least 2 voxels per axis, got shape {data.shape}")
    spacing = np.asarray(volume.spacing_m, dtype=float)
    origin = np.asarray(volume.origin_m, dtype=float)
    if spacing.shape != (3,) or not np.all(np.isfinite(spacing)) or np.any(spacing <= 0):
        raise DataError(f"volume spacing must be 3 positive finite values (dx, dy, dz) in metres, got {spacing}")
    if origin.shape != (3,) or not np.all(np.isfinite(origin)):
        raise DataError(f"volume origin must be 3 finite values in metres, got {origin}")
    if np.max(spacing) / np.min(spacing) > 100 or np.max(spacing) > 0.05:
        raise DataError(f"volume spacing {spacing} m is inconsistent (over 5 cm or anisotropy over 100x); "
                        "spacing must be in metres")
    return data, origin, spacing


def _check_poses(X_RefI: np.ndarray) -> tuple[np.ndarray, bool]:
    X = np.asarray(X_RefI, dtype=float)
    single = X.ndim == 2
    if single:
        X = X[None]
    if X.ndim != 3 or X.shape[1:] != (4, 4) or not np.all(np.isfinite(X)):
        raise SonographerError(f"probe poses must be finite 4 x 4 transforms, shape (N, 4, 4); got {np.shape(X_RefI)}")
    return X, single


class VolumeSlicer:
    """Slices one volume many times: keeps a copy of the data with z contiguous ([j, i, k]) so that the
    vertical-plane path reads whole voxel columns.  Build it once per volume (a copy of the data) and
    call :meth:`slice` for every batch of poses.

    Args:
        volume: the volume, in a reference frame Ref (origin and spacing in metres).
    """

    def __init__(self, volume: Volume) -> None:
        data, self.origin, self.spacing = _check_volume(volume)
        self.data = data if data.dtype in (np.uint8, np.float32) else data.astype(np.float32)
        self.columns = np.ascontiguousarray(np.moveaxis(self.data, 0, -1))  # [j, i, k]

    def slice(self, X_RefI: np.ndarray, geometry: ImageGeometry, fill_value: float = 0.0,
              dtype: type = np.float32) -> np.ndarray:
        """Trilinear slices on the image planes of ``X_RefI`` ((4, 4) or (N, 4, 4)); see :func:`slice_volume`."""
        X, single = _check_poses(X_RefI)
        out = np.empty((X.shape[0], geometry.rows, geometry.cols), dtype=np.float32)
        x_c = (np.arange(geometry.cols) + 0.5) * geometry.dx - geometry.width_m / 2
        z_r = (np.arange(geometry.rows) + 0.5) * geometry.dz
        for n, Xn in enumerate(X):
            ex, ez, p0 = Xn[:3, 0], Xn[:3, 2], Xn[:3, 3]
            if abs(ex[2]) < 1e-9 and abs(ez[0]) < 1e-9 and abs(ez[1]) < 1e-9:
                out[n] = _slice_vertical(self.columns, self.origin, self.spacing, p0, ex, ez[2], x_c, z_r,
                                         fill_value)
            else:
                out[n] = _slice_general(self.columns, self.origin, self.spacing, p0, ex, ez, x_c, z_r, fill_value)
        if np.dtype(dtype) == np.uint8:
            result = np.clip(np.rint(out), 0, 255).astype(np.uint8)
        else:
            result = out.astype(dtype, copy=False)
        return result[0] if single else result


def slice_volume(volume: Volume, X_RefI: np.ndarray, geometry: ImageGeometry,
                 fill_value: float = 0.0, dtype: type = np.float32) -> np.ndarray:
    """Trilinear slices of ``volume`` on the image planes of probe poses ``X_RefI``.

    Args:
        volume: the volume, in a reference frame Ref (origin and spacing in metres).
        X_RefI: probe imaging-frame poses, (4, 4) or (N, 4, 4), metres, in Ref.
        geometry: image pixel geometry (same as the live images).
        fill_value: value of pixels outside the volume's grid.
        dtype: output dtype (float32, or uint8 for B-mode volumes: rounded and clipped to 0..255).

    Returns:
        (rows, cols) for one pose, (N, rows, cols) for a batch.  The z-contiguous copy of the data
        (:class:`VolumeSlicer`) is built on the first call and kept on the volume object; it is rebuilt
        when the data array, origin or spacing change (in-place edits are caught by a sparse voxel
        checksum; build a new Volume after editing its data to be sure).
    """
    _check_poses(X_RefI)
    return _cached_slicer(volume).slice(X_RefI, geometry, fill_value, dtype)


def _fingerprint(data: np.ndarray) -> tuple:
    """Identity of a data array plus a sparse sample of its voxels (catches most in-place edits)."""
    sample = data[::7, ::7, ::7]
    return (id(data), data.shape, data.dtype.str, data.__array_interface__["data"][0],
            float(np.sum(sample, dtype=np.float64)), float(np.sum(sample[::2], dtype=np.float64)))


def _cached_slicer(volume: Volume) -> VolumeSlicer:
    """The VolumeSlicer kept on ``volume`` (rebuilt when its data, origin or spacing change)."""
    key = (_fingerprint(np.asarray(volume.data)), tuple(np.asarray(volume.origin_m, dtype=float).ravel()),
           tuple(np.asarray(volume.spacing_m, dtype=float).ravel()))
    cached = getattr(volume, "_sonographer_slicer", None)
    if cached is not None and cached[0] == key:
        return cached[1]
    slicer = VolumeSlicer(volume)
    try:
        object.__setattr__(volume, "_sonographer_slicer", (key, slicer))
    except (AttributeError, TypeError):  # a volume type that takes no attributes: no caching
        pass
    return slicer


def _axis_weights(u: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Lower index, upper weight and validity for fractional indices u along an axis of n voxels."""
    valid = (u >= 0.0) & (u <= n - 1)
    i0 = np.clip(np.floor(u), 0, n - 2).astype(np.intp)
    w = (u - i0.astype(u.dtype)).astype(np.float32)
    return i0, w, valid


def _slice_vertical(columns: np.ndarray, origin: np.ndarray, spacing: np.ndarray, p0: np.ndarray, ex: np.ndarray,
                    ez_z: float, x_c: np.ndarray, z_r: np.ndarray, fill: float) -> np.ndarray:
    """Vertical plane from z-contiguous data ``columns[j, i, k]``: bilinear per image column, linear per row."""
    ny, nx, nz = columns.shape
    u_x = (p0[0] + x_c * ex[0] - origin[0]) / spacing[0]
    u_y = (p0[1] + x_c * ex[1] - origin[1]) / spacing[1]
    u_z = (p0[2] + z_r * ez_z - origin[2]) / spacing[2]
    i0, wx, vx = _axis_weights(u_x, nx)
    j0, wy, vy = _axis_weights(u_y, ny)
    k0, wz, vz = _axis_weights(u_z, nz)
    f32 = np.float32
    w00, w01 = ((1 - wx) * (1 - wy))[:, None], (wx * (1 - wy))[:, None]
    w10, w11 = ((1 - wx) * wy)[:, None], (wx * wy)[:, None]
    # H[c, k]: the voxel column under image column c, interpolated in x-y.
    H = (columns[j0, i0].astype(f32) * w00 + columns[j0, i0 + 1].astype(f32) * w01
         + columns[j0 + 1, i0].astype(f32) * w10 + columns[j0 + 1, i0 + 1].astype(f32) * w11)
    img = (H[:, k0] * (1 - wz)[None, :] + H[:, k0 + 1] * wz[None, :]).T
    valid = vz[:, None] & (vx & vy)[None, :]
    if not valid.all():
        img = np.where(valid, img, np.float32(fill))
    return img


def _slice_general(columns: np.ndarray, origin: np.ndarray, spacing: np.ndarray, p0: np.ndarray, ex: np.ndarray,
                   ez: np.ndarray, x_c: np.ndarray, z_r: np.ndarray, fill: float) -> np.ndarray:
    """Any plane: full trilinear interpolation from z-contiguous data ``columns[j, i, k]``.

    The work runs column by column of the image (down the beam), which walks the data nearly
    sequentially for beams close to vertical.
    """
    ny, nx, nz = columns.shape
    flat = columns.reshape(-1)
    a = (p0 - origin) / spacing                      # index of the face centre (x, y, z)
    bx = ex / spacing                                 # index step per metre along x_I
    bz = ez / spacing                                 # index step per metre along z_I
    # Arrays are (cols, rows): consecutive elements go down the beam.
    xf, zf = x_c.astype(np.float32), z_r.astype(np.float32)
    u = [(np.float32(a[d]) + xf[:, None] * np.float32(bx[d])) + zf[None, :] * np.float32(bz[d]) for d in range(3)]
    valid = np.ones(u[0].shape, dtype=bool)
    lo, w = [], []
    for d, n in enumerate((nx, ny, nz)):
        i0, wd, vd = _axis_weights(u[d], n)
        lo.append(i0)
        w.append(wd)
        valid &= vd
    sz, sx, sy = 1, nz, nx * nz
    base = (lo[1] * nx + lo[0]) * nz + lo[2]
    wx, wy, wz = w
    f32 = np.float32
    c00 = flat[base].astype(f32) * (1 - wz) + flat[base + sz].astype(f32) * wz
    c10 = flat[base + sx].astype(f32) * (1 - wz) + flat[base + sx + sz].astype(f32) * wz
    c01 = flat[base + sy].astype(f32) * (1 - wz) + flat[base + sy + sz].astype(f32) * wz
    c11 = flat[base + sy + sx].astype(f32) * (1 - wz) + flat[base + sy + sx + sz].astype(f32) * wz
    img = (c00 * (1 - wx) + c10 * wx) * (1 - wy) + (c01 * (1 - wx) + c11 * wx) * wy
    if not valid.all():
        img[~valid] = fill
    return img.T


def probe_line_inside_mask(mask: ProjectionMask, X_RefI: np.ndarray, width_m: float = PROBE_WIDTH_M,
                           samples: int | None = None) -> np.ndarray | bool:
    """True where the probe's footprint line lies fully inside the 2-D mask ``M_v``.

    The footprint line is the segment of length ``width_m`` along the probe's long axis x_I through the
    face centre, projected onto the x-y plane of the mask's reference frame.  It is sampled at most
    half a mask cell apart (or at ``samples`` points); every sample must fall in a masked cell.

    Args:
        mask: the projection mask (cells, origin, spacing in metres).
        X_RefI: probe poses (4, 4) or (N, 4, 4) in the mask's reference frame, metres.
        width_m: footprint length, metres.
        samples: number of points along the line (default from the cell size).

    Returns:
        bool for one pose, bool (N,) for a batch.
    """
    X, single = _check_poses(X_RefI)
    if samples is None:
        samples = int(np.ceil(width_m / (0.5 * float(np.min(mask.spacing_m))))) + 1
    t = np.linspace(-width_m / 2, width_m / 2, max(int(samples), 2))
    pts = X[:, None, :2, 3] + t[None, :, None] * X[:, None, :2, 0]
    inside = mask.contains(pts).all(axis=1)
    return bool(inside[0]) if single else inside
