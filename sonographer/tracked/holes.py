"""Hole filling of compounded volumes, matching PLUS's ``vtkIGSIOFillHolesInVolume`` (vectorized numpy).

A *hole* is a voxel PLUS's accumulation buffer leaves at 0 (no pixel landed there).  Each hole is
filled from the *known* voxels of the unfilled volume (one pass; filled holes do not feed others)
by the first :class:`~sonographer.tracked.plus_config.HoleFillingElement` that succeeds:

- ``STICK``: along 13 directions (3 axes, 6 face diagonals, 4 space diagonals) find the nearest
  known voxel forwards (``j <= L - 1`` steps) and backwards (``j <= L - 1 - fwd`` steps);
  the stick's value interpolates its two ends (``w_fwd = (rvs + 1) / (fwd + rvs + 1)``) and its
  score is ``1 / ((fwd + rvs + 1) |d|)``; the best-scoring sticks (ties all count) are averaged.
- ``DISTANCE_WEIGHT_INVERSE``: mean of the known voxels in a ``size^3`` cube weighted by
  1 / distance, where more than ``min_known_ratio`` of the cube is known.
- ``NEAREST_NEIGHBOR``: mean of the known voxels in the smallest cube (radius 1 .. (size-1)/2)
  holding any.
- ``GAUSSIAN`` / ``GAUSSIAN_ACCUMULATION``: Gaussian-weighted mean (times the accumulation value).

Values are truncated to the volume's integer type as PLUS's C++ casts do, and sums run in PLUS's
loop order, so results match PLUS voxel for voxel.  Arrays are indexed [z, y, x].
"""

from __future__ import annotations

import numpy as np

from sonographer.errors import ConfigError
from sonographer.tracked.compounding_config import HoleFillingElement

STICK_DIRECTIONS = np.array([
    [1, 0, 0], [0, 1, 0], [0, 0, 1],
    [1, 1, 0], [1, 0, 1], [0, 1, 1],
    [1, -1, 0], [1, 0, -1], [0, 1, -1],
    [1, 1, 1], [-1, 1, 1], [1, -1, 1], [-1, -1, 1],
])
"""The 13 stick directions (x, y, z), in PLUS's order (the order breaks no ties but fixes sums)."""


def _shift(padded: np.ndarray, pad: int, offset_xyz: tuple[int, int, int], shape: tuple[int, int, int]) -> np.ndarray:
    """View of ``padded`` (padded by ``pad`` on every side) at ``[z + oz, y + oy, x + ox]`` for the unpadded grid."""
    ox, oy, oz = offset_xyz
    nz, ny, nx = shape
    return padded[pad + oz:pad + oz + nz, pad + oy:pad + oy + ny, pad + ox:pad + ox + nx]


def _truncate(values: np.ndarray, dtype: np.dtype) -> np.ndarray:
    """C++ floating -> integer conversion (towards zero), clipped to the type's range."""
    if np.issubdtype(dtype, np.integer):
        info = np.iinfo(dtype)
        return np.clip(np.trunc(values), info.min, info.max).astype(dtype)
    return values.astype(dtype)


def _first_known(known_p: np.ndarray, pad: int, direction: np.ndarray, max_steps: int,
                 shape: tuple[int, int, int], not_found: int) -> np.ndarray:
    """Steps (1 .. max_steps; ``not_found``: none) from each voxel to the first known voxel along ``direction``."""
    steps = np.full(shape, not_found, dtype=np.int8 if 2 * not_found < 128 else np.int16)
    for j in range(max_steps, 0, -1):                   # nearer hits overwrite farther ones
        np.copyto(steps, j, where=_shift(known_p, pad, tuple(j * direction), shape))
    return steps


