"""The experts' probe tilt as a prior of the acquisition loop.

Why: the organs here are nearly symmetric about their long axes, so a reward of the image alone scores
planes through the long axis alike whatever the probe's tilt about it; in a 60-trial
experiment without this prior the heart at 90 deg ended 10 deg tilted in three of five trials, its coarse field's tilted
cell ahead of the untilted one by 0.002.  The demonstrations hold what the image does not: how the
experts held the probe at the end of each search.  This module learns that from their final poses and
turns it into a bounded penalty that the coarse planner and the fine search subtract from the rewards
they compare.

Tilt: ``rx`` of the pose vector (:func:`sonographer.geometry.probe_pose_from_vector`), the rotation about
the probe's long axis x_I away from pointing straight down the reference frame's -z (the phantom's
surface normal: every reference frame here has z up and the phantom's top face horizontal).  The pose
``(x, y, z, rx, ry, rz + pi)`` images the same plane as ``(x, y, z, -rx, ry, rz)`` (mirrored), so the
prior compares a pose's tilt with the experts' up to that sign (:meth:`TiltPrior.penalty`).

Penalty: ``weight * (1 - exp(-(rx - c)^2 / (2 s^2)))`` with ``c`` the experts' mean final tilt and ``s``
their spread, at least one coarse-grid step: bounded by ``weight``, so a plane the reward clearly prefers
still wins; among near-ties the one held as the experts held the probe does.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from sonographer.errors import DataError
from sonographer.geometry import probe_vector_from_pose


def final_tilts(X_RefI_final: np.ndarray) -> np.ndarray:
    """Tilts ``(rx, ry)`` (N, 2), radians, of final probe poses ``X_RefI`` (N, 4, 4) (reference z up)."""
    X = np.asarray(X_RefI_final, dtype=float).reshape(-1, 4, 4)
    return np.array([probe_vector_from_pose(x)[3:5] for x in X]).reshape(-1, 2)


def fit_tilt_prior(demos: Sequence, min_demos: int = 2) -> dict:
    """The experts' final tilt from demonstrations (objects with ``name`` and ``X_RefI`` (N, 4, 4)).

    Returns a dict for the checkpoint (JSON-able, degrees at this edge): ``rx_mean_deg``, ``rx_std_deg``
    (sample standard deviation), ``ry_mean_deg``, ``ry_std_deg``, ``n``, ``demonstrations``.

    Raises:
        DataError: fewer than ``min_demos`` demonstrations, or a final pose that does not point down.
    """
    if len(demos) < min_demos:
        raise DataError(f"the tilt prior needs at least {min_demos} demonstrations, got {len(demos)}")
    finals = np.array([np.asarray(d.X_RefI, float)[-1] for d in demos])
    down = finals[:, 2, 2]  # z_I . z_Ref: -1 pointing straight down
    if np.any(down > -0.5):
        bad = [d.name for d, z in zip(demos, down) if z > -0.5]
        raise DataError(f"demonstrations {', '.join(bad)} end with the probe tilted more than 60 deg from "
                        "pointing down the reference frame's -z; their poses are not in a z-up frame")
    tilts = np.degrees(final_tilts(finals))
    return {"rx_mean_deg": float(tilts[:, 0].mean()), "rx_std_deg": float(tilts[:, 0].std(ddof=1)),
            "ry_mean_deg": float(tilts[:, 1].mean()), "ry_std_deg": float(tilts[:, 1].std(ddof=1)),
            "n": int(len(demos)), "demonstrations": [str(d.name) for d in demos]}


@dataclass(frozen=True)
class TiltPrior:
    """A bounded penalty on the probe's tilt ``rx`` away from the experts' (see the module docstring).

    Attributes:
        center_rad: the experts' mean final tilt ``c``, radians.
        scale_rad: the penalty's width ``s``, radians (> 0).
        weight: the largest penalty, reward units (>= 0; 0 = off).
    """

    center_rad: float
    scale_rad: float
    weight: float

    def __post_init__(self) -> None:
        if not (math.isfinite(self.center_rad) and math.isfinite(self.scale_rad) and self.scale_rad > 0):
            raise DataError(f"a tilt prior needs a finite centre and a positive scale, got "
                            f"{self.center_rad}, {self.scale_rad}")
        if not (math.isfinite(self.weight) and self.weight >= 0):
            raise DataError(f"a tilt prior's weight must be >= 0, got {self.weight}")

    @classmethod
    def from_record(cls, record: dict, weight: float, min_scale_rad: float) -> "TiltPrior":
        """From :func:`fit_tilt_prior`'s dict: centre its ``rx_mean_deg``, scale its ``rx_std_deg`` but at
        least ``min_scale_rad`` (one coarse-grid step, so that neighbouring grid tilts are not treated
        as far apart however consistent the experts were)."""
        try:
            center, spread = math.radians(float(record["rx_mean_deg"])), math.radians(float(record["rx_std_deg"]))
        except (KeyError, TypeError, ValueError) as error:
            raise DataError(f"bad tilt prior record {record!r} ({error})") from None
        spread = spread if math.isfinite(spread) else 0.0
        return cls(center_rad=center, scale_rad=max(spread, float(min_scale_rad)), weight=float(weight))

    def penalty(self, rx: np.ndarray | float) -> np.ndarray:
        """Penalty (same shape as ``rx``, radians) in reward units, in [0, weight]: the smaller of the
        penalties of ``rx`` and ``-rx`` (the probe turned by 180 deg about z_I images the same plane with
        the tilt's sign flipped)."""
        d = self._distance(rx)
        return self.weight * (1.0 - np.exp(-0.5 * (d / self.scale_rad) ** 2))

    def within(self, rx: float, sigmas: float) -> bool:
        """Whether tilt ``rx`` (rad) lies within ``sigmas`` scales of the experts' centre, up to the sign
        (as :meth:`penalty`): a tilt the experts' final poses support."""
        return bool(self._distance(rx) <= float(sigmas) * self.scale_rad)

    def _distance(self, rx: np.ndarray | float) -> np.ndarray:
        """|rx - c| or |-rx - c|, whichever is smaller (rad, same shape as ``rx``): the tilt's distance from
        the experts' centre, up to the sign of the tilt."""
        rx = np.asarray(rx, dtype=float)
        return np.minimum(np.abs(rx - self.center_rad), np.abs(-rx - self.center_rad))

    def to_report(self) -> dict:
        """Degrees at the report's edge: ``center_deg``, ``scale_deg``, ``weight``."""
        return {"center_deg": math.degrees(self.center_rad), "scale_deg": math.degrees(self.scale_rad),
                "weight": self.weight}


def loop_tilt_prior(record: dict | None, weight: float, rx_step_rad: float) -> TiltPrior | None:
    """The acquisition loop's tilt prior: from a checkpoint's tilt record (``Checkpoint.tilt_prior``)
    with ``planner.tilt_prior_weight`` and the coarse grid's R_x step as the smallest scale; None when
    the weight is 0 or the checkpoint has no record."""
    if not weight or record is None:
        return None
    return TiltPrior.from_record(record, weight, rx_step_rad)
