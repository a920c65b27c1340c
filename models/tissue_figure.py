"""Last-frame reward against how much of a structure the last frame shows, as one figure.

Reads end-frame reports (:func:`sonographer.models.end_frames.end_frame_scores` with a tissue, as written by
``sonographer reward end-frames --tissue NAME --report PATH``) and draws, one colour per report:

- left: each demonstration's recorded last-frame reward (``station_last``) against the share of that frame
  showing the tissue (``tissue_fraction``), with the rank correlation of the two in the legend;
- right (when reports hold ``standard_across_plane`` with tissue fractions): the reward of the standard
  pose moved out of its plane (solid) and the tissue share there (dashed, right axis) against the offset.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Sequence

import numpy as np

from sonographer.errors import DataError


def load_end_frames_report(path: str | Path) -> dict:
    """The end-frame report at ``path``; DataError when unreadable or without a tissue share per demonstration."""
    try:
        report = json.loads(Path(path).read_text())
    except (OSError, json.JSONDecodeError) as error:
        raise DataError(f"cannot read the end-frame report {path}: {error}") from None
    rows = report.get("demonstrations") if isinstance(report, dict) else None
    if not rows or any("tissue_fraction" not in row or "station_last" not in row for row in rows):
        raise DataError(f"{path}: no tissue_fraction per demonstration; write it with "
                        "'sonographer reward end-frames --tissue NAME --report PATH'")
    return report


def rank_correlation(x: Sequence[float], y: Sequence[float]) -> float:
    """Spearman's rank correlation of x and y (nan when either is constant or has fewer than two values)."""
    from scipy.stats import spearmanr

    if len(x) < 2 or np.ptp(x) == 0 or np.ptp(y) == 0:
        return float("nan")
    return float(spearmanr(x, y)[0])


def tissue_summary(reports: Sequence[tuple[str, dict]]) -> dict:
    """Per label: demonstration count, rank correlation of tissue share and last-frame reward, and the
    median tissue share; the figure's numbers, for a JSON report."""
    out = {}
    for label, report in reports:
        fraction = [row["tissue_fraction"] for row in report["demonstrations"]]
        reward = [row["station_last"] for row in report["demonstrations"]]
        out[label] = {"count": len(reward), "rank_correlation": rank_correlation(fraction, reward),
                      "median_tissue_fraction": float(np.median(fraction))}
    return out


def draw_tissue_figure(reports: Sequence[tuple[str, dict]], out: str | Path) -> None:
    """Writes the figure of ``reports`` ((label, report) pairs) to ``out`` (a .png/.pdf/.svg path)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tissue = reports[0][1].get("tissue") or "tissue"
    across = [(label, report["standard_across_plane"]) for label, report in reports
              if "tissue_fraction" in (report.get("standard_across_plane") or {})]
    fig, axes = plt.subplots(1, 2 if across else 1, figsize=(11 if across else 5.5, 4.2), squeeze=False)
    ax = axes[0, 0]
    for k, (label, report) in enumerate(reports):
        fraction = [100 * row["tissue_fraction"] for row in report["demonstrations"]]
        reward = [row["station_last"] for row in report["demonstrations"]]
        ax.scatter(fraction, reward, color=f"C{k}", label=f"{label} (n = {len(reward)}, "
                   f"rank corr. {rank_correlation(fraction, reward):+.2f})")
    ax.axhline(0.9, color="0.6", lw=0.8, ls=":")
    ax.set_xlabel(f"{tissue} in the last frame (% of pixels)")
    ax.set_ylabel("last-frame reward")
    ax.set_ylim(min(0.6, ax.get_ylim()[0]), 1.02)
    ax.legend(fontsize=8, loc="lower right")
    if across:
        ax = axes[0, 1]
        twin = ax.twinx()
        for k, (label, section) in enumerate(across):
            ax.plot(section["offsets_mm"], section["rewards"], "o-", color=f"C{k}", label=f"{label}: reward")
            twin.plot(section["offsets_mm"], [100 * v for v in section["tissue_fraction"]], "s--", color=f"C{k}",
                      alpha=0.6, label=f"{label}: {tissue}")
        ax.set_xlabel("standard pose moved along y_I (mm)")
        ax.set_ylabel("reward")
        twin.set_ylabel(f"{tissue} (% of pixels), dashed")
        ax.legend(fontsize=8, loc="lower left")
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)
