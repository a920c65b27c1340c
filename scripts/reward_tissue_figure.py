"""Last-frame reward against how much of a structure the last frame shows, as one PNG.

Reads reports of ``scripts/reward_end_frames.py --tissue NAME [--across-plane-mm ...] --report PATH`` and
draws, per report (``LABEL=REPORT``, one colour each):

- left: each demonstration's recorded last-frame reward (``station_last``) against the fraction of that
  frame showing the tissue (``tissue_fraction``), with the rank correlation of the two in the legend;
- right (when the reports have ``standard_across_plane``): the reward of the standard pose moved out of
  its plane (solid) and the tissue fraction there (dashed, right axis) against the offset.

Usage::

    python scripts/reward_tissue_figure.py --report unseen=docs/reports/reward/fourteenth/sinus/blind_kidney_unseen10.json \\
        --report seen=docs/reports/reward/fourteenth/sinus/blind_kidney_seen10.json --out sinus.png
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np


def load_report(text: str) -> tuple[str, dict]:
    """``LABEL=REPORT`` -> (label, report); ValueError naming what is missing."""
    label, sep, path = text.partition("=")
    if not sep or not label or not path:
        raise ValueError(f"--report must be LABEL=REPORT, got {text!r}")
    report = json.loads(Path(path).read_text())
    rows = report.get("demonstrations")
    if not rows or any("tissue_fraction" not in row for row in rows):
        raise ValueError(f"{path}: no tissue_fraction per demonstration; write it with "
                         "scripts/reward_end_frames.py --tissue NAME --report PATH")
    return label, report


def rank_correlation(x: list[float], y: list[float]) -> float:
    """Spearman's rank correlation of x and y (nan when either is constant)."""
    from scipy.stats import spearmanr

    if np.ptp(x) == 0 or np.ptp(y) == 0:
        return float("nan")
    return float(spearmanr(x, y)[0])


def draw(reports: list[tuple[str, dict]], out: Path) -> None:
    """Writes the figure of ``reports`` ((label, report) pairs) to ``out`` (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tissue = reports[0][1].get("tissue", "tissue")
    across = [(label, report["standard_across_plane"]) for label, report in reports
              if "tissue_fraction" in report.get("standard_across_plane", {})]
    fig, axes = plt.subplots(1, 2 if across else 1, figsize=(11 if across else 5.5, 4.2), squeeze=False)
    ax = axes[0, 0]
    for k, (label, report) in enumerate(reports):
        fraction = [100 * row["tissue_fraction"] for row in report["demonstrations"]]
        reward = [row["station_last"] for row in report["demonstrations"]]
        ax.scatter(fraction, reward, color=f"C{k}", label=f"{label} (n = {len(reward)}, "
                   f"rank corr. {rank_correlation(fraction, reward):+.2f})")
    ax.axhline(0.9, color="0.6", lw=0.8, ls=":")
    ax.set_xlabel(f"{tissue} in the last frame (% of pixels)")
    ax.set_ylabel("last-frame reward (calibrated)")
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
        ax.set_ylabel("reward (calibrated)")
        twin.set_ylabel(f"{tissue} (% of pixels), dashed")
        ax.legend(fontsize=8, loc="lower left")
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--report", dest="reports", action="append", required=True, metavar="LABEL=REPORT",
                        help="a reward_end_frames.py report written with --tissue (repeat)")
    parser.add_argument("--out", required=True, help="PNG to write (refused if it exists)")
    args = parser.parse_args(argv)
    try:
        out = Path(args.out)
        if out.exists():
            raise FileExistsError(f"{out} exists; choose another --out")
        draw([load_report(text) for text in args.reports], out)
    except (OSError, ValueError, KeyError) as error:
        print(f"reward_tissue_figure: error: {error}", file=sys.stderr)
        return 2
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
