"""3-D compounding of a tracked sweep into a regular volume, matching the PLUS toolkit's reconstructor.

:func:`compound` pastes every pixel of every frame of a :class:`~sonographer.tracked.sequence.TrackedSequence`
into an axis-aligned voxel grid in the sequence's reference frame, then optionally fills holes.  It
follows PLUS's ``vtkIGSIOPasteSliceIntoVolume`` (FULL optimization) and ``vtkIGSIOFillHolesInVolume``
rule for rule, but vectorized with numpy (one pass per frame, no per-pixel Python):

- **Grid** (:func:`output_grid`): origin = the minimum over all frames of the clip-rectangle corners
  in Ref; size = ``round((max - min) / spacing) + 1`` voxels per axis; axes = Ref's axes.
- **Fixed point**: PLUS maps pixel (col, row) to voxel coordinates with a matrix quantized to
  1/16384 voxel and integer arithmetic; so do we, so that the same voxels are hit and the same
  trilinear weights are computed (weights rounded to 1/16384).
- **Nearest neighbour**: each pixel goes to the voxel nearest its centre (ties round up).
- **Linear**: each pixel splats into the 8 voxels around it with trilinear weights, skipped where
  any of the 8 lies outside the grid.
- **Compounding**: ``maximum`` keeps the largest value and ``latest`` the last one, both only from
  splats of weight >= 0.125; ``mean`` is PLUS's running weighted mean with its 8.8 fixed-point
  accumulation buffer and its rounding after every pixel (integer truncation for nearest
  neighbour), replayed exactly in pixel order by processing each voxel's k-th contribution in
  round k.
- **Hole filling** (:mod:`sonographer.tracked.holes`): voxels PLUS's accumulation buffer marks empty
  are filled by STICK, DISTANCE_WEIGHT_INVERSE, NEAREST_NEIGHBOR or GAUSSIAN elements, tried in order.

Configuration: :class:`~sonographer.tracked.compounding_config.CompoundingConfig`, a plain dataclass in SI
units.  This module reads no file: a PLUS device-set XML becomes a ``CompoundingConfig`` in
:mod:`sonographer.tracked.plus_config` (``config_from_plus``, and ``plus_settings`` for the way back).

Units: the sequence's poses are SI metres; ``spacing_m`` is metres; voxel indices are unit-free.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from sonographer.errors import DataError
from sonographer.tracked.compounding_config import CompoundingConfig
from sonographer.tracked.volume import Volume

if TYPE_CHECKING:  # the sequence module is the file-reading side (it reads PLUS XML); the core only needs its type
    from sonographer.tracked.sequence import TrackedSequence

FIXED_BITS = 14
FIXED_ONE = 1 << FIXED_BITS
"""PLUS's fixed-point type keeps 14 fractional bits: 1.0 is 16384."""
MIN_SPLAT_WEIGHT = FIXED_ONE // 8
"""``maximum`` and ``latest`` use a splat only where its trilinear weight is >= 0.125."""
ACC_MULTIPLIER = 256
ACC_MAXIMUM = 65535
ACC_THRESHOLD = ACC_MAXIMUM - ACC_MULTIPLIER


def _clip_ranges(config: CompoundingConfig, rows: int, cols: int) -> tuple[range, range, tuple[float, float, float, float]]:
    """Pixel columns and rows pasted, and the (minX, maxX, minY, maxY) corners used for the grid (PLUS rules)."""
    if config.clip_origin_px is None:
        return range(cols), range(rows), (0.0, cols - 1.0, 0.0, rows - 1.0)
    ox, oy = config.clip_origin_px
    sx, sy = config.clip_size_px
    # Pasting (GetClipExtent): columns ceil(ox) .. floor(ox + sx), clamped to the image.
    x0, x1 = sorted((int(np.ceil(ox)), int(np.floor(ox + sx))))
    y0, y1 = sorted((int(np.ceil(oy)), int(np.floor(oy + sy))))
    x0, x1 = max(x0, 0), min(x1, cols - 1)
    y0, y1 = max(y0, 0), min(y1, rows - 1)
    # Grid (AddImageToExtent): corners clamp the rectangle to the frame extent [0, cols-1] x [0, rows-1].
    corners = (max(0.0, ox), min(cols - 1.0, ox + sx), max(0.0, oy), min(rows - 1.0, oy + sy))
    return range(x0, x1 + 1), range(y0, y1 + 1), corners


