"""Scan conversion of a linear array's acoustic grid to the display grid by area-correct resampling.

A linear array's scan lines are parallel, so scan conversion is a separable resampling of the
(depth samples x lines) envelope onto the (rows x cols) pixel grid.  Each output pixel takes the mean
over its own area of the piecewise-linear interpolant of the samples: when pixels are larger than the
sample spacing this is an anti-aliased (box) average of several samples; when they are smaller it is
linear interpolation (what real-time converters do with oversampled lines).  Both axes are one matrix
each, so converting costs two small matrix products.

Units: metres; arrays float32.
"""

from __future__ import annotations

import numpy as np


def area_resampling_matrix(n_in: int, d_in: float, n_out: int, d_out: float, subsamples: int = 16) -> np.ndarray:
    """Matrix (n_out, n_in) mapping samples at ``(i + 0.5) d_in`` to pixel means over ``[j, j + 1) d_out``.

    The signal between samples is the linear interpolant (constant beyond the end samples); each row is
    the pixel-area mean of it, evaluated with ``subsamples`` points per pixel (the error of this
    quadrature is below 1 % of a sample's weight).  Rows sum to 1.
    """
    if n_in < 1 or n_out < 1 or not (d_in > 0 and d_out > 0):
        raise ValueError(f"bad resampling grid: {n_in} samples at {d_in}, {n_out} pixels at {d_out}")
    k = max(1, int(subsamples), int(np.ceil(4 * d_out / d_in)))
    t = (np.arange(n_out)[:, None] + (np.arange(k)[None, :] + 0.5) / k) * d_out   # (n_out, k), metres
    u = np.clip(t / d_in - 0.5, 0.0, n_in - 1.0)                                  # fractional sample index
    i0 = np.minimum(np.floor(u).astype(int), max(n_in - 2, 0))
    frac = u - i0 if n_in > 1 else np.zeros_like(u)
    A = np.zeros((n_out, n_in))
    rows = np.repeat(np.arange(n_out), k)
    np.add.at(A, (rows, i0.ravel()), (1.0 - frac).ravel() / k)
    if n_in > 1:
        np.add.at(A, (rows, np.minimum(i0 + 1, n_in - 1).ravel()), frac.ravel() / k)
    return A


class ScanConverter:
    """Resamples (samples, lines) acoustic images to (rows, cols) display images, area-correct.

    Args:
        samples, sample_spacing_m: acoustic samples along depth and their spacing, metres.
        lines, line_spacing_m: scan lines across the footprint and their spacing, metres.
        rows, row_spacing_m, cols, col_spacing_m: the display grid, metres.
    """

    def __init__(self, samples: int, sample_spacing_m: float, lines: int, line_spacing_m: float,
                 rows: int, row_spacing_m: float, cols: int, col_spacing_m: float) -> None:
        self.A_z = area_resampling_matrix(samples, sample_spacing_m, rows, row_spacing_m).astype(np.float32)
        self.A_xT = np.ascontiguousarray(
            area_resampling_matrix(lines, line_spacing_m, cols, col_spacing_m).T.astype(np.float32))

    def __call__(self, acoustic: np.ndarray) -> np.ndarray:
        """The display image float32 (rows, cols) of a float32 acoustic image (samples, lines)."""
        a = np.asarray(acoustic, dtype=np.float32)
        if self.A_z.shape[0] * a.shape[1] <= a.shape[0] * self.A_xT.shape[1]:
            return (self.A_z @ a) @ self.A_xT
        return self.A_z @ (a @ self.A_xT)
