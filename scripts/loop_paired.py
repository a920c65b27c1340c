"""Pairs the trials of two ``sonographer experiment`` runs with the same seeds and reports what changed.

Trials are matched on (anatomy, phantom rotation, trial index, trial seed); a trial that only one run holds
is listed, never dropped silently.  Per anatomy and overall: trials paired, trials identical (e_d and e_r
equal to 1e-9), and the paired differences (second minus first) of e_d (mm) and e_r (deg), mean +- standard
error.  Each run is a report (``--report`` of the experiment, its ``trials``) or its ``.partial.jsonl``.
Usage::

    python scripts/loop_paired.py docs/reports/loop_experiment_s6.json docs/reports/loop_experiment_s13_gel.json \\
        [--report paired.json]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

KEY_FIELDS = ("anatomy", "phantom_yaw_deg", "trial", "seed")


def load_trials(path: Path) -> dict[tuple, dict]:
    """The finished trials of one run, by (anatomy, rotation, trial, seed); ValueError on a malformed file."""
    text = path.read_text()
    if path.suffix == ".jsonl":
        trials = [json.loads(line) for line in text.splitlines() if line.strip()]
    else:
        trials = json.loads(text)["trials"]
    out = {}
    for trial in trials:
        missing = [f for f in (*KEY_FIELDS, "e_d_mm", "e_r_deg") if f not in trial]
        if missing:
            raise ValueError(f"{path}: a trial lacks {', '.join(missing)}; is it an experiment report?")
        if trial.get("status", "done") == "done":
            out[tuple(trial[f] for f in KEY_FIELDS)] = trial
    return out


def mean_sem(values: list[float]) -> dict:
    """Mean and standard error of the mean (0 for one value)."""
    n = len(values)
    mean = sum(values) / n
    sem = math.sqrt(sum((v - mean) ** 2 for v in values) / (n - 1) / n) if n > 1 else 0.0
    return {"mean": mean, "sem": sem}


def summarize(pairs: list[tuple[dict, dict]]) -> dict:
    """Counts and paired differences (second minus first) of a list of (first, second) trials."""
    d_e_d = [b["e_d_mm"] - a["e_d_mm"] for a, b in pairs]
    d_e_r = [b["e_r_deg"] - a["e_r_deg"] for a, b in pairs]
    identical = sum(abs(x) <= 1e-9 and abs(y) <= 1e-9 for x, y in zip(d_e_d, d_e_r))
    return {"paired": len(pairs), "identical": identical, "e_d_mm_difference": mean_sem(d_e_d),
            "e_r_deg_difference": mean_sem(d_e_r)}


def compare(first: dict[tuple, dict], second: dict[tuple, dict]) -> dict:
    """The comparison record: per trial, per anatomy, overall, and the unpaired trials."""
    keys = sorted(set(first) & set(second), key=str)
    if not keys:
        raise ValueError("the two runs share no trial (anatomy, rotation, trial, seed): were they run with the "
                         "same --seed and cells?")
    rows = [{**dict(zip(KEY_FIELDS, key)), "first": {f: first[key][f] for f in ("e_d_mm", "e_r_deg")},
             "second": {f: second[key][f] for f in ("e_d_mm", "e_r_deg")}} for key in keys]
    anatomies = sorted({key[0] for key in keys})
    return {"difference": "second minus first",
            "overall": summarize([(first[k], second[k]) for k in keys]),
            "anatomies": {a: summarize([(first[k], second[k]) for k in keys if k[0] == a]) for a in anatomies},
            "trials": rows,
            "only_in_first": [dict(zip(KEY_FIELDS, k)) for k in sorted(set(first) - set(second), key=str)],
            "only_in_second": [dict(zip(KEY_FIELDS, k)) for k in sorted(set(second) - set(first), key=str)]}


def summary_line(name: str, s: dict) -> str:
    d, r = s["e_d_mm_difference"], s["e_r_deg_difference"]
    return (f"{name:14s} {s['paired']:3d} paired, {s['identical']:3d} identical; e_d {d['mean']:+.3f} +- "
            f"{d['sem']:.3f} mm, e_r {r['mean']:+.3f} +- {r['sem']:.3f} deg")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("first", help="the baseline run: experiment report (.json) or its .partial.jsonl")
    parser.add_argument("second", help="the run compared with it")
    parser.add_argument("--report", help="JSON report path (refused if it exists)")
    args = parser.parse_args(argv)
    try:
        if args.report and Path(args.report).exists():
            raise FileExistsError(f"{args.report} exists; choose another --report")
        result = compare(load_trials(Path(args.first)), load_trials(Path(args.second)))
        if args.report:
            from sonographer.reporting import write_json_report
            write_json_report(args.report, {"first": args.first, "second": args.second, **result})
    except (OSError, ValueError, KeyError, json.JSONDecodeError) as error:
        print(f"loop_paired: error: {error}", file=sys.stderr)
        return 2
    for name, s in result["anatomies"].items():
        print(summary_line(name, s))
    print(summary_line("all", result["overall"]))
    for side in ("only_in_first", "only_in_second"):
        if result[side]:
            print(f"{side.replace('_', ' ')}: {len(result[side])} trials")
    return 0


if __name__ == "__main__":
    sys.exit(main())