def _plus_floor(x: np.ndarray) -> np.ndarray:
    """igsioMath::Floor on 64-bit: x is first rounded to 1/65536 (so values a hair below an integer count as it)."""
    magic = 103079215104.0                          # 1.5 * 2**36; the +2**-17 tolerance rounds away in the sum
    return np.floor(np.asarray(x, dtype=float) + magic) - magic


def fan_mask(config: CompoundingConfig, rows: int, cols: int) -> np.ndarray | None:
    """Pixels inside PLUS's fan (curvilinear clipping), bool (rows, cols); None without fan clipping.

    Per image row y (relative to the fan origin), PLUS keeps columns between the two fan edge lines
    and within the stop radius, minus those inside the start radius, with its own rounding.
    """
    if config.fan_angles_deg is None or (config.fan_angles_deg[0] == 0 and config.fan_angles_deg[1] == 0):
        return None
    left, right = sorted(float(np.tan(np.deg2rad(a))) for a in config.fan_angles_deg)
    ox, oy = config.fan_origin_px
    y = np.arange(rows, dtype=float) - oy
    start = np.maximum(0.0, -_plus_floor(-(left * y + ox + 1)))
    end = np.minimum(cols - 1.0, _plus_floor(right * y + ox - 1))
    depth2 = y * y
    stop = config.fan_radius_stop_px ** 2 - depth2
    inside_stop = stop >= 0
    stop_dx = np.sqrt(np.where(inside_stop, stop, 0.0))
    start = np.maximum(start, -_plus_floor(-(ox - stop_dx + 1)))
    end = np.minimum(end, _plus_floor(ox + stop_dx - 1))
    begin = config.fan_radius_start_px ** 2 - depth2
    skip = begin > 0
    begin_dx = np.sqrt(np.where(skip, begin, 0.0))
    skip_start = -_plus_floor(-(ox - begin_dx + 1))
    skip_end = _plus_floor(ox + begin_dx - 1)
    col = np.arange(cols, dtype=float)[None, :]
    mask = (col >= start[:, None]) & (col <= end[:, None]) & inside_stop[:, None]
    mask &= ~(skip[:, None] & (col >= skip_start[:, None]) & (col <= skip_end[:, None]))
    return mask


def output_grid(seq: TrackedSequence, config: CompoundingConfig) -> tuple[np.ndarray, tuple[int, int, int]]:
    """PLUS's automatic output grid: ``(origin_m (3,), (nx, ny, nz))``.

    Origin = the minimum over all frames of the clip rectangle's four corners in Ref (metres); size
    = ``round((max - min) / spacing) + 1`` per axis.
    """
    if config.output_origin_m is not None:
        return np.asarray(config.output_origin_m, dtype=float), tuple(int(v) for v in config.output_size)
    rows, cols = seq.image_shape
    _, _, (min_x, max_x, min_y, max_y) = _clip_ranges(config, rows, cols)
    corners = np.array([[min_x, min_y, 0, 1], [min_x, max_y, 0, 1], [max_x, min_y, 0, 1], [max_x, max_y, 0, 1]])
    p = np.einsum("nij,cj->nci", seq.X_RefImage[:, :3, :], corners).reshape(-1, 3)
    low, high = p.min(axis=0), p.max(axis=0)
    spacing = np.asarray(config.spacing_m, dtype=float)
    size = np.floor((high - low) / spacing + 0.5).astype(int) + 1  # C++ std::round for positive values
    return low, (int(size[0]), int(size[1]), int(size[2]))


def _fixed(x: np.ndarray) -> np.ndarray:
    """PLUS ``fixed(double)``: round to the nearest 1/16384 (ties to even), as int64."""
    return np.rint(np.asarray(x, dtype=float) * FIXED_ONE).astype(np.int64)


def _fixed_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """PLUS ``fixed * fixed`` (``fast_multiply``): product rounded to 1/16384."""
    return (a * b + (FIXED_ONE >> 1)) >> FIXED_BITS


@dataclass
class _State:
    """Running compounding state over the flattened grid (PLUS's volume and accumulation buffer)."""

    out: np.ndarray          # voxel values (uint8; int32 / int64 for nearest / linear mean)
    acc: np.ndarray          # PLUS accumulation buffer (0..65535)
    hit: np.ndarray          # bool: any pixel landed here (weight >= 0.125 for maximum/latest)
    last: np.ndarray         # latest: sequence number of the last contribution per voxel (-1: none)
    count: np.ndarray        # nearest mean: pixels averaged per voxel (PLUS's buffer is 256 x count)
    max1: np.ndarray         # linear maximum: max(value + 1) per voxel, 0 where never hit; last entry = dump
    stats: dict[str, int] = field(default_factory=lambda: {"contributions": 0, "pixels_inside": 0,
                                                            "rounds": 0, "acc_saturated": 0,
                                                            "contributions_seen": 0})


