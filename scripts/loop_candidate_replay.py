"""Replays the live candidate check's decision on a ``sonographer experiment`` report's recorded candidates.

Each trial of the report holds its coarse candidates in coarse-rank order with their live reward, tilt
penalty and pose (``coarse_candidates``) and the candidate the loop chose (``chosen_candidate``).  This
script decides again, with :func:`sonographer.planning.fine_search.choose_candidate`, the kind's turn margin
and the incumbent rule of ``fine_search.candidate_tilt_sigmas`` (each value of ``--sigmas``; 0 is the rule
before the fourteenth session).  The margin, the tilt prior's weight and grid step come from the scenario
the run recorded (``settings.scenario``), the experts' tilt from the reward checkpoints it recorded
(``settings.models``; the shipped one-phantom models for anatomies it does not name, as the loop).  A
trial whose decision is the recorded one follows the same trajectory (the decision is the only thing the
rule changes), so its figures stand.  Prints one line per changed trial and the counts; ``--report``
writes them as JSON.  Usage::

    python scripts/loop_candidate_replay.py docs/reports/loop_experiment_s13_gel.json --sigmas 0 3 \\
        [--report replay.json]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from sonographer.errors import SonographerError


def replay(report: dict, sigmas: float, priors: dict, fine) -> list[dict]:
    """Per trial: its anatomy, rotation, trial index, recorded and replayed choice.  ``priors``: anatomy
    kind -> TiltPrior or None; ``fine``: the FineSearchConfig whose ``for_kind`` gives the margin."""
    from sonographer.planning.fine_search import choose_candidate, tilt_incumbent

    rows = []
    for trial in report["trials"]:
        candidates = trial.get("coarse_candidates") or []
        if not candidates:
            continue
        kind = trial["anatomy"].split("_")[0]
        scores = [c["live_reward"] - c["tilt_penalty"] for c in candidates]
        tilts = [math.radians(c["pose_vector"]["rx_deg"]) for c in candidates]
        incumbent = tilt_incumbent(tilts, priors.get(kind), sigmas)
        chosen = choose_candidate(scores, fine.for_kind(kind).turn_margin, incumbent)
        rows.append({"anatomy": trial["anatomy"], "phantom_yaw_deg": trial["phantom_yaw_deg"],
                     "trial": trial["trial"], "recorded": trial["chosen_candidate"], "replayed": chosen,
                     "incumbent": incumbent, "chosen_rx_deg": candidates[chosen]["pose_vector"]["rx_deg"]})
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("experiment", help="a sonographer experiment JSON report")
    parser.add_argument("--sigmas", type=float, nargs="+", default=[3.0],
                        help="values of fine_search.candidate_tilt_sigmas to replay (default 3)")
    parser.add_argument("--report", help="JSON report path (refused if it exists)")
    args = parser.parse_args(argv)
    if any(not (math.isfinite(v) and v >= 0) for v in args.sigmas):
        parser.error("--sigmas must be numbers >= 0")
    try:
        if args.report and Path(args.report).exists():
            raise FileExistsError(f"{args.report} exists; choose another --report")
        report = json.loads(Path(args.experiment).read_text())
        if not isinstance(report.get("trials"), list) or not isinstance(report.get("settings"), dict):
            raise ValueError(f"{args.experiment} has no trials list or settings: not a sonographer experiment report")
        from sonographer.models.checkpoint import load_checkpoint
        from sonographer.models.scoring import default_checkpoint
        from sonographer.planning.tilt_prior import loop_tilt_prior
        from sonographer.scenario import load_scenario

        scenario = load_scenario(report["settings"]["scenario"])
        planner, fine, models = scenario.planner, scenario.fine_search, report["settings"].get("models") or {}
        kinds = sorted({t["anatomy"].split("_")[0] for t in report["trials"]})
        priors = {kind: loop_tilt_prior(load_checkpoint(models.get(kind) or default_checkpoint(kind)).tilt_prior,
                                        planner.tilt_prior_weight, math.radians(planner.rx_step_deg))
                  for kind in kinds}
        results = []
        for sigmas in args.sigmas:
            rows = replay(report, sigmas, priors, fine)
            changed = [r for r in rows if r["replayed"] != r["recorded"]]
            results.append({"candidate_tilt_sigmas": sigmas, "trials": len(rows), "changed": len(changed),
                            "rows": rows})
            for r in changed:
                print(f"sigmas {sigmas:g}: {r['anatomy']} {r['phantom_yaw_deg']:g} deg trial {r['trial']}: "
                      f"recorded candidate {r['recorded']}, replayed {r['replayed']} (rx {r['chosen_rx_deg']:+.0f} deg)")
            print(f"sigmas {sigmas:g}: {len(changed)} of {len(rows)} trials decided differently")
        if args.report:
            from sonographer.reporting import write_json_report
            write_json_report(args.report, {"experiment": args.experiment, "results": results})
    except (OSError, ValueError, KeyError, TypeError, SonographerError) as error:
        print(f"loop_candidate_replay: error: {error}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
