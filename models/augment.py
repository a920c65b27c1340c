"""Training-time augmentation of B-mode images with the paper's settings (section III-C, eq. 10).

Seven transformations are applied in turn, each with its own probability and a magnitude drawn
uniformly from its range:

| transformation | magnitude | p |
|---|---|---|
| Gaussian blur | sigma 0.25 - 1.5 pixels | 0.1 |
| unsharp masking | amount 10 - 30 (percent of the high-pass added back, radius sigma 2 px) | 0.1 |
| Gaussian noise | sigma 1 - 10 grey levels | 0.1 |
| brightness | offset -25 - +25 grey levels | 0.1 |
| contrast (gamma) | gamma 0.5 - 3 | 0.1 |
| vertical-only crop | kept height fraction 0.8 - 0.9, resized back | 0.5 |
| horizontal flip | - | 0.1 |

One more, off by default (``gain_p = 0``; ``sonographer train --augment-gain``), not in the paper: a
display-gain change of ``gain_db`` dB applied as the log-compressed image responds to it, a grey-level
offset of ``255 / dynamic_range_db`` per dB clipped to [0, 255] (the synthesizer's
``pixel = 255 / DR (20 log10 env + gain - reference)``), applied first.  It covers the unseen phantoms'
48 dB against the training's 66 dB (-18 dB: 52 grey levels darker, with the dim speckle clipped to
black), which the paper's +-25 brightness at p = 0.1 does not.

Another, also off by default (``contact_loss_p = 0``; ``sonographer train --augment-contact-loss``), not in
the paper: partial contact loss, as the station shows it when one end of the probe face lifts off the
skin.  A band of ``contact_loss_width`` (fraction of the columns) at the left or the right edge, chosen
with equal odds, is set to black (0), applied after the gain change and before the paper's seven.  In the
station's recordings such bands are always contiguous from one edge, exactly 0, and 5-69 of 128 columns
wide (5th-95th percentile); the default width range 0.05-0.55 covers that.  Pairs keep their labels, so
the network learns to rank the visible part of the image and not how much of it is dark.

The crop is vertical only because the lateral position of the target is part of what the reward ranks.
The paper does not define the unsharp-masking magnitude's unit; here it is the percentage of the
high-pass image ``image - blur(image, 2 px)`` added back (PIL's ``UnsharpMask(percent=...)`` convention).
Images are uint8 (rows, cols) at the recorded resolution; the output is uint8 of the same shape.
Augmentation is for training data only.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class AugmentConfig:
    """Probabilities and magnitude ranges of the transformations (defaults: the paper's seven; the gain
    change is off)."""

    blur_sigma: tuple[float, float] = (0.25, 1.5)
    blur_p: float = 0.1
    sharpen_amount: tuple[float, float] = (10.0, 30.0)
    sharpen_p: float = 0.1
    noise_sigma: tuple[float, float] = (1.0, 10.0)
    noise_p: float = 0.1
    brightness: tuple[float, float] = (-25.0, 25.0)
    brightness_p: float = 0.1
    gamma: tuple[float, float] = (0.5, 3.0)
    gamma_p: float = 0.1
    crop_scale: tuple[float, float] = (0.8, 0.9)
    crop_p: float = 0.5
    flip_p: float = 0.1
    gain_db: tuple[float, float] = (-24.0, 6.0)
    gain_p: float = 0.0
    dynamic_range_db: float = 88.0
    contact_loss_width: tuple[float, float] = (0.05, 0.55)
    contact_loss_p: float = 0.0


def _uniform(rng: np.random.Generator, bounds: tuple[float, float]) -> float:
    return float(rng.uniform(bounds[0], bounds[1]))


def blacken_edge_band(image: np.ndarray, band_cols: int, left: bool) -> np.ndarray:
    """A copy of ``image`` (rows, cols) with its ``band_cols`` leftmost (``left``) or rightmost columns set
    to 0: partial contact loss as the station shows it."""
    out = np.array(image, copy=True)
    if band_cols > 0:
        if left:
            out[:, :band_cols] = 0
        else:
            out[:, out.shape[1] - band_cols:] = 0
    return out


def black_columns(image: np.ndarray) -> int:
    """Number of columns of ``image`` (rows, cols) whose every pixel is 0: the columns of the probe face
    that have no contact (what :func:`blacken_edge_band` makes)."""
    return int(np.count_nonzero(np.asarray(image).max(axis=0) == 0))


def _lose_contact(image: np.ndarray, rng: np.random.Generator, width: tuple[float, float]) -> np.ndarray:
    cols = image.shape[1]
    band = min(cols, max(1, int(round(_uniform(rng, width) * cols))))
    return blacken_edge_band(image, band, left=bool(rng.random() < 0.5))


def augment_image(image: np.ndarray, rng: np.random.Generator, config: AugmentConfig = AugmentConfig()
                  ) -> np.ndarray:
    """One randomly augmented copy of a uint8 image (rows, cols); ``image`` is not modified."""
    import cv2

    out = image.astype(np.float32)
    if config.gain_p and rng.random() < config.gain_p:
        out = np.clip(out + _uniform(rng, config.gain_db) * np.float32(255.0 / config.dynamic_range_db), 0.0, 255.0)
    if config.contact_loss_p and rng.random() < config.contact_loss_p:
        out = _lose_contact(out, rng, config.contact_loss_width)
    if rng.random() < config.blur_p:
        out = cv2.GaussianBlur(out, (0, 0), _uniform(rng, config.blur_sigma))
    if rng.random() < config.sharpen_p:
        amount = _uniform(rng, config.sharpen_amount) / 100.0
        out = out + amount * (out - cv2.GaussianBlur(out, (0, 0), 2.0))
    if rng.random() < config.noise_p:
        out = out + rng.normal(0.0, _uniform(rng, config.noise_sigma), out.shape).astype(np.float32)
    if rng.random() < config.brightness_p:
        out = out + _uniform(rng, config.brightness)
    if rng.random() < config.gamma_p:
        out = 255.0 * (np.clip(out, 0.0, 255.0) / 255.0) ** _uniform(rng, config.gamma)
    if rng.random() < config.crop_p:
        rows = out.shape[0]
        kept = max(2, int(round(_uniform(rng, config.crop_scale) * rows)))
        top = int(rng.integers(0, rows - kept + 1))
        out = cv2.resize(out[top: top + kept], (out.shape[1], rows), interpolation=cv2.INTER_LINEAR)
    if rng.random() < config.flip_p:
        out = out[:, ::-1]
    return np.clip(np.rint(out), 0, 255).astype(np.uint8)


def augment_batch(images: np.ndarray, rng: np.random.Generator, config: AugmentConfig = AugmentConfig()
                  ) -> np.ndarray:
    """Independently augmented copies of a uint8 stack (N, rows, cols)."""
    return np.stack([augment_image(image, rng, config) for image in images])
