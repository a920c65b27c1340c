"""Frames, poses and the probe's image-plane geometry, shared by every part of sonographer.

Frames (Drake monogram notation, ``X_AB`` = pose of frame B in frame A, a 4 x 4 homogeneous matrix
in metres in pure-numpy code, a ``RigidTransform`` in Drake code):

- ``W``  world.  The robot base (iiwa ``link_0``) is at the origin, z up.  The table top is the plane
  z = ``TABLE_TOP_Z``.
- ``Ph`` phantom.  Origin at the centre of the phantom's top surface, z up (out of the tissue), x along
  the phantom's length.  A point at depth d below the surface has z = -d.
- ``F``  the iiwa flange (0.045 m along link_7's z from link_7's origin).
- ``I``  the probe's imaging frame: origin at the centre of the probe face, x along the probe's long
  axis (the transducer array), y across it, z out of the face into the tissue (the beam direction).
- Image pixels: an image has ``rows`` along depth (row 0 at the probe face) and ``cols`` along the
  probe's long axis (col 0 at x_I = -width/2).  Pixel (row r, col c) has its centre at
  ``p_I = ((c + 0.5) * dx - width / 2, 0, (r + 0.5) * dz)`` with ``dx = width / cols`` and
  ``dz = depth / rows``.

Probe pose vectors: ``(x, y, z, rx, ry, rz)`` in metres and radians describe ``X_PhI`` (or ``X_WI``)
as ``p = (x, y, z)`` and ``R = Rz(rz) @ R_down @ Rx(rx) @ Ry(ry)`` where ``R_down = Rx(pi)`` points
the beam straight down with the long axis along +x.  So ``rz`` turns the probe about the vertical
(the paper's ^bR_z), ``rx`` tilts it about its long axis (^pR_x) and ``ry`` about its short axis.
``z`` is the height of the probe face: 0 on the phantom surface, negative when pressed in.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

TABLE_TOP_Z = 0.0
"""Height of the table top in W, metres."""

PROBE_WIDTH_M = 0.0375
"""Length of the linear probe's footprint along its long axis (x_I), metres."""

PROBE_THICKNESS_M = 0.010
"""Width of the probe's footprint across its long axis (y_I), metres."""


def rot_x(angle: float) -> np.ndarray:
    """3 x 3 rotation about x by ``angle`` radians."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(angle: float) -> np.ndarray:
    """3 x 3 rotation about y by ``angle`` radians."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(angle: float) -> np.ndarray:
    """3 x 3 rotation about z by ``angle`` radians."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


R_DOWN = rot_x(np.pi)
"""Orientation of a probe pointing straight down with its long axis along +x (z_I = -z)."""


def make_transform(R: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Returns the 4 x 4 homogeneous transform with rotation ``R`` (3 x 3) and translation ``p`` (3,)."""
    X = np.eye(4)
    X[:3, :3] = R
    X[:3, 3] = p
    return X


def invert_transform(X_AB: np.ndarray) -> np.ndarray:
    """Returns ``X_BA`` for a rigid 4 x 4 transform ``X_AB``."""
    R = X_AB[:3, :3]
    return make_transform(R.T, -R.T @ X_AB[:3, 3])


def probe_pose_from_vector(x: float, y: float, z: float, rx: float = 0.0, ry: float = 0.0,
                           rz: float = 0.0) -> np.ndarray:
    """Returns ``X_AI`` (4 x 4) for a probe pose vector in metres and radians (see module docstring)."""
    R = rot_z(rz) @ R_DOWN @ rot_x(rx) @ rot_y(ry)
    return make_transform(R, np.array([x, y, z], dtype=float))


