"""Issue 5's reward targets checked against ``sonographer reward evaluate`` reports (markdown + JSON).

Each set is named ``ANATOMY:KIND=REPORT``, KIND ``seen`` (unseen demonstrations on a seen phantom: mean
Spearman >= 0.9 and mean calibrated last-frame reward >= 0.9) or ``unseen`` (an unseen phantom: Spearman
>= 0.8 and last frame >= 0.9).  ``REPORT`` may be several reports joined by commas: the set is then their
demonstrations pooled (means weighted by demonstration count).  Every report must be calibrated.  Prints one row per set, the targets met
out of those checked, and writes the same to ``--report`` (refused if it exists).  Usage::

    python scripts/reward_targets.py --set vessel:seen=runs/e/vessel_seen.json \\
        --set vessel:unseen=runs/e/vessel_unseen.json --report targets.json
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from reward_validation_decision import set_summary  # noqa: E402  (the same report reading)

TARGETS = {"seen": {"spearman": 0.9, "last_frame_reward": 0.9},
           "unseen": {"spearman": 0.8, "last_frame_reward": 0.9}}


def parse_set(text: str) -> tuple[str, str, list[Path]]:
    """``ANATOMY:KIND=REPORT[,REPORT...]`` -> (anatomy, kind, report paths); ValueError with the expected form."""
    label, sep, paths = text.partition("=")
    anatomy, colon, kind = label.partition(":")
    if not sep or not colon or not anatomy or not paths or "" in paths.split(","):
        raise ValueError(f"--set must be ANATOMY:KIND=REPORT[,REPORT...], got {text!r}")
    if kind not in TARGETS:
        raise ValueError(f"--set {text!r}: KIND must be one of {', '.join(TARGETS)}, got {kind!r}")
    return anatomy, kind, [Path(path) for path in paths.split(",")]


def pooled_summary(paths: list[Path]) -> dict:
    """Spearman and last-frame reward of the reports' demonstrations pooled: each report's mean weighted by
    its demonstration count (so equal to the mean over all demonstrations)."""
    parts = [set_summary(path) for path in paths]
    count = sum(part["count"] for part in parts)
    pooled = {key: sum(part[key] * part["count"] for part in parts) / count
              for key in ("spearman", "last_frame_reward")}
    return {**pooled, "count": count, "report": ",".join(part["report"] for part in parts)}


def check_targets(sets: list[tuple[str, str, list[Path]]]) -> dict:
    """Per set its figures, targets and which are met; the totals over all checked targets."""
    rows = []
    for anatomy, kind, paths in sets:
        figures = pooled_summary(paths)
        met = {key: figures[key] >= target for key, target in TARGETS[kind].items()}
        rows.append({"anatomy": anatomy, "kind": kind, **figures, "targets": TARGETS[kind], "met": met})
    met_count = sum(sum(row["met"].values()) for row in rows)
    return {"rule": "seen: Spearman >= 0.9 and calibrated last frame >= 0.9; unseen: Spearman >= 0.8 and last "
                    "frame >= 0.9 (means over the set's demonstrations)",
            "sets": rows, "targets_met": met_count, "targets_checked": 2 * len(rows)}


def markdown(result: dict) -> str:
    """The result as a markdown table; a figure below its target is bold."""
    lines = ["| anatomy | set | demos | Spearman | last frame |", "|---|---|---|---|---|"]
    for row in result["sets"]:
        cells = [f"{row[key]:.3f}" if row["met"][key] else f"**{row[key]:.3f}**"
                 for key in ("spearman", "last_frame_reward")]
        lines.append(f"| {row['anatomy']} | {row['kind']} | {row['count']} | {cells[0]} | {cells[1]} |")
    lines.append(f"\n{result['targets_met']} of {result['targets_checked']} targets met")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--set", dest="sets", action="append", required=True, metavar="ANATOMY:KIND=REPORT[,REPORT...]",
                        help="one evaluated set (repeat); KIND seen or unseen; reports joined by commas are pooled")
    parser.add_argument("--report", help="JSON report path (refused if it exists)")
    args = parser.parse_args(argv)
    try:
        if args.report and Path(args.report).exists():
            raise FileExistsError(f"{args.report} exists; choose another --report")
        result = check_targets([parse_set(text) for text in args.sets])
        if args.report:
            from sonographer.reporting import write_json_report
            write_json_report(args.report, result)
    except (OSError, ValueError, KeyError) as error:
        print(f"reward_targets: error: {error}", file=sys.stderr)
        return 2
    print(markdown(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
