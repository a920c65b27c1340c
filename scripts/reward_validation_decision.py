"""Pre-registered shipping decision between two reward models, from their validation reports.

Each model has one ``sonographer reward evaluate`` report per validation set.  A model's score is the mean,
over the validation sets, of (Spearman + calibrated last-frame reward) of that set; the candidate is
shipped iff its score is higher than the baseline's (the rule of ``docs/reports/reward/*/protocol.md``).
Reports are found by a pattern with ``{set}`` in it.  Every set must have a report for both models: a set
is never dropped silently.  Usage::

    python scripts/reward_validation_decision.py --sets seen_val random_40_48db \\
        --candidate r12=runs/s10/r12ens5_mi-gpsr_heart.val.{set}.json \\
        --baseline g50=runs/s10/val/g50ens5_heart.{set}.json --report decision.json
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def set_summary(report_path: Path) -> dict:
    """Spearman, calibrated last-frame reward and demonstration count of one evaluation report."""
    with open(report_path) as file:
        report = json.load(file)
    if not report.get("calibrated", False):
        raise ValueError(f"{report_path}: the model is not calibrated; the rule compares calibrated rewards")
    return {"spearman": float(report["spearman"]), "last_frame_reward": float(report["last_frame_reward"]),
            "count": len(report["demonstrations"]), "report": str(report_path)}


def model_score(sets: dict[str, dict]) -> float:
    """Mean over the sets of (Spearman + last-frame reward)."""
    return sum(s["spearman"] + s["last_frame_reward"] for s in sets.values()) / len(sets)


def decide(set_names: list[str], candidate: tuple[str, str], baseline: tuple[str, str]) -> dict:
    """The decision record for ``candidate`` and ``baseline`` (each ``(name, pattern)``): per model its name,
    per-set figures and score, and whether the candidate wins."""
    models = {}
    for role, (name, pattern) in (("candidate", candidate), ("baseline", baseline)):
        paths = {set_name: Path(pattern.format(set=set_name)) for set_name in set_names}
        missing = [str(path) for path in paths.values() if not path.is_file()]
        if missing:
            raise FileNotFoundError(f"{role}: no evaluation report {', '.join(missing)}")
        sets = {set_name: set_summary(path) for set_name, path in paths.items()}
        models[role] = {"name": name, "sets": sets, "score": model_score(sets)}
    return {"rule": "ship the candidate iff the mean over the validation sets of (Spearman + calibrated "
                    "last-frame reward) is higher than the baseline's",
            "validation_sets": set_names, **models,
            "ship_candidate": models["candidate"]["score"] > models["baseline"]["score"]}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--sets", nargs="+", required=True, help="validation set names ({set} in the patterns)")
    parser.add_argument("--candidate", required=True, help="NAME=PATTERN of the candidate's reports")
    parser.add_argument("--baseline", required=True, help="NAME=PATTERN of the baseline's reports")
    parser.add_argument("--report", help="JSON report path (refused if it exists)")
    args = parser.parse_args(argv)
    try:
        names = {}
        for role in ("candidate", "baseline"):
            name, sep, pattern = getattr(args, role).partition("=")
            if not sep or "{set}" not in pattern:
                raise ValueError(f"--{role} must be NAME=PATTERN with {{set}} in PATTERN, got {getattr(args, role)!r}")
            names[role] = (name, pattern)
        decision = decide(args.sets, names["candidate"], names["baseline"])
        if args.report:
            from sonographer.reporting import write_json_report
            if Path(args.report).exists():
                raise FileExistsError(f"{args.report} exists; choose another --report")
            write_json_report(args.report, decision)
    except (OSError, ValueError, KeyError) as error:
        print(f"reward_validation_decision: error: {error}", file=sys.stderr)
        return 2
    for role in ("candidate", "baseline"):
        model = decision[role]
        figures = ", ".join(f"{n} {s['spearman']:.3f}/{s['last_frame_reward']:.3f}" for n, s in model["sets"].items())
        print(f"{role} {model['name']}: score {model['score']:.4f} ({figures})")
    print(f"ship {decision['candidate']['name'] if decision['ship_candidate'] else decision['baseline']['name']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
