"""Scanner artifacts and display processing of the scanner formation, as small pure functions.

Each works on acoustic images (depth samples x scan lines, row 0 at the probe face) or on display
images, float32 unless stated.  Used by :mod:`sonographer.imaging.scanner` only.

Units: metres, dB where named.
"""

from __future__ import annotations

import cv2
import numpy as np


def tgc_curve_db(depths_m: np.ndarray, depth_m: float, sliders_db: tuple[float, ...]) -> np.ndarray:
    """User TGC (dB, float32 like ``depths_m``): slider gains at evenly spaced depths from 0 to
    ``depth_m`` (the first at the face, the last at the bottom), linear in between."""
    s = np.asarray(sliders_db, dtype=float)
    if s.size == 0:
        return np.zeros_like(depths_m, dtype=np.float32)
    if s.size == 1:
        return np.full(np.shape(depths_m), s[0], dtype=np.float32)
    knots = np.linspace(0.0, depth_m, s.size)
    return np.interp(depths_m, knots, s).astype(np.float32)


def edge_contact_lines(coupled: np.ndarray, force_N: float, max_lines: int, full_force_N: float) -> np.ndarray:
    """The coupled lines (bool (lines,)) after partial contact loss at the footprint's ends.

    The ends of the coupled run of lines press least on the surface: ``round(max_lines (1 - F / F_full))``
    lines are lost at each end of it (none at or above ``full_force_N``).
    """
    out = np.asarray(coupled, dtype=bool).copy()
    n = int(round(max_lines * float(np.clip(1.0 - force_N / max(full_force_N, 1e-9), 0.0, 1.0))))
    idx = np.flatnonzero(out)
    if n <= 0 or idx.size == 0:
        return out
    out[idx[0]:idx[0] + n] = False
    out[max(idx[-1] - n + 1, 0):idx[-1] + 1] = False
    return out


def near_field_amplitude(depths_m: np.ndarray, level_db: float, length_m: float) -> np.ndarray:
    """Amplitude (float32) of near-field clutter: ``10^(level/20) exp(-z / length)``."""
    return (10 ** (level_db / 20) * np.exp(-np.asarray(depths_m) / max(length_m, 1e-6))).astype(np.float32)


def reverberate(env2: np.ndarray, layer_samples: int, level_db: float, copies: int = 3, line_shift: int = 3) -> None:
    """Adds reverberation copies in place to an acoustic intensity image (samples, lines).

    The echoes of the first ``layer_samples`` samples (the layer between the face and the first strong
    interface) bounce between that layer and the face: copy k (1..copies) lands k layers deeper,
    ``k x level_db`` down, shifted by ``k x line_shift`` lines (incoherent with the original).
    """
    n = env2.shape[0]
    if layer_samples < 1 or copies < 1:
        return
    band = env2[:layer_samples].copy()
    for k in range(1, copies + 1):
        lo = k * layer_samples
        if lo >= n:
            break
        hi = min(n, lo + layer_samples)
        env2[lo:hi] += np.float32(10 ** (k * level_db / 10)) * np.roll(band[:hi - lo], k * line_shift, axis=1)


def speckle_filter(image: np.ndarray, strength: float) -> np.ndarray:
    """Edge-preserving speckle reduction of a uint8 image: blends a 5 x 5 mean into it where the local
    gradient is small (flat speckle), keeps edges.  ``strength`` 0 returns the image unchanged."""
    if strength <= 0:
        return image
    img = image.astype(np.float32)
    mean = cv2.blur(img, (5, 5))
    gx = cv2.Sobel(mean, cv2.CV_32F, 1, 0, ksize=3)
    gz = cv2.Sobel(mean, cv2.CV_32F, 0, 1, ksize=3)
    edge = np.sqrt(gx * gx + gz * gz)
    w = np.float32(min(strength, 1.0)) * np.exp(-edge / np.float32(40.0))
    return np.clip(img + w * (mean - img) + 0.5, 0, 255).astype(np.uint8)


def persist(previous: np.ndarray | None, image: np.ndarray, a: float) -> np.ndarray:
    """Frame persistence ``y = a y_prev + (1 - a) x`` (float32); the first frame passes through."""
    x = image.astype(np.float32)
    if previous is None or a <= 0 or previous.shape != x.shape:
        return x
    return np.float32(a) * previous + np.float32(1.0 - a) * x
