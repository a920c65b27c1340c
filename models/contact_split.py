"""How much of a reward evaluation's Spearman comes from frames with partial contact loss.

A frame's black columns (every pixel 0) are where the probe face has no contact.  Given a ``sonographer
reward evaluate`` report and the demonstrations it scored, each demonstration's Spearman is recomputed on
the evaluated frames with at most a given number of black columns.  A diagnostic beside the evaluation's
Spearman over all frames, not a replacement for it.
"""

from __future__ import annotations

from typing import Mapping

import numpy as np

from sonographer.errors import DataError


def contact_split(report: dict, demos: Mapping, max_black_columns: int) -> dict:
    """Per demonstration of ``report`` the Spearman over all its evaluated frames (``spearman``, as
    reported), over those with at most ``max_black_columns`` black columns (``spearman_full_contact``), and
    the fraction of evaluated frames with more (``contact_loss_fraction``); and the means of the three.

    Args:
        report: a reward evaluation report: ``demonstrations`` rows with ``name``, ``spearman``,
            ``frame_index``, ``reward`` and ``reference``.
        demos: a demonstration's name -> :class:`~sonographer.models.datasets.Demonstration` (its
            ``frames``, (N, rows, cols) uint8).
        max_black_columns: a frame with more black columns counts as contact loss.

    Raises:
        DataError: a demonstration of the report is missing from ``demos``, or has fewer frames than the
            report's frame indices.
    """
    from sonographer.models.augment import black_columns
    from sonographer.models.evaluation import spearman

    rows = []
    for row in report["demonstrations"]:
        if row["name"] not in demos:
            raise DataError(f"demonstration {row['name']} of the evaluation report is not in the given demonstrations")
        frames = demos[row["name"]].frames
        index = np.asarray(row["frame_index"], int)
        if index.size and index.max() >= len(frames):
            raise DataError(f"{row['name']}: the report's frame {index.max()} is beyond its {len(frames)} "
                            "frames (another recording of that name?)")
        keep = np.array([black_columns(frames[i]) <= max_black_columns for i in index], bool)
        reward, reference = np.asarray(row["reward"], float), np.asarray(row["reference"], float)
        rows.append({"name": row["name"], "spearman": float(row["spearman"]),
                     "spearman_full_contact": spearman(reward[keep], reference[keep]),
                     "contact_loss_fraction": float(1.0 - keep.mean()) if keep.size else float("nan")})
    mean = {key: float(np.nanmean([r[key] for r in rows])) if rows else float("nan")
            for key in ("spearman", "spearman_full_contact", "contact_loss_fraction")}
    return {"max_black_columns": int(max_black_columns), "demonstrations": rows, **mean}