def _rank_rounds(vox: np.ndarray) -> list[np.ndarray]:
    """Splits contributions into rounds: round r holds each voxel's r-th contribution (in given order).

    Returns a list of index arrays into ``vox``; inside a round every voxel occurs at most once.
    Consecutive contributions to the same voxel (runs, most of them for fine pixels in coarse voxels)
    are ranked together, so only the runs are sorted.
    """
    n = vox.size
    if n == 0:
        return []
    run_start = np.flatnonzero(np.r_[True, vox[1:] != vox[:-1]])
    run_length = np.diff(np.r_[run_start, n])
    run_vox = vox[run_start]
    keys = run_vox.astype(np.int32) if run_vox.max() < 2**31 else run_vox
    order = np.argsort(keys, kind="stable")                 # runs of one voxel, in pixel order
    sorted_keys = keys[order]
    lengths = run_length[order]
    ends = np.cumsum(lengths)
    group_first = np.flatnonzero(np.r_[True, sorted_keys[1:] != sorted_keys[:-1]])
    group_base = np.repeat(ends[group_first] - lengths[group_first], np.diff(np.r_[group_first, order.size]))
    run_offset = np.empty(order.size, dtype=np.int64)
    run_offset[order] = ends - lengths - group_base          # contributions to the voxel before this run
    rank = np.repeat(run_offset - run_start, run_length) + np.arange(n)
    if rank.max() < 2**16:
        rank = rank.astype(np.uint16)                       # radix sort below
    by_rank = np.argsort(rank, kind="stable")
    bounds = np.r_[0, np.cumsum(np.bincount(rank))]
    return [by_rank[bounds[r]:bounds[r + 1]] for r in range(bounds.size - 1)]


def _mean_nearest(state: _State, vox: np.ndarray, values: np.ndarray) -> None:
    """PLUS nearest-neighbour MEAN: ``out = (256 v + out acc) // (acc + 256)`` per pixel, in order.

    With ``acc = 256 k`` after k pixels this is ``out = (v + out k) // (k + 1)``; ``state.count`` holds
    k.  Once a voxel's buffer passes 65279 (k = 255) PLUS switches to ``out = v / 256 + out 255 / 256``.
    """
    saturation = ACC_THRESHOLD // ACC_MULTIPLIER + 1        # k = 255: acc = 65280 > 65279
    for members in _rank_rounds(vox):
        x = vox[members]
        v = values[members]
        k = state.count[x]
        o = state.out[x]
        new_out = (v + o * k) // (k + 1)
        saturated = k >= saturation
        if saturated.any():
            new_out = np.where(saturated, np.trunc(v * (1.0 / 256) + o * (255.0 / 256)).astype(np.int32), new_out)
            k = np.where(saturated, k - 1, k)
            state.stats["acc_saturated"] += int(np.count_nonzero(saturated))
        state.out[x] = new_out
        state.count[x] = k + 1
        state.stats["rounds"] += 1


