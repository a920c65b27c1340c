"""How much of a reward evaluation's Spearman comes from frames with partial contact loss?

Reads a ``sonographer reward evaluate`` report and the demonstrations it scored, counts each evaluated
frame's black columns (every pixel 0: that part of the probe face has no contact), and recomputes each
demonstration's Spearman on the frames with at most ``--max-black-columns`` such columns.  A diagnostic,
not a target: the issue's Spearman is over all frames.  Usage::

    python scripts/reward_contact_split.py --report docs/reports/reward/eleventh/test/r12.seen_test.json \\
        --demos runs/demos_station/vessel_seen_test [--max-black-columns 5] [--out PATH]
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np


def contact_split(report: dict, demos: dict, max_black_columns: int) -> dict:
    """Per demonstration of ``report`` (a reward evaluation report), the Spearman over all its evaluated
    frames and over those with at most ``max_black_columns`` black columns, and the fraction of frames with
    more; ``demos`` maps a demonstration's name to its :class:`~sonographer.models.datasets.Demonstration`."""
    from sonographer.errors import SonographerError
    from sonographer.models.augment import black_columns
    from sonographer.models.evaluation import spearman

    rows = []
    for row in report["demonstrations"]:
        if row["name"] not in demos:
            raise SonographerError(f"demonstration {row['name']} of the report is not in --demos")
        frames = demos[row["name"]].frames
        index = np.asarray(row["frame_index"], int)
        if index.size and index.max() >= len(frames):
            raise SonographerError(f"{row['name']}: the report's frame {index.max()} is beyond the "
                                   f"{len(frames)} frames in --demos (another recording of that name?)")
        keep = np.array([black_columns(frames[i]) <= max_black_columns for i in index], bool)
        reward, reference = np.asarray(row["reward"], float), np.asarray(row["reference"], float)
        rows.append({"name": row["name"], "spearman": float(row["spearman"]),
                     "spearman_full_contact": spearman(reward[keep], reference[keep]),
                     "contact_loss_fraction": float(1.0 - keep.mean()) if keep.size else float("nan")})
    mean = {key: float(np.nanmean([r[key] for r in rows])) if rows else float("nan")
            for key in ("spearman", "spearman_full_contact", "contact_loss_fraction")}
    return {"max_black_columns": max_black_columns, "demonstrations": rows, **mean}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--report", required=True, help="a 'sonographer reward evaluate' JSON report")
    parser.add_argument("--demos", nargs="+", required=True, metavar="DIR", help="the folders it evaluated")
    parser.add_argument("--max-black-columns", type=int, default=5, metavar="N",
                        help="a frame with more black columns counts as contact loss (default 5)")
    parser.add_argument("--out", help="JSON output path")
    args = parser.parse_args(argv)

    from sonographer.errors import SonographerError
    from sonographer.models.datasets import load_demonstrations
    from sonographer.reporting import check_output_path, write_json_report

    try:
        if args.max_black_columns < 0:
            raise SonographerError(f"--max-black-columns must be >= 0, got {args.max_black_columns}")
        if args.out:
            check_output_path(args.out, [args.report])
        try:
            with open(args.report) as file:
                report = json.load(file)
        except (OSError, json.JSONDecodeError) as error:
            raise SonographerError(f"cannot read the evaluation report {args.report}: {error}") from error
        if not isinstance(report, dict) or "demonstrations" not in report:
            raise SonographerError(f"{args.report} is not a 'sonographer reward evaluate' report")
        demos = {d.name: d for d in load_demonstrations(args.demos)}
        result = contact_split(report, demos, args.max_black_columns)
    except SonographerError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    for name, row in [(r["name"], r) for r in result["demonstrations"]] + [("mean", result)]:
        print(f"{name:28s} Spearman {row['spearman']:.3f}, full-contact frames only "
              f"{row['spearman_full_contact']:.3f} ({100 * row['contact_loss_fraction']:.0f} % contact loss)")
    if args.out:
        write_json_report(args.out, {"report": args.report, "demos": list(args.demos), **result})
    return 0


if __name__ == "__main__":
    sys.exit(main())
