"""Paired differences of two models' ``sonographer reward evaluate`` reports, per set and pooled over sets.

Demonstration names repeat across sets (``kidney_unseen_00`` in every series), so each set is paired on
its own and the pooled figure prefixes names with the set's label.  Second model minus first
(:func:`sonographer.models.evaluation.paired_differences`).  Usage::

    python scripts/reward_paired_reports.py --set s2000=runs/a.s2000.json,runs/b.s2000.json \\
        --set s3000=runs/a.s3000.json,runs/b.s3000.json --names gel12k soft12k --report paired.json
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from sonographer.errors import SonographerError
from sonographer.models.evaluation import paired_differences


def _load(path: str) -> dict:
    with open(path) as file:
        return json.load(file)


def _prefixed(report: dict, label: str) -> list[dict]:
    """The report's demonstration rows with names prefixed by the set's label."""
    return [{**row, "name": f"{label}/{row['name']}"} for row in report["demonstrations"]]


def paired_sets(sets: list[tuple[str, str, str]]) -> dict:
    """``sets``: (label, first report path, second report path) -> per-set and pooled paired summaries."""
    per_set, first_all, second_all = {}, [], []
    for label, first_path, second_path in sets:
        first, second = _load(first_path), _load(second_path)
        per_set[label] = paired_differences(first, second)["overall"]
        first_all += _prefixed(first, label)
        second_all += _prefixed(second, label)
    pooled = paired_differences({"demonstrations": first_all}, {"demonstrations": second_all})
    return {"sets": per_set, "pooled": pooled["overall"], "demonstrations": pooled["demonstrations"]}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--set", action="append", required=True, metavar="LABEL=FIRST,SECOND",
                        help="a set's label and the two models' reports on it")
    parser.add_argument("--names", nargs=2, default=("first", "second"), metavar=("FIRST", "SECOND"))
    parser.add_argument("--report", default=None, help="write the JSON here (refused if it exists)")
    args = parser.parse_args(argv)
    try:
        sets = []
        for text in args.set:
            label, sep, paths = text.partition("=")
            parts = paths.split(",")
            if not sep or not label or len(parts) != 2 or "" in parts:
                raise ValueError(f"--set must be LABEL=FIRST,SECOND, got {text!r}")
            sets.append((label, parts[0], parts[1]))
        if args.report and Path(args.report).exists():
            raise ValueError(f"{args.report} exists; choose another --report (nothing was overwritten)")
        result = {"first": args.names[0], "second": args.names[1], **paired_sets(sets)}
    except (OSError, ValueError, KeyError, SonographerError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    print(f"{args.names[1]} minus {args.names[0]}, mean +- standard error (second higher / count):")
    for label, summary in list(result["sets"].items()) + [("pooled", result["pooled"])]:
        cells = [f"{key} {s['mean_difference']:+.3f} +- {s['sem']:.3f} ({s['second_higher']}/{s['count']})"
                 for key, s in summary.items()]
        print(f"  {label}: " + "; ".join(cells))
    if args.report:
        with open(args.report, "w") as file:
            json.dump(result, file, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