def _mean_linear(state: _State, vox: np.ndarray, values: np.ndarray, weights: np.ndarray) -> None:
    """PLUS trilinear MEAN in fixed point: ``out = round((f v + r out) / (f + r))``, ``r = acc / 256``."""
    for members in _rank_rounds(vox):
        x = vox[members]
        v = values[members]
        f = weights[members]
        a = state.acc[x]
        o = state.out[x]
        r = a * (FIXED_ONE // ACC_MULTIPLIER)                       # fixed(acc / 256.0), exact
        total = f + r
        num = f * v + r * o
        quotient = np.rint(num.astype(float) / total.astype(float) * FIXED_ONE).astype(np.int64)
        state.out[x] = (quotient + (FIXED_ONE >> 1)) >> FIXED_BITS  # igsioMath::Round
        new_acc = (total + 32) >> 6                                 # round(total * 256) in acc units
        state.acc[x] = np.minimum(new_acc, ACC_MAXIMUM)
        state.stats["acc_saturated"] += int(np.count_nonzero(new_acc >= ACC_MAXIMUM))
        state.stats["rounds"] += 1


def _maximum_linear(state: _State, values: np.ndarray, base_vox: np.ndarray, rx: np.ndarray, fx: np.ndarray,
                    w_yz: dict, corners: list, offsets: list) -> None:
    """Trilinear MAXIMUM with preallocated buffers (the hot path of the default settings).

    ``state.max1`` holds max(value + 1) per voxel (0: never hit), so one ``np.maximum.at`` per corner
    updates both the maximum and the hit mask; splats below the weight threshold go to a dump voxel.
    """
    n = values.size
    plus_one = values.astype(np.uint16) + 1
    w = np.empty(n, dtype=np.int32)
    low = np.empty(n, dtype=bool)
    vox = np.empty(n, dtype=base_vox.dtype)
    dump = state.max1.size - 1
    for (dx, dy, dz), offset in zip(corners, offsets):
        np.multiply(fx if dx else rx, w_yz[(dy, dz)], out=w)      # fixed * fixed, rounded (fast_multiply)
        w += FIXED_ONE >> 1
        w >>= FIXED_BITS
        np.less(w, MIN_SPLAT_WEIGHT, out=low)
        np.add(base_vox, offset, out=vox)
        np.copyto(vox, dump, where=low)
        np.maximum.at(state.max1, vox, plus_one)
        state.stats["contributions"] += n - int(np.count_nonzero(low))


SPLAT_THRESHOLD_PRODUCT = MIN_SPLAT_WEIGHT * FIXED_ONE - (FIXED_ONE >> 1)
"""``fast_multiply(a, b) >= MIN_SPLAT_WEIGHT``  <=>  ``a * b >= SPLAT_THRESHOLD_PRODUCT`` (integers a, b >= 0)."""


def _split_fixed(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Integer part (floor, int64) and fraction (0 .. 16383, int16) of fixed-point values."""
    return x >> FIXED_BITS, (x & (FIXED_ONE - 1)).astype(np.int16)


def _maximum_linear_frame(state: _State, plus_one: np.ndarray, A: np.ndarray, cols: range, rows: range,
                          grid: tuple[int, int, int], block_pixels: int = 1 << 15) -> bool:
    """Trilinear MAXIMUM of one frame: the fast path of the default settings (same voxels and values as
    :func:`_maximum_linear`).

    ``plus_one``: uint16 (rows, cols) pixel value + 1 over the clip rectangle, 0 for pixels that do not
    contribute (outside the fan, below the rejection threshold); set to 0 in place where a pixel falls
    outside the grid.  ``A`` (3, 4) int64 maps (col, row, 0, 1) to voxel coordinates in 1/16384.  The
    same fixed-point arithmetic, organised so that the work per pixel is a few passes over small
    integer arrays, in blocks of rows of about ``block_pixels`` pixels that stay in the CPU cache:

    - the position is a row term plus a column term; each is split into an integer part and a fraction
      (0 .. 16383), and a pixel's fraction is the sum of the two fractions less the carry (int16), so
      base voxels and fractions come from outer sums of short vectors;
    - the weight threshold is one integer product per corner (``SPLAT_THRESHOLD_PRODUCT``);
    - consecutive pixels of a row with the same base voxel splat into the same 8 voxels, so each run's
      per-corner maximum is taken first (doubling steps of ``np.maximum`` with shifted copies) and only
      one nonzero value per run and corner is scattered (``np.maximum.at``).

    Returns True (the frame is pasted); the per-pixel :func:`_maximum_linear` is the reference it is
    tested against.
    """
    nx, ny, nz = grid
    n_rows, n_cols = len(rows), len(cols)
    r = np.arange(rows.start, rows.stop, dtype=np.int64)
    c = np.arange(cols.start, cols.stop, dtype=np.int64)
    R = A[:, 3, None] + r[None, :] * A[:, 1, None]          # (3, n_rows) fixed point
    C = c[None, :] * A[:, 0, None]                            # (3, n_cols)
    sizes = np.array([nx, ny, nz], dtype=np.int64)
    upper = (sizes - 1) * FIXED_ONE
    # The position is R[row] + C[col]: its extremes over the rectangle are sums of extremes.
    partial = bool(np.any(R.min(axis=1) + C.min(axis=1) < 0) or np.any(R.max(axis=1) + C.max(axis=1) > upper))
    Rh, Rl = _split_fixed(R)
    Ch, Cl = _split_fixed(C)
    strides = np.array([1, nx, nx * ny], dtype=np.int64)
    index_type = np.int32 if state.max1.size < 2**31 else np.int64
    row_base = (Rh * strides[:, None]).sum(axis=0).astype(index_type)
    col_base = (Ch * strides[:, None]).sum(axis=0).astype(index_type)
    corners = [((j >> 2) & 1, (j >> 1) & 1, j & 1) for j in range(7, -1, -1)]   # PLUS's order 7 .. 0
    offsets = np.array([dx + dy * nx + dz * nx * ny for dx, dy, dz in corners], dtype=index_type)
    # A run lies in one voxel cube, so it holds at most floor(sqrt(3) / step) + 1 pixels (step: the
    # column step in voxels); ceil(log2(that)) doubling steps bring each run's maximum to its last pixel.
    step = float(np.linalg.norm(A[:, 0])) / FIXED_ONE
    longest = min(n_cols, int(np.floor(np.sqrt(3.0) / step)) + 1 if step > 0 else n_cols)
    block_rows = max(1, min(n_rows, block_pixels // max(1, n_cols)))
    m = block_rows * n_cols
    frac = np.empty((3, m), dtype=np.int32)
    rest = np.empty((3, m), dtype=np.int32)
    s = np.empty((block_rows, n_cols), dtype=np.int16)
    carry = np.empty((block_rows, n_cols), dtype=np.int16)
    base2 = np.empty((block_rows, n_cols), dtype=index_type)
    w_yz = np.empty((4, m), dtype=np.int32)
    product = np.empty(m, dtype=np.int32)
    passes = np.empty(m, dtype=bool)
    keys = np.empty((len(corners), m), dtype=np.uint16)
    carried = np.empty_like(keys)
    same = np.empty(m, dtype=bool)
    last = np.empty(m, dtype=bool)
    targets, values = [], []
    contributions = 0
    for r0 in range(0, n_rows, block_rows):
        nb = min(block_rows, n_rows - r0)
        k = nb * n_cols
        rb = slice(r0, r0 + nb)
        b2 = base2[:nb]
        np.add.outer(row_base[rb], col_base, out=b2)
        sb, cb = s[:nb], carry[:nb]
        inside = np.ones((nb, n_cols), dtype=bool) if partial else None
        for d in range(3):
            np.add.outer(Rl[d, rb], Cl[d], out=sb)          # int16: 0 .. 32766
            np.right_shift(sb, FIXED_BITS, out=cb)
            if strides[d] == 1:
                b2 += cb
            else:
                b2 += cb.astype(index_type) * index_type(strides[d])
            sb &= FIXED_ONE - 1
            if partial:  # 0 <= position <= (n - 1) in 1/16384 along this axis
                whole = np.add.outer(Rh[d, rb], Ch[d]) + cb
                inside &= (whole >= 0) & ((whole < sizes[d] - 1) | ((whole == sizes[d] - 1) & (sb == 0)))
            f = frac[d, :k]
            f[:] = sb.ravel()
            np.subtract(FIXED_ONE, f, out=rest[d, :k])
        base = b2.ravel()
        values_b = plus_one[rb].ravel()                      # a view: plus_one is contiguous
        if partial:
            outside = ~inside.ravel()
            values_b[outside] = 0
            base[outside] = 0                                # any voxel: nothing is added there
        fx, fy, fz = frac[0, :k], frac[1, :k], frac[2, :k]
        rx, ry, rz = rest[0, :k], rest[1, :k], rest[2, :k]
        for i, (dy, dz) in enumerate(((0, 0), (0, 1), (1, 0), (1, 1))):   # fast_multiply of y and z
            w = w_yz[i, :k]
            np.multiply(fy if dy else ry, fz if dz else rz, out=w)
            w += FIXED_ONE >> 1
            w >>= FIXED_BITS
        kb = keys[:, :k]
        for j, (dx, dy, dz) in enumerate(corners):
            np.multiply(fx if dx else rx, w_yz[2 * dy + dz, :k], out=product[:k])
            np.greater_equal(product[:k], SPLAT_THRESHOLD_PRODUCT, out=passes[:k])
            np.multiply(values_b, passes[:k], out=kb[j])
        contributions += int(np.count_nonzero(kb))
        shift = 1
        while shift < longest:
            np.equal(base[shift:], base[:-shift], out=same[:k - shift])
            np.multiply(kb[:, :-shift], same[:k - shift], out=carried[:, :k - shift])
            np.maximum(kb[:, shift:], carried[:, :k - shift], out=kb[:, shift:])
            shift *= 2
        lb = last[:k]
        np.not_equal(base[1:], base[:-1], out=lb[:-1])
        lb[n_cols - 1::n_cols] = True
        run_end = np.flatnonzero(lb)
        run_max = kb[:, run_end]                              # (8, runs)
        used = np.flatnonzero(run_max)
        target = base[run_end][None, :] + offsets[:, None]
        targets.append(target.ravel()[used])
        values.append(run_max.ravel()[used])
    np.maximum.at(state.max1, np.concatenate(targets), np.concatenate(values))
    state.stats["contributions"] += contributions
    return True


def _paste_frame(state: _State, frame: np.ndarray, A_fixed: np.ndarray, cols: range, rows: range,
                 grid: tuple[int, int, int], config: CompoundingConfig, keep_pixels: np.ndarray | None = None) -> None:
    """Pastes one frame; ``A_fixed`` (3, 4) int64 maps (col, row, 0, 1) to voxel coordinates in 1/16384.

    ``keep_pixels``: flat indices (into the clip rectangle) of the pixels inside the fan, or None for all.
    """
    nx, ny, nz = grid
    if config.interpolation == "linear" and config.compounding == "maximum":
        plus_one = frame[rows.start:rows.stop, cols.start:cols.stop].astype(np.uint16) + 1
        if keep_pixels is not None or config.pixel_rejection_threshold is not None:
            use = np.zeros(plus_one.size, dtype=bool)
            use[keep_pixels if keep_pixels is not None else slice(None)] = True
            if config.pixel_rejection_threshold is not None:
                values = frame[rows.start:rows.stop, cols.start:cols.stop].ravel()
                use &= values >= config.pixel_rejection_threshold
            plus_one.ravel()[~use] = 0
        if _maximum_linear_frame(state, plus_one, A_fixed, cols, rows, grid):
            state.stats["pixels_inside"] += int(np.count_nonzero(plus_one))   # 0 where outside the grid too
            return
    c = np.arange(cols.start, cols.stop, dtype=np.int32)
    r = np.arange(rows.start, rows.stop, dtype=np.int32)
    # PLUS's fixed type is 32-bit; use 64-bit where a far-off frame or a huge grid could overflow it.
    reach = np.abs(A_fixed[:, 3]) + abs(rows.stop) * np.abs(A_fixed[:, 1]) + abs(cols.stop) * np.abs(A_fixed[:, 0])
    A = A_fixed.astype(np.int32 if reach.max() < 2**30 else np.int64)
    if A.dtype == np.int64:
        c, r = c.astype(np.int64), r.astype(np.int64)
    # P[axis, row, col] = origin + row * yAxis + col * xAxis (exact integer arithmetic, like PLUS).
    P = (A[:, 3, None, None] + r[None, :, None] * A[:, 1, None, None]) + c[None, None, :] * A[:, 0, None, None]
    P = P.reshape(3, -1)
    values = frame[rows.start:rows.stop, cols.start:cols.stop].ravel()
    # Which pixels land inside the grid.  Both tests are linear in P, so when the four corner
    # pixels of the rectangle pass, every pixel does (the common case; no per-pixel test then).
    Pc = P[:, np.array([0, len(c) - 1, (len(r) - 1) * len(c), len(r) * len(c) - 1])].astype(np.int64)
    if keep_pixels is not None:
        P = P[:, keep_pixels]
        values = values[keep_pixels]
    upper = np.array([nx - 1, ny - 1, nz - 1], dtype=np.int64)[:, None] * FIXED_ONE
    nearest = config.interpolation == "nearest"
    if nearest:
        # round(p) in [0, n - 1]  <=>  -8192 <= P < (n - 1) * 16384 + 8192
        all_inside = np.all((Pc >= -(FIXED_ONE >> 1)) & (Pc < upper + (FIXED_ONE >> 1)))
    else:
        # floor(p) >= 0 and ceil(p) <= n - 1  <=>  0 <= P <= (n - 1) * 16384
        all_inside = np.all((Pc >= 0) & (Pc <= upper))
    if not all_inside:
        if nearest:
            ok = np.all((P >= -(FIXED_ONE >> 1)) & (P < upper + (FIXED_ONE >> 1)), axis=0)
        else:
            ok = np.all((P >= 0) & (P <= upper), axis=0)
        keep = np.flatnonzero(ok)
        P = P[:, keep]
        values = values[keep]
    if config.pixel_rejection_threshold is not None:
        # PLUS skips pixels darker than the threshold (they neither add nor mark voxels).
        keep = np.flatnonzero(values >= config.pixel_rejection_threshold)
        P = P[:, keep]
        values = values[keep]
    state.stats["pixels_inside"] += int(values.size)
    if nearest:
        index = (P + (FIXED_ONE >> 1)) >> FIXED_BITS
        vox = (index[2].astype(np.int64) * ny + index[1]) * nx + index[0]
        state.stats["contributions"] += int(vox.size)
        state.hit[vox] = True
        if config.compounding == "maximum":
            np.maximum.at(state.out, vox, values)
        elif config.compounding == "latest":
            frame_offset = state.stats["contributions_seen"]
            state.stats["contributions_seen"] += int(vox.size)
            np.maximum.at(state.last, vox, frame_offset + np.arange(vox.size))
            changed = np.flatnonzero(state.last >= frame_offset)
            state.out[changed] = values[state.last[changed] - frame_offset]
        else:
            _mean_nearest(state, vox, values.astype(np.int32))
        return
    base = P >> FIXED_BITS
    fx, fy, fz = P & (FIXED_ONE - 1)
    index_type = np.int32 if nx * ny * nz + nx * ny + nx + 2 < 2**31 else np.int64
    base_vox = (base[2].astype(index_type) * ny + base[1]) * nx + base[0]
    rx, ry, rz = FIXED_ONE - fx, FIXED_ONE - fy, FIXED_ONE - fz
    w_yz = {(0, 0): _fixed_mul(ry, rz), (0, 1): _fixed_mul(ry, fz), (1, 0): _fixed_mul(fy, rz),
            (1, 1): _fixed_mul(fy, fz)}
    # PLUS visits the corners j = 7 .. 0 with j = 4 dx + 2 dy + dz (0: lower, 1: upper neighbour).
    # Where a coordinate sits exactly on the grid, PLUS's upper neighbour is the lower one, but its
    # weight is then 0 and it is skipped, so the upper neighbour can always be base + 1.
    corners = [((j >> 2) & 1, (j >> 1) & 1, j & 1) for j in range(7, -1, -1)]
    offsets = [dx + dy * nx + dz * nx * ny for dx, dy, dz in corners]
    if config.compounding == "mean":
        weights = np.stack([_fixed_mul(fx if dx else rx, w_yz[(dy, dz)]) for dx, dy, dz in corners], axis=1).ravel()
        used = np.flatnonzero(weights)                                   # pixel-major, corners 7..0
        vox = base_vox[used // 8] + np.asarray(offsets, dtype=np.int64)[used % 8]
        state.stats["contributions"] += int(vox.size)
        state.hit[vox] = True
        _mean_linear(state, vox, values[used // 8].astype(np.int64), weights[used].astype(np.int64))
        return
    if config.compounding == "maximum":
        _maximum_linear(state, values, base_vox, rx, fx, w_yz, corners, offsets)
        return
    frame_offset = state.stats["contributions_seen"]
    state.stats["contributions_seen"] += 8 * int(values.size)
    for order, ((dx, dy, dz), offset) in enumerate(zip(corners, offsets)):
        w = _fixed_mul(fx if dx else rx, w_yz[(dy, dz)])
        index = np.flatnonzero(w >= MIN_SPLAT_WEIGHT)
        vox = base_vox[index] + offset
        state.stats["contributions"] += int(index.size)
        state.hit[vox] = True
        np.maximum.at(state.last, vox, frame_offset + index * 8 + order)
    if config.compounding == "latest":
        changed = np.flatnonzero(state.last >= frame_offset)
        state.out[changed] = values[(state.last[changed] - frame_offset) // 8]


def compound(seq: TrackedSequence, config: CompoundingConfig, progress: bool = False) -> Volume:
    """Compounds ``seq`` into a :class:`Volume` in the sequence's reference frame (see module docstring).

    Args:
        seq: the sweep; frames uint8 (N, rows, cols), ``X_RefImage`` in metres.
        config: interpolation, compounding, spacing, clip rectangle, hole filling.
        progress: show a tqdm bar over frames on stderr.

    Returns a uint8 volume; ``covered`` marks voxels that received a pixel or were hole-filled.
    ``metadata`` holds the config, frame count, timings and PLUS-compatibility statistics.
    Raises :class:`DataError` for an empty sweep or a grid too large to allocate.
    """
    from sonographer.tracked.holes import fill_holes  # local import: holes imports nothing from here

    start = time.perf_counter()
    start_cpu = time.process_time()
    if len(seq) == 0:
        raise DataError("empty sweep: the sequence has no frames to compound")
    rows, cols = seq.image_shape
    col_range, row_range, _ = _clip_ranges(config, rows, cols)
    if len(col_range) == 0 or len(row_range) == 0:
        raise DataError(f"clip rectangle origin {config.clip_origin_px}, size {config.clip_size_px} px does not "
                        f"overlap the {cols} x {rows} px images")
    used = np.arange(0, len(seq), config.skip_interval)
    seq_used = seq if used.size == len(seq) else seq.subset(used)
    origin, grid = output_grid(seq_used, config)
    nx, ny, nz = grid
    n_vox = nx * ny * nz
    if min(grid) < 1 or n_vox > 2_000_000_000 // 8:
        raise DataError(f"output grid {nx} x {ny} x {nz} voxels is empty or too large; increase the spacing "
                        f"({1000 * np.asarray(config.spacing_m)} mm) or clip the images")
    spacing = np.asarray(config.spacing_m, dtype=float)
    fan = fan_mask(config, rows, cols)
    keep_pixels = None if fan is None else np.flatnonzero(
        fan[row_range.start:row_range.stop, col_range.start:col_range.stop].ravel())
    linear_max = config.interpolation == "linear" and config.compounding == "maximum"
    linear_mean = config.interpolation == "linear" and config.compounding == "mean"
    nearest_mean = config.interpolation == "nearest" and config.compounding == "mean"
    state = _State(out=np.zeros(n_vox, dtype=np.int64 if linear_mean else np.int32 if nearest_mean else np.uint8),
                   acc=np.zeros(n_vox if linear_mean else 0, dtype=np.int64),
                   count=np.zeros(n_vox if nearest_mean else 0, dtype=np.int32),
                   hit=np.zeros(n_vox, dtype=bool),
                   last=np.full(n_vox if config.compounding == "latest" else 0, -1, dtype=np.int64),
                   # + a dump voxel and room for the upper neighbours of the last voxel (weight 0 there)
                   max1=np.zeros(n_vox + 2 + nx + nx * ny if linear_max else 0, dtype=np.uint16))
    frames = range(len(seq_used))
    if progress:
        from tqdm import tqdm

        frames = tqdm(frames, desc="compounding", unit="frame", leave=False)
    for k in frames:
        X = seq_used.X_RefImage[k]
        # Voxel coordinates from pixel coordinates: (X_RefImage - origin) / spacing, rows 0-2.
        A = np.empty((3, 4))
        A[:, :3] = X[:3, :3] / spacing[:, None]
        A[:, 3] = (X[:3, 3] - origin) / spacing
        _paste_frame(state, seq_used.frames[k], _fixed(A), col_range, row_range, grid, config, keep_pixels)
    if linear_max:
        state.hit = state.max1[:n_vox] > 0
        state.out = np.where(state.hit, state.max1[:n_vox] - 1, 0).astype(np.uint8)
    paste_s = time.perf_counter() - start
    data = state.out.astype(np.uint8).reshape(nz, ny, nx)
    # PLUS's accumulation buffer is non-zero where a pixel was pasted, except that trilinear MAXIMUM
    # writes it only where the value rose (so where the maximum is > 0).
    if linear_mean:
        known = state.acc != 0
    elif nearest_mean:
        known = state.count != 0
    elif config.compounding == "maximum" and config.interpolation == "linear":
        known = state.out > 0
    else:
        known = state.hit
    known = known.reshape(nz, ny, nx)
    if linear_mean:
        acc = state.acc.reshape(nz, ny, nx)
    elif nearest_mean:
        acc = np.minimum(state.count.astype(np.int64) * ACC_MULTIPLIER, ACC_MAXIMUM).reshape(nz, ny, nx)
    else:
        acc = known * ACC_MULTIPLIER
    covered = state.hit.reshape(nz, ny, nx)
    filled_count = 0
    if config.hole_filling:
        data, filled = fill_holes(data, known, config.hole_filling, acc=acc)
        filled_count = int(filled.sum())
        covered = covered | filled
    elapsed = time.perf_counter() - start
    cpu = time.process_time() - start_cpu
    metadata = {
        "config": config.to_dict(), "frames_compounded": int(len(seq_used)), "grid_size": [nx, ny, nz],
        "origin_mm": (1000.0 * origin).tolist(), "paste_s": paste_s, "compound_s": elapsed,
        "compound_cpu_s": cpu,
        "holes_filled": filled_count,
        **{k: v for k, v in state.stats.items() if k != "contributions_seen"},
        "source": seq.metadata.get("source"),
    }
    return Volume(data=data, origin_m=origin, spacing_m=spacing, covered=covered, metadata=metadata)

