"""Navigation accuracy against the phantom's ground truth (paper, "Results" section).

All poses are ``X_AI`` (4, 4) probe imaging-frame poses in one frame A (W or Ph), metres; the ground
truth is given in the same frame.

Vessel ("line" target):
    ``e_d`` - distance between the vessel centerline and the imaging plane, measured where the plane
    is looked at: take the point ``Q`` of the centerline nearest to the probe's beam axis (the line
    through the probe-face centre along z_I), ``e_d = |y_I . (Q - p_AI)|`` (y_I is the plane's normal).
    This is what the paper measures through the vessel's centroid in the image; sliding the probe
    along the vessel costs nothing (the line target's slack).
    ``e_r`` - angle between the probe's long axis x_I and the centerline, in [0, 90] degrees (a line
    has no direction).

Organ ("point" target):
    position error - distance between the probe-face centres in the horizontal x-y plane of A (the
    height is set by the contact-force controller, not the planner); the 3-D distance is reported too.
    rotation error - angle of the relative rotation to the standard pose, taking the smaller of the
    two orientations that image the same plane (the probe turned by 180 degrees about its beam axis
    gives the mirrored image of the same plane).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sonographer.geometry import rot_z


@dataclass(frozen=True)
class PlaneError:
    """Errors of one final probe pose.

    Attributes:
        position_m: e_d for a vessel, horizontal position error for an organ, metres.
        rotation_rad: e_r for a vessel, rotation error for an organ, radians.
        position_3d_m: the 3-D distance used for organs (for vessels equal to ``position_m``).
    """

    position_m: float
    rotation_rad: float
    position_3d_m: float

    def as_report(self) -> dict[str, float]:
        """{"e_d_mm", "e_r_deg", "e_3d_mm"} in report units."""
        return {"e_d_mm": self.position_m * 1e3, "e_r_deg": float(np.degrees(self.rotation_rad)),
                "e_3d_mm": self.position_3d_m * 1e3}


def vessel_errors(X_AI: np.ndarray, p_AC: np.ndarray, d_A: np.ndarray) -> PlaneError:
    """``e_d`` and ``e_r`` of probe pose ``X_AI`` to the vessel centerline through ``p_AC`` along ``d_A``.

    Args:
        X_AI: (4, 4) probe imaging-frame pose, metres.
        p_AC: (3,) a point on the centerline, metres.
        d_A: (3,) direction of the centerline (any length > 0).
    """
    X = np.asarray(X_AI, dtype=float)
    d = np.asarray(d_A, dtype=float)
    d = d / np.linalg.norm(d)
    p_C = np.asarray(p_AC, dtype=float)
    o, x_I, y_I, z_I = X[:3, 3], X[:3, 0], X[:3, 1], X[:3, 2]
    # Closest points of the beam axis o + s z_I and the centerline p_C + t d.
    w0 = o - p_C
    b = float(z_I @ d)
    denom = 1.0 - b * b
    if denom < 1e-12:  # centerline along the beam: any point on it is nearest; use the one level with o
        t = float(w0 @ d)
    else:
        t = float((w0 @ d - b * (w0 @ z_I)) / denom)
    q = p_C + t * d
    e_d = abs(float(y_I @ (q - o)))
    e_r = float(np.arccos(np.clip(abs(x_I @ d), 0.0, 1.0)))
    return PlaneError(position_m=e_d, rotation_rad=e_r, position_3d_m=e_d)


def rotation_angle(R: np.ndarray) -> float:
    """Angle (radians, [0, pi]) of a 3 x 3 rotation matrix."""
    return float(np.arccos(np.clip((np.trace(R) - 1.0) / 2.0, -1.0, 1.0)))


def organ_errors(X_AI: np.ndarray, X_AIstar: np.ndarray) -> PlaneError:
    """Position and rotation error of ``X_AI`` to the standard pose ``X_AIstar`` (both (4, 4), metres)."""
    X = np.asarray(X_AI, dtype=float)
    S = np.asarray(X_AIstar, dtype=float)
    dp = X[:3, 3] - S[:3, 3]
    flipped = S[:3, :3] @ rot_z(np.pi)  # same plane, mirrored image
    angle = min(rotation_angle(S[:3, :3].T @ X[:3, :3]), rotation_angle(flipped.T @ X[:3, :3]))
    return PlaneError(position_m=float(np.linalg.norm(dp[:2])), rotation_rad=angle,
                      position_3d_m=float(np.linalg.norm(dp)))


def transform_line(X_BA: np.ndarray, p_AC: np.ndarray, d_A: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The line (point, direction) expressed in B instead of A."""
    X = np.asarray(X_BA, dtype=float)
    return X[:3, :3] @ np.asarray(p_AC, float) + X[:3, 3], X[:3, :3] @ np.asarray(d_A, float)


def phantom_errors(phantom, X_WPh: np.ndarray, X_WI: np.ndarray) -> PlaneError:
    """Errors of the world pose ``X_WI`` against a phantom's ground truth (vessel line or organ pose).

    Args:
        phantom: a ``sonographer.imaging.phantoms.Phantom`` (``target_kind`` "line" or "point").
        X_WPh: (4, 4) pose of the phantom frame in W.
        X_WI: (4, 4) final probe pose in W.
    """
    if phantom.target_kind == "line":
        p_PhC, d_Ph = phantom.centerline_Ph()
        p_WC, d_W = transform_line(X_WPh, p_PhC, d_Ph)
        return vessel_errors(X_WI, p_WC, d_W)
    X_WIstar = np.asarray(X_WPh, float) @ np.asarray(phantom.standard_pose_Ph(), float)
    return organ_errors(X_WI, X_WIstar)

