"""``sonographer experiment-compare`` and ``sonographer sinus-margins``: analyses of saved experiment runs
and of the randomized phantom family.

Examples::

    sonographer experiment-compare baseline.json changed.partial.jsonl --report compare.json
    sonographer sinus-margins --first 0 --last 60 --max-mm 0.6 --count 6 --report margins.json
"""

from __future__ import annotations

import argparse


def register(subparsers) -> None:
    """Adds ``sonographer experiment-compare`` and ``sonographer sinus-margins``."""
    cmp = subparsers.add_parser(
        "experiment-compare", help="pair the trials of two experiment runs by seed; paired differences of e_d, e_r",
        description="Match the trials of two 'sonographer experiment' runs on (anatomy, rotation, trial, seed) "
                    "and report, per anatomy and overall, how many are identical and the mean and standard "
                    "error of the second run's e_d and e_r minus the first's; unpaired trials are listed.")
    cmp.add_argument("first", help="the baseline run: an experiment report (.json) or its .partial.jsonl")
    cmp.add_argument("second", help="the run compared with it")
    cmp.add_argument("--report", default=None, help="write the JSON report here")
    cmp.set_defaults(func=run_experiment_compare)

    margins = subparsers.add_parser(
        "sinus-margins", help="randomized kidneys' renal-sinus margins; pick the smallest (hard examples)",
        description="List kidney_random_<K> for K in a range with how far its standard plane lies inside its "
                    "renal sinus's edge (KidneyPhantom.sinus_margin_m), and select the seeds at or below "
                    "--max-mm (the first --count of them when given).")
    margins.add_argument("--first", type=int, required=True, help="first seed K")
    margins.add_argument("--last", type=int, required=True, help="last seed K, inclusive")
    margins.add_argument("--max-mm", type=float, default=0.6, help="largest margin selected, mm (default 0.6)")
    margins.add_argument("--count", type=int, default=None,
                         help="select the first COUNT seeds at or below --max-mm (an error if fewer; default: all)")
    margins.add_argument("--report", default=None, help="write the JSON report here")
    margins.set_defaults(func=run_sinus_margins)


def _summary_line(name: str, s: dict) -> str:
    d, r = s["e_d_mm_difference"], s["e_r_deg_difference"]
    return (f"{name:14s} {s['paired']:3d} paired, {s['identical']:3d} identical; e_d {d['mean']:+.3f} +- "
            f"{d['sem']:.3f} mm, e_r {r['mean']:+.3f} +- {r['sem']:.3f} deg")


def run_experiment_compare(args: argparse.Namespace) -> int:
    from sonographer.planning.paired_trials import compare_runs, load_trials
    from sonographer.reporting import check_output_path, write_json_report

    if args.report:
        check_output_path(args.report, [args.first, args.second])
    result = compare_runs(load_trials(args.first), load_trials(args.second))
    for name, s in result["anatomies"].items():
        print(_summary_line(name, s))
    print(_summary_line("all", result["overall"]))
    for side in ("only_in_first", "only_in_second"):
        if result[side]:
            print(f"{side.replace('_', ' ')}: {len(result[side])} trials")
    if args.report:
        write_json_report(args.report, {"first": str(args.first), "second": str(args.second), **result})
    return 0


def run_sinus_margins(args: argparse.Namespace) -> int:
    from sonographer.imaging.sinus_margins import select_small_margins, sinus_margins_mm
    from sonographer.reporting import check_output_path, write_json_report

    if args.report:
        check_output_path(args.report)
    margins = sinus_margins_mm(args.first, args.last)
    if args.count is None:
        chosen = [k for k in sorted(margins) if margins[k] <= args.max_mm]
    else:
        chosen = select_small_margins(margins, args.max_mm, args.count)
    for k, margin in margins.items():
        print(f"kidney_random_{k:<4d} sinus margin {margin:6.2f} mm{'  selected' if k in chosen else ''}")
    print(f"selected ({len(chosen)} with margin <= {args.max_mm:g} mm): {' '.join(map(str, chosen))}")
    if args.report:
        write_json_report(args.report, {"first": args.first, "last": args.last, "max_mm": args.max_mm,
                                        "count": args.count, "selected": chosen,
                                        "sinus_margin_mm": {f"kidney_random_{k}": m for k, m in margins.items()}})
    return 0
