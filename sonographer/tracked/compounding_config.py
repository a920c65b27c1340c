"""The compounding core's configuration, as plain dataclasses in SI units: :class:`CompoundingConfig` and
its :class:`HoleFillingElement` list.

Nothing here reads files: :mod:`sonographer.tracked.plus_config` turns a PLUS device-set XML into these
(:func:`~sonographer.tracked.plus_config.config_from_plus`) and back
(:func:`~sonographer.tracked.plus_config.plus_settings`); :func:`sonographer.tracked.compounding.compound`
takes them as they are.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from sonographer.errors import ConfigError

INTERPOLATIONS = ("linear", "nearest")
COMPOUNDINGS = ("mean", "maximum", "latest")
HOLE_FILLING_TYPES = ("STICK", "DISTANCE_WEIGHT_INVERSE", "NEAREST_NEIGHBOR", "GAUSSIAN", "GAUSSIAN_ACCUMULATION")


@dataclass(frozen=True)
class HoleFillingElement:
    """One PLUS ``HoleFillingElement``; elements are tried in order until one fills the voxel.

    Attributes:
        type: one of ``HOLE_FILLING_TYPES``.
        size: kernel edge length in voxels (odd) for the kernel methods.
        min_known_ratio: ``MinimumKnownVoxelsRatio``: the kernel fills a hole only where more than this
            fraction of its voxels are known.
        stdev: Gaussian standard deviation in voxels (GAUSSIAN*).
        stick_length_limit: ``StickLengthLimit`` in voxels (STICK).
        number_of_sticks: ``NumberOfSticksToUse`` (STICK).
    """

    type: str
    size: int = 3
    min_known_ratio: float = 0.0
    stdev: float = 1.0
    stick_length_limit: int = 9
    number_of_sticks: int = 1


@dataclass(frozen=True)
class CompoundingConfig:
    """How to compound a sweep (SI units; PLUS's names in brackets).

    Attributes:
        spacing_m: (dx, dy, dz) voxel size, metres [OutputSpacing].
        interpolation: ``"linear"`` (trilinear splat) or ``"nearest"`` [Interpolation].
        compounding: ``"mean"``, ``"maximum"`` or ``"latest"`` [CompoundingMode].
        clip_origin_px / clip_size_px: clip rectangle (col, row) origin and size in pixels, or None
            for the whole image [ClipRectangleOrigin/Size].
        hole_filling: hole-filling elements tried in order; empty for none [FillHoles, HoleFilling].
        output_origin_m / output_size: an explicit grid (origin (3,) metres, size (nx, ny, nz)) instead
            of the automatic one [OutputOrigin, OutputExtent].
        skip_interval: use every n-th frame [SkipInterval].
        pixel_rejection_threshold: pixels darker than this grey level are not pasted, or None
            [PixelRejectionThreshold].
        fan_angles_deg: (left, right) fan edge angles for curvilinear images, or None for no fan
            clipping [FanAnglesDeg]; with ``fan_origin_px`` (col, row) [FanOriginPixel] and the radii
            ``fan_radius_start_px`` / ``fan_radius_stop_px`` [FanRadiusStartPixel / StopPixel].
    """

    spacing_m: tuple[float, float, float] = (5e-4, 5e-4, 5e-4)
    interpolation: str = "linear"
    compounding: str = "maximum"
    clip_origin_px: tuple[int, int] | None = None
    clip_size_px: tuple[int, int] | None = None
    hole_filling: tuple[HoleFillingElement, ...] = ()
    output_origin_m: tuple[float, float, float] | None = None
    output_size: tuple[int, int, int] | None = None
    skip_interval: int = 1
    pixel_rejection_threshold: float | None = None
    fan_angles_deg: tuple[float, float] | None = None
    fan_origin_px: tuple[float, float] = (0.0, 0.0)
    fan_radius_start_px: float = 0.0
    fan_radius_stop_px: float = 500.0

    def __post_init__(self) -> None:
        spacing = np.asarray(self.spacing_m, dtype=float)
        if spacing.shape != (3,) or not np.all(np.isfinite(spacing)) or np.any(spacing <= 0):
            raise ConfigError(f"compounding spacing must be 3 positive lengths, got {self.spacing_m}")
        if self.interpolation not in INTERPOLATIONS:
            raise ConfigError(f"interpolation {self.interpolation!r}; use one of {', '.join(INTERPOLATIONS)}")
        if self.compounding not in COMPOUNDINGS:
            raise ConfigError(f"compounding {self.compounding!r}; use one of {', '.join(COMPOUNDINGS)}")
        if (self.clip_origin_px is None) != (self.clip_size_px is None):
            raise ConfigError("give both clip_origin_px and clip_size_px, or neither")
        if (self.output_origin_m is None) != (self.output_size is None):
            raise ConfigError("give both output_origin_m and output_size, or neither")
        if self.skip_interval < 1:
            raise ConfigError(f"skip_interval must be >= 1, got {self.skip_interval}")

    def to_dict(self) -> dict[str, Any]:
        """JSON-friendly description (mm for lengths, as reports use)."""
        return {
            "spacing_mm": [1000.0 * s for s in self.spacing_m], "interpolation": self.interpolation,
            "compounding": self.compounding,
            "clip_origin_px": None if self.clip_origin_px is None else list(self.clip_origin_px),
            "clip_size_px": None if self.clip_size_px is None else list(self.clip_size_px),
            "hole_filling": [e.__dict__ for e in self.hole_filling], "skip_interval": self.skip_interval,
            "pixel_rejection_threshold": self.pixel_rejection_threshold,
            "fan_angles_deg": None if self.fan_angles_deg is None else list(self.fan_angles_deg),
            "fan_origin_px": list(self.fan_origin_px), "fan_radius_start_px": self.fan_radius_start_px,
            "fan_radius_stop_px": self.fan_radius_stop_px,
        }
