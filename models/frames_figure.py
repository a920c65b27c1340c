"""A row of a recorded demonstration's frames at chosen times, as one image (to look at what a reward saw).

Each tile is the frame nearest a requested time, enlarged, captioned with its time and its number of black
columns (every pixel 0: that part of the probe face has no contact).
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from sonographer.errors import SonographerError

#: Caption strip above each tile and border around it, pixels.
CAPTION_PX = 24
BORDER_PX = 4


def nearest_frames(timestamps_s: np.ndarray, times_s: Sequence[float]) -> list[int]:
    """Index of the frame nearest each time (s, from the first frame's timestamp); a negative time, a whole
    number, picks the frame that many from the end (-1: the last).  SonographerError for a fractional
    negative time or one beyond the first frame."""
    timestamps_s = np.asarray(timestamps_s, float)
    elapsed = timestamps_s - timestamps_s[0]
    indices = []
    for t in times_s:
        if t < 0 and t != int(t):
            raise SonographerError(f"time {t:g}: a negative time counts whole frames from the end (-1: the last); "
                                   "give a whole number")
        index = len(elapsed) + int(t) if t < 0 else int(np.argmin(np.abs(elapsed - t)))
        if not 0 <= index < len(elapsed):
            raise SonographerError(f"time {t:g}: a negative time counts frames from the end; the demonstration "
                                   f"has {len(elapsed)} frames")
        indices.append(index)
    return indices


def frames_figure(frames: np.ndarray, timestamps_s: np.ndarray, indices: Sequence[int], scale: int = 2) -> np.ndarray:
    """The tiles of ``frames`` (N, rows, cols) uint8 at ``indices`` side by side, each enlarged ``scale``
    times with a caption strip; a uint8 image (rows * scale + 28, len(indices) * (cols * scale + 8))."""
    import cv2

    from sonographer.models.augment import black_columns

    if scale < 1:
        raise SonographerError(f"scale must be >= 1, got {scale}")
    elapsed = np.asarray(timestamps_s, float) - float(timestamps_s[0])
    tiles = []
    for i in indices:
        frame = frames[i]
        tile = cv2.resize(frame, (frame.shape[1] * scale, frame.shape[0] * scale), interpolation=cv2.INTER_NEAREST)
        tile = cv2.copyMakeBorder(tile, CAPTION_PX, BORDER_PX, BORDER_PX, BORDER_PX, cv2.BORDER_CONSTANT, value=255)
        caption = f"t={elapsed[i]:.1f}s, {black_columns(frame)} black cols"
        cv2.putText(tile, caption, (6, 17), cv2.FONT_HERSHEY_SIMPLEX, 0.45, 0, 1)
        tiles.append(tile)
    return np.hstack(tiles)