def _stick(data: np.ndarray, known: np.ndarray, holes: np.ndarray, element: HoleFillingElement):
    limit = int(element.stick_length_limit)
    result = np.zeros(data.shape, dtype=data.dtype)
    success = np.zeros(data.shape, dtype=bool)
    if limit < 3 or not known.any():                    # a stick needs >= 1 step each way: 1 + 1 + 1 <= limit
        return result, success
    # A good stick has known voxels at both ends, so only holes inside the known voxels' bounding box
    # can be filled: work on that box.
    box = tuple(slice(int(i.min()), int(i.max()) + 1) for i in np.nonzero(known))
    sub_known, sub_data, sub_holes = known[box], data[box], holes[box]
    shape = sub_known.shape
    pad = limit
    known_p = np.pad(sub_known, pad)
    data_flat = np.pad(sub_data, pad).ravel()
    strides = np.array([1, known_p.shape[2], known_p.shape[1] * known_p.shape[2]])   # flat step of x, y, z
    n_dir = len(STICK_DIRECTIONS)
    steps = []
    any_good = np.zeros(shape, dtype=bool)
    for d in STICK_DIRECTIONS:
        # 'Not found' counts L steps, so a sum <= L - 1 means both ends found and fwd + rvs + 1 <= L.
        fwd = _first_known(known_p, pad, d, limit - 1, shape, limit)       # j <= L - 1
        rvs = _first_known(known_p, pad, -d, limit - 2, shape, limit)      # j <= L - 1 - fwd (fwd >= 1)
        good = fwd + rvs <= limit - 1
        good &= sub_holes
        any_good |= good
        steps.append((good, fwd, rvs))
    where = np.nonzero(any_good)
    flat_sub = np.flatnonzero(any_good)                            # same voxels, flat index in the box
    flat = ((where[0] + pad) * strides[2] + (where[1] + pad) * strides[1] + (where[2] + pad)).astype(np.int64)
    weights = np.zeros((n_dir, flat.size))
    values = np.zeros((n_dir, flat.size))
    for i, (d, (good, fwd, rvs)) in enumerate(zip(STICK_DIRECTIONS, steps)):
        sel = np.flatnonzero(good.ravel()[flat_sub])                # candidates with a good stick i
        at = flat_sub[sel]
        f = fwd.ravel()[at].astype(np.int64)
        r = rvs.ravel()[at].astype(np.int64)
        step = int(np.dot(d, strides))
        fwd_val = data_flat[flat[sel] + f * step].astype(float)
        rvs_val = data_flat[flat[sel] - r * step].astype(float)
        total = (f + r + 1).astype(float)
        weight_fwd = (r + 1) / total
        weight_rvs = 1.0 - weight_fwd
        real_distance = total * np.sqrt(float(np.dot(d, d)))
        weights[i, sel] = 1.0 / real_distance
        # PLUS stores each stick's value in the volume's type (truncation).
        values[i, sel] = np.trunc(weight_rvs * rvs_val + weight_fwd * fwd_val)
    sum_wv, sum_w = _combine_sticks(weights, values, int(element.number_of_sticks))
    ok = np.flatnonzero(sum_w != 0)
    offset = [b.start for b in box]
    coords = tuple(c[ok] + o for c, o in zip(where, offset))
    result[coords] = _truncate(sum_wv[ok] / sum_w[ok], data.dtype)
    success[coords] = True
    return result, success


def _combine_sticks(weights: np.ndarray, values: np.ndarray, number_of_sticks: int) -> tuple[np.ndarray, np.ndarray]:
    """PLUS's stick selection: repeatedly take all sticks of the best remaining score (ties all count)
    until ``number_of_sticks`` are used; returns the sums of ``value * weight`` and of ``weight``,
    accumulated in stick order as PLUS does (so the final division rounds the same way)."""
    n_dir, n = weights.shape
    best = weights.max(axis=0)
    ties = (weights == best).sum(axis=0)
    if number_of_sticks <= 1:
        # One round: voxels whose best score is unique need no loop over sticks.
        single = np.flatnonzero((ties == 1) & (best > 0))
        winner = weights[:, single].argmax(axis=0)
        sum_wv = np.zeros(n)
        sum_w = np.zeros(n)
        sum_wv[single] = 0.0 + values[winner, single] * weights[winner, single]
        sum_w[single] = 0.0 + weights[winner, single]
        tied = np.flatnonzero((ties > 1) & (best > 0))
        if tied.size:
            tied_wv, tied_w = _combine_sticks_loop(weights[:, tied], values[:, tied], 1)
            sum_wv[tied], sum_w[tied] = tied_wv, tied_w
        return sum_wv, sum_w
    return _combine_sticks_loop(weights, values, number_of_sticks)


def _combine_sticks_loop(weights: np.ndarray, values: np.ndarray, number_of_sticks: int):
    n_dir, n = weights.shape
    remaining = weights.copy()
    used = np.zeros(n, dtype=np.int64)
    sum_wv = np.zeros(n)
    sum_w = np.zeros(n)
    for _ in range(max(1, number_of_sticks)):
        best = remaining.max(axis=0)
        active = (best > 0) & (used < number_of_sticks)
        if not active.any():
            break
        for i in range(n_dir):                          # PLUS sums all tied best sticks in list order
            take = active & (remaining[i] == best)
            sum_wv = np.where(take, sum_wv + values[i] * weights[i], sum_wv)
            sum_w = np.where(take, sum_w + weights[i], sum_w)
            used += take
            remaining[i] = np.where(take, 0.0, remaining[i])
    return sum_wv, sum_w


def _kernel_offsets(size: int):
    """(offset_xyz, kernel distance) in PLUS's loop order (x outer, then y, then z)."""
    half = (size - 1) // 2
    for x in range(-half, half + 1):
        for y in range(-half, half + 1):
            for z in range(-half, half + 1):
                yield (x, y, z)