def probe_vector_from_pose(X_AI: np.ndarray) -> np.ndarray:
    """Inverse of :func:`probe_pose_from_vector`: ``(x, y, z, rx, ry, rz)``, angles in (-pi, pi]."""
    Rm = X_AI[:3, :3]
    # Rm = Rz(rz) Rdown Rx(rx) Ry(ry).  Rdown Rx(rx) = Rx(pi + rx), so Rm = Rz(rz) Rx(a) Ry(ry), a = pi + rx.
    # z-x-y Euler angles: Rm[2,1] = sin(a); Rm[2,0] = -cos(a) sin(ry); Rm[2,2] = cos(a) cos(ry);
    # Rm[0,1] = -sin(rz) cos(a); Rm[1,1] = cos(rz) cos(a).
    # Choose the branch with cos(a) < 0 (probe pointing down, |rx| < pi/2).
    sin_a = np.clip(Rm[2, 1], -1.0, 1.0)
    cos_a = -np.sqrt(max(0.0, 1.0 - sin_a**2))
    a = np.arctan2(sin_a, cos_a)
    if abs(cos_a) < 1e-9:
        ry = 0.0
        rz = np.arctan2(Rm[1, 0], Rm[0, 0])
    else:
        ry = np.arctan2(-Rm[2, 0] / cos_a, Rm[2, 2] / cos_a)
        rz = np.arctan2(-Rm[0, 1] / cos_a, Rm[1, 1] / cos_a)
    rx = _wrap(a - np.pi)
    return np.array([X_AI[0, 3], X_AI[1, 3], X_AI[2, 3], rx, ry, _wrap(rz)])


def _wrap(angle: float) -> float:
    """``angle`` wrapped into (-pi, pi]."""
    wrapped = float((angle + np.pi) % (2 * np.pi) - np.pi)
    return float(np.pi) if wrapped == -np.pi else wrapped


@dataclass(frozen=True)
class ImageGeometry:
    """Geometry of a B-mode image in the probe's imaging frame I.

    Attributes:
        width_m: lateral extent along x_I (the probe footprint), metres.
        depth_m: imaging depth along z_I, metres.
        rows: pixels along depth.
        cols: pixels along the long axis.
    """

    width_m: float = PROBE_WIDTH_M
    depth_m: float = 0.050
    rows: int = 256
    cols: int = 256

    @property
    def dx(self) -> float:
        """Lateral pixel spacing, metres."""
        return self.width_m / self.cols

    @property
    def dz(self) -> float:
        """Axial pixel spacing, metres."""
        return self.depth_m / self.rows

    def X_IImage(self) -> np.ndarray:
        """4 x 4 transform from pixel coordinates (col, row, 0, 1) to I, metres.

        ``X_IImage @ [c, r, 0, 1]`` is the centre of pixel (row r, col c) in I.  Its columns are
        x_I * dx (one column step), z_I * dz (one row step), y_I and the origin of pixel (0, 0) at its
        corner shifted by half a pixel.
        """
        X = np.zeros((4, 4))
        X[0, 0] = self.dx
        X[2, 1] = self.dz
        X[1, 2] = 1.0
        X[:3, 3] = (0.5 * self.dx - self.width_m / 2, 0.0, 0.5 * self.dz)
        X[3, 3] = 1.0
        return X

    def pixel_centers_I(self) -> np.ndarray:
        """Pixel centres in I, shape (rows, cols, 3), metres."""
        x = (np.arange(self.cols) + 0.5) * self.dx - self.width_m / 2
        z = (np.arange(self.rows) + 0.5) * self.dz
        p = np.zeros((self.rows, self.cols, 3))
        p[..., 0] = x[None, :]
        p[..., 2] = z[:, None]
        return p

    def pixel_centers_in(self, X_AI: np.ndarray) -> np.ndarray:
        """Pixel centres in frame A for probe poses ``X_AI`` of shape (4, 4) or (N, 4, 4).

        Returns shape (rows, cols, 3) or (N, rows, cols, 3), metres.
        """
        p_I = self.pixel_centers_I().reshape(-1, 3)
        X = np.asarray(X_AI, dtype=float)
        if X.ndim == 2:
            return (p_I @ X[:3, :3].T + X[:3, 3]).reshape(self.rows, self.cols, 3)
        out = np.einsum("nij,pj->npi", X[:, :3, :3], p_I) + X[:, None, :3, 3]
        return out.reshape(X.shape[0], self.rows, self.cols, 3)
