"""How much does a last frame's reward depend on partial contact loss?

Each demonstration's recorded last frame (at the standard plane) is scored with a black band of a given
fraction of the columns at its left edge and, separately, at its right edge
(:func:`sonographer.models.augment.blacken_edge_band`), as the station's images show when one end of the
probe face lifts off.  The two are averaged.  A reward that ranks what the image shows, and not how much of
it is dark, stays high while the target is still in view.
Prints, per folder, the mean over its demonstrations for every band width.  Usage::

    python scripts/reward_contact_loss.py --model models/checkpoints/mi_gpsr_vessel_multi.pt \\
        --demos runs/demos_ext/vessel_seen_test10 [--widths 0 0.1 0.2 0.3 0.4 0.5] [--report PATH]
"""

from __future__ import annotations

import argparse
import functools
import sys

import numpy as np


def _banded(image: np.ndarray, fraction: float, left: bool) -> np.ndarray:
    from sonographer.models.augment import blacken_edge_band

    return blacken_edge_band(image, int(round(fraction * image.shape[1])), left)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--model", required=True, help="reward checkpoint")
    parser.add_argument("--demos", nargs="+", required=True, metavar="DIR", help="folders of demonstrations")
    parser.add_argument("--widths", nargs="+", type=float, default=[0.0, 0.1, 0.2, 0.3, 0.4, 0.5],
                        metavar="F", help="band widths, fractions of the columns in [0, 1) (default 0..0.5)")
    parser.add_argument("--report", help="JSON report path")
    args = parser.parse_args(argv)

    import torch

    torch.set_num_threads(1)
    from sonographer.errors import SonographerError
    from sonographer.models.datasets import load_demonstrations
    from sonographer.models.evaluation import last_frame_variants
    from sonographer.models.scoring import RewardScorer
    from sonographer.reporting import write_json_report

    try:
        if any(not 0.0 <= w < 1.0 for w in args.widths):
            raise SonographerError(f"--widths are fractions of the columns in [0, 1), got {args.widths}")
        scorer = RewardScorer.from_checkpoint(args.model)
        variants = [functools.partial(_banded, fraction=w, left=left) for w in args.widths for left in (True, False)]
        folders = []
        for folder in args.demos:
            entry = last_frame_variants(scorer.score, load_demonstrations([folder]), variants)
            for row in entry["demonstrations"]:  # left and right band of each width -> their mean
                row["left_right"] = np.reshape(row["rewards"], (-1, 2)).tolist()
                row["rewards"] = np.mean(row["left_right"], axis=1).tolist()
            entry["mean"] = np.mean([r["rewards"] for r in entry["demonstrations"]], axis=0).tolist()
            folders.append({"demos": folder, **entry})
    except SonographerError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    print(f"mean last-frame reward with a black band of {args.widths} of the columns at one edge (left/right mean)")
    for entry in folders:
        print(f"{entry['demos']:40s} " + " ".join(f"{v:.3f}" for v in entry["mean"]))
    if args.report:
        write_json_report(args.report, {"model": args.model, "band_widths": list(args.widths), "folders": folders})
    return 0


if __name__ == "__main__":
    sys.exit(main())