def _kernel_weights(element: HoleFillingElement) -> dict[tuple[int, int, int], float]:
    """PLUS's float32 kernels: 1 / distance, or the normalised Gaussian."""
    size = int(element.size)
    out = {}
    for offset in _kernel_offsets(size):
        if element.type == "DISTANCE_WEIGHT_INVERSE":
            distance = np.sqrt(np.float32(sum(float(o) ** 2 for o in offset)))
            out[offset] = float(np.float32(1.0) / distance) if distance else 0.0
        else:
            stdev = float(np.float32(element.stdev))
            divisor = np.float32(stdev * stdev * 2.0)
            term = np.float32((2 * np.pi) ** 1.5 * stdev ** 3)
            exponent = -sum(float(o) ** 2 / float(divisor) for o in offset)
            out[offset] = float(np.float32(float(np.float32(1.0) / term) * np.exp(exponent)))
    return out


def _weighted_kernel(data: np.ndarray, known: np.ndarray, acc: np.ndarray, holes: np.ndarray,
                     element: HoleFillingElement):
    size = int(element.size)
    half = (size - 1) // 2
    shape = data.shape
    pad = max(half, 1)
    known_p = np.pad(known, pad)
    data_p = np.pad(data.astype(np.float64), pad)
    acc_p = np.pad(acc.astype(np.float64), pad) if element.type == "GAUSSIAN_ACCUMULATION" else None
    kernel = _kernel_weights(element)
    sum_i = np.zeros(shape)
    sum_w = np.zeros(shape)
    count = np.zeros(shape, dtype=np.int64)
    for offset in _kernel_offsets(size):
        k = _shift(known_p, pad, offset, shape)
        weight = kernel[offset]
        if acc_p is not None:
            w = np.where(k, _shift(acc_p, pad, offset, shape) * weight, 0.0)
        else:
            w = np.where(k, weight, 0.0)
        sum_i += np.where(k, _shift(data_p, pad, offset, shape) * w, 0.0)
        sum_w += w
        count += k
    ratio = count / float(size ** 3)
    success = holes & (sum_w != 0) & (ratio > float(np.float32(element.min_known_ratio)))
    result = np.zeros(shape, dtype=data.dtype)
    result[success] = _truncate(sum_i[success] / sum_w[success], data.dtype)
    return result, success


def _box_sum(values: np.ndarray, radius: int) -> np.ndarray:
    """Sum over the (2 radius + 1)^3 cube around every voxel (outside the grid counts 0), exact for integers."""
    out = values.astype(np.int64)
    for axis in range(3):
        padded = np.pad(out, [(radius + 1, radius) if a == axis else (0, 0) for a in range(3)])
        c = np.cumsum(padded, axis=axis)
        n = out.shape[axis]
        hi = np.take(c, np.arange(2 * radius + 1, 2 * radius + 1 + n), axis=axis)
        lo = np.take(c, np.arange(0, n), axis=axis)
        out = hi - lo
    return out


def _nearest(data: np.ndarray, known: np.ndarray, holes: np.ndarray, element: HoleFillingElement):
    size = int(element.size)
    result = np.zeros(data.shape, dtype=data.dtype)
    success = np.zeros(data.shape, dtype=bool)
    pending = holes.copy()
    for radius in range(1, (size - 1) // 2 + 1):
        count = _box_sum(known, radius)
        total = _box_sum(np.where(known, data, 0), radius)
        found = pending & (count > 0)
        ok = found & (count / float(size ** 3) > float(np.float32(element.min_known_ratio)))
        result[ok] = _truncate(total[ok] / count[ok], data.dtype)
        success |= ok
        pending &= ~found                                # PLUS stops at the first radius with data
    return result, success


def fill_holes(data: np.ndarray, known: np.ndarray, elements: tuple[HoleFillingElement, ...] | list,
               acc: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Fills the holes (``~known``) of ``data`` (nz, ny, nx) with the first element that succeeds.

    Args:
        data: the compounded volume [z, y, x] (uint8 for B-mode).
        known: bool, same shape: PLUS's accumulation buffer is non-zero.
        elements: hole-filling elements, tried in order per voxel.
        acc: the accumulation buffer values (only GAUSSIAN_ACCUMULATION uses them; defaults to 1 where known).

    Returns ``(filled_data, filled_mask)``; known voxels keep their values, unfilled holes stay 0.
    """
    data = np.asarray(data)
    known = np.asarray(known, dtype=bool)
    if acc is None:
        acc = known.astype(np.int64)
    out = np.where(known, data, 0).astype(data.dtype)
    filled = np.zeros(data.shape, dtype=bool)
    pending = ~known
    for element in elements:
        if not pending.any():
            break
        if element.type == "STICK":
            values, success = _stick(data, known, pending, element)
        elif element.type in ("DISTANCE_WEIGHT_INVERSE", "GAUSSIAN", "GAUSSIAN_ACCUMULATION"):
            values, success = _weighted_kernel(data, known, acc, pending, element)
        elif element.type == "NEAREST_NEIGHBOR":
            values, success = _nearest(data, known, pending, element)
        else:
            raise ConfigError(f"unknown hole-filling element type {element.type!r}")
        success &= pending
        out[success] = values[success]
        filled |= success
        pending &= ~success
    return out, filled
