"""Last frames scored under small image changes: how much a reward depends on what it should not.

Two probes of each demonstration's recorded last frame (at the standard plane):

- row shifts: the image moved up (positive) or down by whole rows
  (:func:`sonographer.models.checkpoint.shift_rows`: the edge row is repeated into the rows that open up).
  One row of a 128-row live image is a fraction of a millimetre of depth, so a reward a sonographer would
  accept changes little;
- edge bands: a black band of a fraction of the columns at the left edge and, separately, at the right
  edge (:func:`sonographer.models.augment.blacken_edge_band`), as the images show when one end of the probe
  face lifts off; the two are averaged.  A reward that ranks what the image shows, not how much of it is
  dark, stays high while the target is still in view.

Both return, per folder of demonstrations, each demonstration's rewards (one per shift or width) and their
mean over the folder.
"""

from __future__ import annotations

import functools
from typing import Callable, Sequence

import numpy as np

from sonographer.errors import SonographerError


def shifted_rows(image: np.ndarray, rows: int) -> np.ndarray:
    """``image`` (rows, cols) uint8 moved up by ``rows`` (down when negative), edge rows repeated."""
    from sonographer.models.checkpoint import shift_rows

    return shift_rows(image[None], rows)[0]


def edge_banded(image: np.ndarray, fraction: float, left: bool) -> np.ndarray:
    """``image`` (rows, cols) uint8 with the ``fraction`` of its columns nearest one edge set to 0."""
    from sonographer.models.augment import blacken_edge_band

    return blacken_edge_band(image, int(round(fraction * image.shape[1])), left)


def row_shift_scores(score: Callable[[np.ndarray], np.ndarray], folders: Sequence, shifts: Sequence[int],
                     image_rows: int) -> list[dict]:
    """Per folder ``{"demos", "demonstrations": [{"name", "rewards"}], "mean"}``, one reward per shift.

    Args:
        score: reward of a uint8 stack (N, rows, cols) -> (N,).
        folders: demonstration folders (or files) loaded one entry at a time.
        shifts: whole-row shifts (positive: content moved up).
        image_rows: the image height the scorer expects; every |shift| must be below it.
    """
    from sonographer.models.datasets import load_demonstrations
    from sonographer.models.evaluation import last_frame_variants

    if not shifts or max(abs(int(s)) for s in shifts) >= image_rows:
        raise SonographerError(f"row shifts must be given and smaller than the {image_rows} image rows, got "
                               f"{list(shifts)}")
    variants = [functools.partial(shifted_rows, rows=int(s)) for s in shifts]
    return [{"demos": str(folder), **last_frame_variants(score, load_demonstrations([folder]), variants)}
            for folder in folders]


def edge_band_scores(score: Callable[[np.ndarray], np.ndarray], folders: Sequence,
                     widths: Sequence[float]) -> list[dict]:
    """Per folder ``{"demos", "demonstrations": [{"name", "rewards", "left_right"}], "mean"}``: per band
    width (a fraction of the columns in [0, 1)) the mean of the left-band and right-band rewards
    (``rewards``) and both (``left_right``, [[left, right] per width])."""
    from sonographer.models.datasets import load_demonstrations
    from sonographer.models.evaluation import last_frame_variants

    if not widths or any(not 0.0 <= w < 1.0 for w in widths):
        raise SonographerError(f"band widths are fractions of the columns in [0, 1), got {list(widths)}")
    variants = [functools.partial(edge_banded, fraction=float(w), left=left) for w in widths for left in (True, False)]
    entries = []
    for folder in folders:
        entry = last_frame_variants(score, load_demonstrations([folder]), variants)
        for row in entry["demonstrations"]:
            row["left_right"] = np.reshape(row["rewards"], (-1, 2)).tolist()
            row["rewards"] = np.mean(row["left_right"], axis=1).tolist()
        entry["mean"] = np.mean([r["rewards"] for r in entry["demonstrations"]], axis=0).tolist()
        entries.append({"demos": str(folder), **entry})
    return entries
