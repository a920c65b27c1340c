"""How much does a last frame's reward depend on the image's exact vertical position?

Each demonstration's recorded last frame is shifted up (positive) or down by whole rows
(:func:`sonographer.models.checkpoint.shift_rows`: the edge row is repeated into the rows that open up)
and scored with a reward checkpoint.  A reward that a sonographer would accept does not change much when
the image moves by a fraction of a millimetre (one row of a 128-row live image is 0.43 mm for the 55 mm
ex-vivo preset, 0.39 mm for the 50 mm vascular one).
Prints, per folder, the mean over its demonstrations for every shift.  Usage::

    python scripts/reward_row_shifts.py --model models/checkpoints/mi_gpsr_kidney_multi.pt \\
        --demos runs/demos_ext/kidney_unseen10 [--shifts -4 -3 -2 -1 0 1 2 3 4] [--report PATH]
"""

from __future__ import annotations

import argparse
import functools
import sys

import numpy as np


def _shifted(image: np.ndarray, rows: int) -> np.ndarray:
    from sonographer.models.checkpoint import shift_rows

    return shift_rows(image[None], rows)[0]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--model", required=True, help="reward checkpoint")
    parser.add_argument("--demos", nargs="+", required=True, metavar="DIR", help="folders of demonstrations")
    parser.add_argument("--shifts", nargs="+", type=int, default=[-4, -3, -2, -1, 0, 1, 2, 3, 4], metavar="ROWS",
                        help="row shifts to score (positive: content moved up; default -4..4)")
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
        scorer = RewardScorer.from_checkpoint(args.model)
        if max(abs(s) for s in args.shifts) >= scorer.image_shape[0]:
            raise SonographerError(f"--shifts must be smaller than the {scorer.image_shape[0]} image rows")
        variants = [functools.partial(_shifted, rows=s) for s in args.shifts]
        folders = [{"demos": folder, **last_frame_variants(scorer.score, load_demonstrations([folder]), variants)}
                   for folder in args.demos]
    except SonographerError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    print(f"mean last-frame reward with the image shifted up by {args.shifts} rows")
    for entry in folders:
        print(f"{entry['demos']:40s} " + " ".join(f"{v:.3f}" for v in entry["mean"]))
    if args.report:
        write_json_report(args.report, {"model": args.model, "shifts_rows": list(args.shifts), "folders": folders})
    return 0


if __name__ == "__main__":
    sys.exit(main())
