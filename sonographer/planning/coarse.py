"""The coarse planner: score virtual slices of the compounded volume and pick the best probe pose.

Paper, "Coarse Positioning of US Probe": virtual probe poses ``(x, y, R_z, R_x)`` on a grid over the
volume's x-y footprint (3 mm steps), ``R_z`` from 0 to 180 degrees and ``R_x`` from -30 to 30 degrees
(5 degree steps); a pose is kept only when its probe line (the footprint, ``PROBE_WIDTH_M`` long along the
probe's long axis) lies fully inside the projection mask ``M_v``; every kept pose is sliced from the
volume and scored by the reward model; the 4-D reward field is smoothed with a moving window; the kept
pose with the best smoothed reward is the coarse pose.

Pose grid: ``x, y`` in the volume's reference frame (metres), ``rz, rx`` the pose-vector angles of
:func:`sonographer.geometry.probe_pose_from_vector` (radians), the probe face at height ``surface_z_m``
and ``ry = 0``.  The field is indexed ``[ix, iy, irz, irx]``.

How ``R_z`` wraps: the pose ``(x, y, rz + 180 deg, rx)`` images the same plane as ``(x, y, rz, -rx)``
(mirrored left-right).  When the ``R_z`` grid covers exactly one half turn and the ``R_x`` grid is
symmetric about 0, the smoothing window therefore continues past ``rz = 180 - step`` into ``rz = 0`` with
``rx`` mirrored (and past 0 into 175 the same way); otherwise the ``R_z`` axis is not wrapped.  This
assumes the reward of an image and of its mirror image are alike (true for the symmetric standard views
here: a longitudinal vessel, a centred organ); set ``wrap_rz: false`` to turn it off.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Callable

import numpy as np
from scipy import ndimage

from sonographer.errors import DataError, SonographerError
from sonographer.geometry import PROBE_WIDTH_M, R_DOWN, ImageGeometry
from sonographer.planning.config import CoarsePlannerConfig
from sonographer.planning.tilt_prior import TiltPrior
from sonographer.tracked.volume import ProjectionMask, Volume

PoseRewardFn = Callable[[np.ndarray], np.ndarray]
"""Maps probe poses ``X_RefI`` (B, 4, 4) to rewards (B,)."""
ProgressFn = Callable[[int, int], None]
"""A progress callback: ``(batches scored so far, batches in all)``."""


@dataclass
class PoseGrid:
    """The candidate grid: axes and which cells are valid.

    Attributes:
        xs, ys: (nx,), (ny,) probe-centre coordinates in the reference frame, metres.
        rzs, rxs: (nrz,), (nrx,) angles, radians.
        surface_z_m: height of the probe face for every candidate, metres.
        valid: bool (nx, ny, nrz, nrx): the probe line lies inside M_v.
    """

    xs: np.ndarray
    ys: np.ndarray
    rzs: np.ndarray
    rxs: np.ndarray
    surface_z_m: float
    valid: np.ndarray

    @property
    def shape(self) -> tuple[int, int, int, int]:
        """(nx, ny, nrz, nrx)."""
        return self.valid.shape

    def vectors(self, index: np.ndarray) -> np.ndarray:
        """Pose vectors (N, 6) ``(x, y, z, rx, ry, rz)`` of grid indices (N, 4) ``[ix, iy, irz, irx]``."""
        index = np.atleast_2d(index)
        out = np.zeros((len(index), 6))
        out[:, 0] = self.xs[index[:, 0]]
        out[:, 1] = self.ys[index[:, 1]]
        out[:, 2] = self.surface_z_m
        out[:, 3] = self.rxs[index[:, 3]]
        out[:, 5] = self.rzs[index[:, 2]]
        return out

    def poses(self, index: np.ndarray) -> np.ndarray:
        """Probe poses ``X_RefI`` (N, 4, 4) of grid indices (N, 4)."""
        return poses_from_vectors(self.vectors(index))


def poses_from_vectors(vectors: np.ndarray) -> np.ndarray:
    """Vectorised :func:`probe_pose_from_vector`: (N, 6) pose vectors -> (N, 4, 4) transforms."""
    v = np.atleast_2d(np.asarray(vectors, dtype=float))
    n = len(v)

    def rot(axis: int, angle: np.ndarray) -> np.ndarray:
        c, s = np.cos(angle), np.sin(angle)
        i, j = [(1, 2), (2, 0), (0, 1)][axis]
        R = np.zeros((n, 3, 3))
        R[:, axis, axis] = 1.0
        R[:, i, i] = c
        R[:, j, j] = c
        R[:, i, j] = -s
        R[:, j, i] = s
        return R

    R = rot(2, v[:, 5]) @ R_DOWN @ rot(0, v[:, 3]) @ rot(1, v[:, 4])
    out = np.zeros((n, 4, 4))
    out[:, :3, :3] = R
    out[:, :3, 3] = v[:, :3]
    out[:, 3, 3] = 1.0
    return out


def _axis(lo: float, hi: float, step: float, include_hi: bool) -> np.ndarray:
    n = int(np.floor((hi - lo) / step + 1e-9)) + 1
    values = lo + step * np.arange(n)
    if not include_hi and n > 1 and abs(values[-1] - hi) < 1e-9 * max(1.0, abs(hi)):
        values = values[:-1]
    return values


def footprint_inside_mask(mask: ProjectionMask, x: np.ndarray, y: np.ndarray, rz: np.ndarray,
                          width_m: float = PROBE_WIDTH_M, chunk: int = 4096,
                          samples: int | None = None) -> np.ndarray:
    """True where the probe line of length ``width_m`` at (x, y) (m) with long axis at angle ``rz`` (rad,
    ``rx = ry = 0``; tilting about the long axis does not move the line) lies fully in ``mask``.

    Shapes of x, y, rz broadcast; returns that shape.  Uses the imaging area's
    :func:`~sonographer.imaging.slicing.probe_line_inside_mask` in chunks.
    """
    from sonographer.imaging.slicing import probe_line_inside_mask

    x, y, rz = np.broadcast_arrays(np.asarray(x, float), np.asarray(y, float), np.asarray(rz, float))
    vectors = np.zeros((x.size, 6))
    vectors[:, 0], vectors[:, 1], vectors[:, 5] = x.ravel(), y.ravel(), rz.ravel()
    out = np.zeros(x.size, bool)
    for start in range(0, x.size, chunk):
        out[start:start + chunk] = probe_line_inside_mask(mask, poses_from_vectors(vectors[start:start + chunk]),
                                                          width_m, samples)
    return out.reshape(x.shape)


def make_pose_grid(mask: ProjectionMask, config: CoarsePlannerConfig, surface_z_m: float,
                   width_m: float = PROBE_WIDTH_M, depth_m: float = 0.0) -> PoseGrid:
    """Builds the candidate grid over the bounding box of ``mask`` and marks the valid cells.

    A cell is valid when its probe line lies fully inside ``mask`` (the paper's rule) and, with
    ``config.full_image`` and ``depth_m > 0``, also the image's deep edge (``depth_m`` along z_I).

    Raises:
        DataError: when the mask is empty or no probe line fits inside it.
    """
    config.validate()
    m = np.asarray(mask.mask, dtype=bool)
    if margin := config.margin_mm * 1e-3:
        cells = max(1, int(np.ceil(margin / float(np.min(mask.spacing_m)))))
        m = ndimage.binary_erosion(m, iterations=cells, border_value=0)
        mask = ProjectionMask(mask=m, origin_m=mask.origin_m, spacing_m=mask.spacing_m)
    if not m.any():
        raise DataError("the volume's projection mask M_v is empty: the sweep covered no voxel")
    jj, ii = np.nonzero(m)
    lo = mask.origin_m + np.array([ii.min(), jj.min()]) * mask.spacing_m
    hi = mask.origin_m + np.array([ii.max(), jj.max()]) * mask.spacing_m
    step = config.xy_step_mm * 1e-3
    xs = _axis(lo[0], hi[0], step, True)
    ys = _axis(lo[1], hi[1], step, True)
    rzs = np.deg2rad(_axis(config.rz_min_deg, config.rz_max_deg, config.rz_step_deg, False))
    rxs = np.deg2rad(_axis(config.rx_min_deg, config.rx_max_deg, config.rx_step_deg, True))
    X, Y, RZ = np.meshgrid(xs, ys, rzs, indexing="ij")
    inside = footprint_inside_mask(mask, X, Y, RZ, width_m)
    if not inside.any():
        raise DataError(f"no virtual probe line of {width_m * 1e3:.1f} mm fits inside the volume's mask M_v "
                        f"({m.sum()} cells); sweep a larger region")
    valid = np.repeat(inside[..., None], len(rxs), axis=-1)
    if config.full_image and depth_m > 0:
        # A plane tilted by rx about the long axis reaches its deep edge d sin(rx) sideways (along y_I's
        # horizontal direction (-sin rz, cos rz)); that edge must lie over the sweep's footprint too.
        idx = np.argwhere(valid & (np.abs(rxs) > 1e-12)[None, None, None, :])
        if len(idx):
            shift = depth_m * np.sin(rxs[idx[:, 3]])
            rz_k = rzs[idx[:, 2]]
            deep = footprint_inside_mask(mask, xs[idx[:, 0]] - shift * np.sin(rz_k),
                                         ys[idx[:, 1]] + shift * np.cos(rz_k), rz_k, width_m, samples=17)
            valid[tuple(idx[~deep].T)] = False
    return PoseGrid(xs=xs, ys=ys, rzs=rzs, rxs=rxs, surface_z_m=float(surface_z_m), valid=valid)


def _rz_wraps(grid: PoseGrid, config: CoarsePlannerConfig) -> bool:
    if not config.wrap_rz or len(grid.rzs) < 2:
        return False
    span = config.rz_max_deg - config.rz_min_deg
    steps = span / config.rz_step_deg
    symmetric = np.allclose(grid.rxs, -grid.rxs[::-1], atol=1e-9)
    return abs(span - 180.0) < 1e-6 and abs(steps - round(steps)) < 1e-6 and symmetric


def smooth_reward_field(field_: np.ndarray, valid: np.ndarray, window: tuple[int, int, int, int],
                        wrap_rz: bool) -> np.ndarray:
    """Moving-window mean of a 4-D reward field over its valid cells.

    Args:
        field_: float (nx, ny, nrz, nrx) rewards (values at invalid cells are ignored).
        valid: bool, same shape.
        window: odd cell counts along each axis.
        wrap_rz: continue the window circularly along R_z with R_x mirrored at the seam.

    Returns:
        float array, same shape: at each valid cell the mean reward of the valid cells in its window
        (NaN at invalid cells).  Normalised convolution: cells outside the grid or invalid do not count.
    """
    f = np.where(valid, field_, 0.0).astype(float)
    w = valid.astype(float)
    pad_rz = window[2] // 2
    if wrap_rz and pad_rz:
        def wrap(a: np.ndarray) -> np.ndarray:
            before = a[:, :, -pad_rz:, ::-1]   # rz - 180 deg with rx mirrored
            after = a[:, :, :pad_rz, ::-1]     # rz + 180 deg with rx mirrored
            return np.concatenate([before, a, after], axis=2)
        f, w = wrap(f), wrap(w)
    size = tuple(int(s) for s in window)
    num = ndimage.uniform_filter(f, size=size, mode="constant", cval=0.0)
    den = ndimage.uniform_filter(w, size=size, mode="constant", cval=0.0)
    if wrap_rz and pad_rz:
        num, den = num[:, :, pad_rz:-pad_rz], den[:, :, pad_rz:-pad_rz]
    with np.errstate(invalid="ignore", divide="ignore"):
        out = num / den
    out[~valid] = np.nan
    return out


def interpolate_field(grid: PoseGrid, field_: np.ndarray, vectors: np.ndarray, wrap_rz: bool) -> np.ndarray:
    """Multilinear interpolation of a 4-D field over the pose grid at pose vectors.

    Args:
        grid: the pose grid (axes ``xs, ys`` in metres, ``rzs, rxs`` in radians, uniform steps).
        field_: float (nx, ny, nrz, nrx), NaN at invalid cells (e.g. ``CoarseResult.smoothed``).
        vectors: (N, 6) pose vectors ``(x, y, z, rx, ry, rz)`` in the grid's reference frame (z and ry
            are ignored: every grid pose has the same face height and no ry).
        wrap_rz: the grid's R_z axis spans one half turn: a pose at ``rz + k pi`` is looked up at ``rz``
            with ``rx`` mirrored for odd k (the same plane, see :func:`smooth_reward_field`); otherwise
            R_z is taken modulo a full turn into the grid's span.

    Returns:
        (N,) interpolated values; the weights of NaN corners are dropped and the rest renormalised; NaN
        where every corner is NaN or the pose is outside the grid.
    """
    v = np.atleast_2d(np.asarray(vectors, dtype=float))
    f = np.asarray(field_, dtype=float)
    axes = [grid.xs, grid.ys, grid.rzs, grid.rxs]
    rz, rx = v[:, 5].copy(), v[:, 3].copy()
    if wrap_rz:
        turns = np.floor((rz - grid.rzs[0]) / np.pi + 1e-9)
        rz = rz - turns * np.pi
        rx = np.where(turns % 2 == 1, -rx, rx)
        # Cell nrz continues the R_z axis at rzs[0] + pi: cell 0 with R_x mirrored.
        f = np.concatenate([f, f[:, :, :1, ::-1]], axis=2)
        axes[2] = np.append(grid.rzs, grid.rzs[0] + np.pi)
    else:
        rz = grid.rzs[0] + (rz - grid.rzs[0]) % (2 * np.pi)
    coords = [v[:, 0], v[:, 1], rz, rx]
    lower, frac = [], []
    inside = np.ones(len(v), dtype=bool)
    for a, c in zip(axes, coords):
        if len(a) == 1:
            lower.append(np.zeros(len(v), dtype=int))
            frac.append(np.zeros(len(v)))
            inside &= np.abs(c - a[0]) < 1e-9
            continue
        t = (c - a[0]) / (a[1] - a[0])
        inside &= (t >= -1e-9) & (t <= len(a) - 1 + 1e-9)
        i = np.clip(np.floor(t + 1e-9).astype(int), 0, len(a) - 2)
        lower.append(i)
        frac.append(np.clip(t - i, 0.0, 1.0))
    num = np.zeros(len(v))
    den = np.zeros(len(v))
    for corner in np.ndindex(2, 2, 2, 2):
        w = np.ones(len(v))
        idx = []
        for k, bit in enumerate(corner):
            w = w * (frac[k] if bit else 1.0 - frac[k])
            idx.append(np.minimum(lower[k] + bit, f.shape[k] - 1))
        value = f[tuple(idx)]
        ok = np.isfinite(value)
        num += w * np.where(ok, value, 0.0)
        den += np.where(ok, w, 0.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        out = num / den
    out[~inside | (den <= 1e-12)] = np.nan
    return out


@dataclass
class CoarseResult:
    """What the coarse planner found.

    Attributes:
        pose: ``X_RefI`` (4, 4) of the best smoothed cell, metres.
        vector: its pose vector (6,) ``(x, y, z, rx, ry, rz)``, metres and radians.
        index: its grid index (4,) ``[ix, iy, irz, irx]``.
        reward: raw reward (model output) of that pose.
        smoothed_reward: its smoothed reward.
        grid: the candidate grid.
        rewards: float (nx, ny, nrz, nrx) raw field, NaN where invalid.
        smoothed: float (nx, ny, nrz, nrx) smoothed field, NaN where invalid.
        n_images: number of virtual images sliced and scored.
        timings_s: wall times: ``grid``, ``slice``, ``score``, ``smooth``, ``total`` (slice/score are 0
            when the reward function does not report them).
        slice_shape: rows x cols the virtual images were sliced at (None: not by slicing).
        candidate_index: (k, 4) grid indices of the candidates for the live check
            (:func:`tilt_band_candidates`), best first; row 0 is ``index``.
        wrap_rz: whether the smoothing continued across R_z = 0 / 180 deg (see :func:`smooth_reward_field`).
        tilt_prior: the experts' tilt prior the cells were ranked with (None: ranked by ``smoothed``).
    """

    pose: np.ndarray
    vector: np.ndarray
    index: np.ndarray
    reward: float
    smoothed_reward: float
    grid: PoseGrid
    rewards: np.ndarray
    smoothed: np.ndarray
    n_images: int
    timings_s: dict[str, float]
    slice_shape: tuple[int, int] | None = None
    candidate_index: np.ndarray | None = None

    wrap_rz: bool = False
    tilt_prior: TiltPrior | None = None

    def smoothed_at(self, vectors: np.ndarray) -> np.ndarray:
        """The smoothed reward field interpolated at pose vectors (N, 6) (:func:`interpolate_field`)."""
        return interpolate_field(self.grid, self.smoothed, vectors, self.wrap_rz)

    @property
    def candidate_vectors(self) -> np.ndarray:
        """Pose vectors (k, 6) of the live-check candidates, best first (just the coarse pose if none)."""
        if self.candidate_index is None or len(self.candidate_index) == 0:
            return self.vector[None].copy()
        return self.grid.vectors(self.candidate_index)

    @property
    def candidate_smoothed(self) -> np.ndarray:
        """Smoothed rewards (k,) of the live-check candidates."""
        if self.candidate_index is None or len(self.candidate_index) == 0:
            return np.array([self.smoothed_reward])
        return self.smoothed[tuple(np.asarray(self.candidate_index).T)]

    def top_candidates(self, k: int = 200) -> tuple[np.ndarray, np.ndarray]:
        """The ``k`` valid poses with the best smoothed reward: (k, 4, 4) poses and (k,) smoothed rewards."""
        idx = np.argwhere(self.grid.valid)
        values = self.smoothed[tuple(idx.T)]
        order = np.argsort(-values, kind="stable")[:k]
        return self.grid.poses(idx[order]), values[order]


def tilt_band_candidates(grid: PoseGrid, smoothed: np.ndarray, k: int, band_rad: float) -> np.ndarray:
    """Grid indices (n, 4), n <= k, of the best smoothed cell of each R_x tilt band, best first.

    The bands split ``|rx|`` into intervals of width ``band_rad`` centred on 0, ``band_rad``,
    ``2 band_rad``, ... (band ``floor(|rx| / band_rad + 1/2)``; with 5 degree steps and 10 degree bands:
    {0}, {5, 10}, {15, 20}, {25, 30} degrees).  Why: planes through an elongated organ's long axis look
    alike whatever their tilt about it, so a reward of the image scores them alike, and the moving
    window prefers the tilted ones (a tilted plane still cuts the axis after a sideways shift, a
    vertical one misses it); measured on kidney_seen and heart_seen, the best smoothed cell grew with
    ``|rx|`` from 0.35 / 0.65 at 0 to 0.39 / 0.92 at 25-30 degrees, 8-16 mm and 25-33 degrees from the
    standard pose, while the best cell at ``rx = 0`` was within 0.7 / 3.2 mm and 0 degrees.  Checking one
    candidate per band with the live probe lets the live image decide.  The first row is the overall
    best smoothed cell (the paper's coarse pose).

    Args:
        grid: the candidate grid.
        smoothed: (nx, ny, nrz, nrx) smoothed reward, NaN at invalid cells.
        k: at most this many candidates (>= 1).
        band_rad: band width in |rx|, radians (> 0).
    """
    if k < 1 or not band_rad > 0:
        raise SonographerError(f"tilt_band_candidates needs k >= 1 and band_rad > 0, got {k}, {band_rad}")
    bands = np.floor(np.abs(grid.rxs) / band_rad + 0.5 + 1e-9).astype(int)
    best: list[tuple[float, np.ndarray]] = []
    for b in np.unique(bands):
        sub = np.where(grid.valid[..., bands == b], smoothed[..., bands == b], -np.inf)
        if not np.isfinite(sub).any():
            continue
        flat = int(np.argmax(sub))
        i = np.array(np.unravel_index(flat, sub.shape))
        i[3] = np.flatnonzero(bands == b)[i[3]]
        best.append((float(sub.reshape(-1)[flat]), i))
    best.sort(key=lambda item: -item[0])
    return np.array([i for _, i in best[:k]], dtype=int).reshape(-1, 4)


def check_image_shape(model_shape: tuple[int, int], rows: int, cols: int, source: str = "the live images") -> None:
    """Raises :class:`DataError` unless a reward model for ``model_shape`` (H, W) can score rows x cols images."""
    h, w = (int(v) for v in model_shape)
    if (h, w) != (int(rows), int(cols)):
        raise DataError(f"the reward model expects {h}x{w} images but {source} are {rows}x{cols}; set the "
                        f"imaging rows/cols to {h}x{w} or use a model trained for {rows}x{cols} images")


def slice_geometry(model_shape: tuple[int, int], depth_m: float, width_m: float = PROBE_WIDTH_M) -> ImageGeometry:
    """Geometry of virtual slices sized for a reward model's input (H, W): ``width_m`` x ``depth_m``."""
    h, w = (int(v) for v in model_shape)
    if h < 1 or w < 1:
        raise DataError(f"the reward model's image shape {model_shape} is not a valid image size")
    return ImageGeometry(width_m=width_m, depth_m=depth_m, rows=h, cols=w)


def model_input_size(scorer) -> tuple[int, int] | None:
    """(H, W) the reward network resizes its images to (``scorer.checkpoint.network.image_size``), or None."""
    size = getattr(getattr(getattr(scorer, "checkpoint", None), "network", None), "image_size", None)
    return None if size is None else (int(size[0]), int(size[1]))


def virtual_slice_shape(image_shape: tuple[int, int], input_size: tuple[int, int] | None,
                        oversample: int) -> tuple[int, int]:
    """Rows x cols to slice virtual images at, so that slicing does no work the network throws away.

    The network area-averages its ``image_shape`` input down to ``input_size``; slicing at
    ``oversample x input_size`` and repeating each pixel up to ``image_shape`` feeds it the mean of
    ``oversample^2`` trilinear samples per network pixel.  Falls back to ``image_shape`` when
    ``oversample`` is 0, the input size is unknown, or the sizes do not divide.
    """
    h, w = (int(v) for v in image_shape)
    if not oversample or input_size is None:
        return h, w
    sh, sw = input_size[0] * oversample, input_size[1] * oversample
    if sh >= h or sw >= w or h % sh or w % sw:
        return h, w
    return sh, sw


class VolumeSliceReward:
    """Pose reward by slicing a volume and scoring the slices: ``poses (B, 4, 4) -> rewards (B,)``.

    Args:
        volume: the compounded volume (reference frame Ref).
        geometry: image geometry of the virtual slices (rows x cols as sliced).
        score: function ``uint8 images (B, H, W) -> rewards (B,)`` (``RewardScorer.score``).
        slicer: ``(volume, X_RefI (B, 4, 4), geometry) -> images (B, rows, cols)``; defaults to
            :func:`sonographer.imaging.slicing.slice_volume`.
        upsample: (fy, fx) integer pixel repetition from the sliced size to the scorer's ``(H, W)``
            (see :func:`virtual_slice_shape`); (1, 1) when slicing at the scorer's size.

    Attributes ``slice_s`` and ``score_s`` accumulate wall time spent in each stage.
    """

    def __init__(self, volume: Volume, geometry: ImageGeometry, score: Callable[[np.ndarray], np.ndarray],
                 slicer: Callable[[Volume, np.ndarray, ImageGeometry], np.ndarray] | None = None,
                 upsample: tuple[int, int] = (1, 1)) -> None:
        if slicer is None:
            from sonographer.imaging.slicing import slice_volume as slicer
        self.volume, self.geometry, self.score, self.slicer = volume, geometry, score, slicer
        self.upsample = (int(upsample[0]), int(upsample[1]))
        self.slice_s = 0.0
        self.score_s = 0.0

    def __call__(self, poses: np.ndarray) -> np.ndarray:
        t0 = time.perf_counter()
        images = self.slicer(self.volume, poses, self.geometry)
        if images.dtype != np.uint8:
            images = np.clip(np.rint(images), 0, 255).astype(np.uint8)
        fy, fx = self.upsample
        if fy > 1 or fx > 1:
            images = np.repeat(np.repeat(images, fy, axis=1), fx, axis=2)
        t1 = time.perf_counter()
        rewards = np.asarray(self.score(images), dtype=float).reshape(-1)
        t2 = time.perf_counter()
        self.slice_s += t1 - t0
        self.score_s += t2 - t1
        if rewards.shape[0] != poses.shape[0]:
            raise SonographerError(f"reward model returned {rewards.shape[0]} rewards for {poses.shape[0]} images")
        return rewards


def plan_coarse(grid: PoseGrid, reward_fn: PoseRewardFn, config: CoarsePlannerConfig,
                progress: bool | ProgressFn = False, tilt_prior: TiltPrior | None = None) -> CoarseResult:
    """Scores every valid cell of ``grid`` with ``reward_fn`` in batches, smooths, returns the best pose.

    Args:
        grid: from :func:`make_pose_grid`.
        reward_fn: poses ``X_RefI`` (B, 4, 4) -> rewards (B,); a :class:`VolumeSliceReward` for the real
            planner, any closed form of the pose for tests.
        config: the planner configuration (batch size, window, wrap).
        progress: True shows a tqdm bar on stderr; a callable is called as ``progress(done, total)``
            (batches scored, batches in all) before the first batch and after every batch.
        tilt_prior: rank cells (the best pose and the tilt-band candidates) by the smoothed reward minus
            this prior's penalty of their R_x (``CoarseResult.smoothed`` stays the smoothed reward).
    """
    t_start = time.perf_counter()
    idx = np.argwhere(grid.valid)
    if len(idx) == 0:
        raise DataError("the coarse planner has no valid virtual probe pose to score")
    # Every cell of one (x, y, rz) shares its validity across rx; score in grid order.
    rewards = np.full(grid.shape, np.nan)
    batches = range(0, len(idx), config.batch_size)
    report = progress if callable(progress) else None
    if progress is True:
        from tqdm import tqdm
        batches = tqdm(batches, desc="coarse plan", unit="batch", leave=False)
    t_grid = time.perf_counter() - t_start
    if report is not None:
        report(0, len(batches))
    for done, start in enumerate(batches, start=1):
        chunk = idx[start:start + config.batch_size]
        values = np.asarray(reward_fn(grid.poses(chunk)), dtype=float).reshape(-1)
        if not np.all(np.isfinite(values)):
            raise SonographerError("the reward model returned a non-finite reward")
        rewards[tuple(chunk.T)] = values
        if report is not None:
            report(done, len(batches))
    t_eval = time.perf_counter()
    wrap_rz = _rz_wraps(grid, config)
    smoothed = smooth_reward_field(rewards, grid.valid, tuple(config.window), wrap_rz)
    ranking = smoothed if tilt_prior is None else smoothed - tilt_prior.penalty(grid.rxs)[None, None, None, :]
    best_flat = int(np.nanargmax(ranking))
    best = np.array(np.unravel_index(best_flat, grid.shape))
    candidates = tilt_band_candidates(grid, ranking, config.candidates, np.radians(config.candidate_rx_band_deg))
    if not np.array_equal(candidates[0], best):  # equal ranking values: keep nanargmax's cell first
        candidates = np.vstack([best[None], candidates[~np.all(candidates == best, axis=1)]])[:config.candidates]
    t_end = time.perf_counter()
    timings = {"grid": t_grid, "slice": float(getattr(reward_fn, "slice_s", 0.0)),
               "score": float(getattr(reward_fn, "score_s", 0.0)), "smooth": t_end - t_eval,
               "total": t_end - t_start}
    return CoarseResult(pose=grid.poses(best[None])[0], vector=grid.vectors(best[None])[0], index=best,
                        reward=float(rewards[tuple(best)]), smoothed_reward=float(smoothed[tuple(best)]),
                        grid=grid, rewards=rewards, smoothed=smoothed, n_images=int(len(idx)),
                        timings_s=timings, candidate_index=candidates, wrap_rz=wrap_rz, tilt_prior=tilt_prior)


def coarse_plan_volume(volume: Volume, score: Callable[[np.ndarray], np.ndarray], geometry: ImageGeometry,
                       config: CoarsePlannerConfig | None = None, surface_z_m: float | None = None,
                       progress: bool | ProgressFn = False, slicer=None, input_size: tuple[int, int] | None = None,
                       tilt_prior: TiltPrior | None = None) -> CoarseResult:
    """The whole coarse planner on a volume: grid over ``M_v``, slice, score, smooth, best pose.

    Args:
        volume: compounded volume in the reference frame (W in the acquisition diagram).
        score: ``uint8 (B, rows, cols) -> (B,)`` rewards, e.g. ``RewardScorer.score``.
        geometry: virtual image geometry (rows x cols = the reward model's image shape).
        config: grid and smoothing; defaults to the paper's values.
        surface_z_m: height of the virtual probe face in the reference frame; defaults to the top of the
            volume's covered region (the probe face during the sweep is just above it).
        input_size: the network's own input size (:func:`model_input_size`); with
            ``config.slice_oversample`` it sets a coarser slicing grid (:func:`virtual_slice_shape`).
        tilt_prior: ranks the cells with the experts' tilt prior (:func:`plan_coarse`).
        progress: a tqdm bar (True) or a ``(done, total)`` batch callback (:func:`plan_coarse`).
    """
    config = config or CoarsePlannerConfig()
    if surface_z_m is None:
        zs = np.nonzero(volume.covered.any(axis=(1, 2)))[0]
        if len(zs) == 0:
            raise DataError("the volume has no covered voxel; nothing to plan on")
        surface_z_m = float(volume.origin_m[2] + (zs.max() + 0.5) * volume.spacing_m[2])
    t0 = time.perf_counter()
    grid = make_pose_grid(volume.projection_mask(), config, surface_z_m, geometry.width_m, geometry.depth_m)
    t_grid = time.perf_counter() - t0
    rows, cols = virtual_slice_shape((geometry.rows, geometry.cols), input_size, config.slice_oversample)
    sliced = ImageGeometry(width_m=geometry.width_m, depth_m=geometry.depth_m, rows=rows, cols=cols)
    reward_fn = VolumeSliceReward(volume, sliced, score, slicer, upsample=(geometry.rows // rows, geometry.cols // cols))
    result = plan_coarse(grid, reward_fn, config, progress=progress, tilt_prior=tilt_prior)
    result.slice_shape = (rows, cols)
    result.timings_s["grid"] += t_grid
    result.timings_s["total"] += t_grid
    return result
