"""``sonographer experiment``: anatomies x phantom rotations x trials of the full acquisition loop.

Examples::

    sonographer experiment --trials 1 --rotations 0 --anatomies vessel_seen       # one quick trial
    sonographer experiment --trials 5 --processes 2 --report exp.json --plot exp.png
    sonographer experiment --trials 10 --ray auto                                  # on a Ray cluster
    sonographer experiment --trials 5 --report exp.json --from-partial             # report what finished
    sonographer experiment --trials 5 --processes 2 --report exp.json --resume     # run what did not finish

Each finished trial is appended to ``--partial`` (default: the report's name with ``.partial.jsonl``)
as it arrives, so an experiment stopped early keeps its trials; ``--from-partial`` writes the report
and the figure from that file without running anything (trials run trial 0 of every group first);
``--resume`` runs only the trials that the file does not hold yet (same anatomies, rotations and seed;
each line records the scenario, models and strategy it ran with, and a resume with others is refused)
and writes the report of all of them.
"""

from __future__ import annotations

import argparse
import json
import sys

from sonographer.cli import _args


def register(subparsers) -> None:
    """Adds ``sonographer experiment``."""
    parser = subparsers.add_parser(
        "experiment", help="repeat the acquisition over anatomies, phantom rotations and trials; statistics",
        description="Run the full scan (sweep, coarse plan, fine search) for every anatomy x phantom rotation "
                    "x trial, with random start poses and seeds, in parallel processes or on Ray; report "
                    "mean +- std, worst case and success rate, and plot the errors like the paper's figure.")
    parser.add_argument("--scenario", default="default", help="scenario name or YAML path (default: default)")
    parser.add_argument("--anatomies", nargs="+", default=["vessel_seen", "kidney_seen", "heart_seen"],
                        help="phantom names (default: vessel_seen kidney_seen heart_seen)")
    parser.add_argument("--rotations", nargs="+", type=_args.FiniteFloat(-360.0, 360.0, unit="deg"), default=[0.0, 30.0, 60.0, 90.0],
                        help="phantom rotations about the vertical, degrees (default: 0 30 60 90)")
    parser.add_argument("--trials", type=int, default=5, help="trials per anatomy and rotation (default 5)")
    parser.add_argument("--seed", type=_args.seed, default=0, help="experiment seed (default 0)")
    parser.add_argument("--strategy", default=None, choices=("grid", "pattern", "golden"),
                        help="fine-search strategy (default: the scenario's)")
    parser.add_argument("--model", action="append", default=[], metavar="ANATOMY=CKPT",
                        help="reward checkpoint for an anatomy kind (vessel, kidney, heart); repeatable")
    parser.add_argument("--multi-phantom-models", action="store_true",
                        help="use the shipped multi-phantom reward models (trained on the seen and randomized "
                             "phantoms) for the anatomies without --model")
    parser.add_argument("--processes", type=_args.IntRange(1, 256, "a count"), default=1, help="worker processes (default 1)")
    parser.add_argument("--ray", default=None, metavar="ADDRESS",
                        help="run the trials on a Ray cluster at ADDRESS ('local' starts one; needs the ray extra)")
    parser.add_argument("--max-sim-s", type=_args.FiniteFloat(0.0, 86400.0, low_open=True, unit="s"), default=900.0,
                        help="a trial not finished after this much simulated time fails (default 900)")
    parser.add_argument("--report", default="experiment.json", help="JSON report (default experiment.json)")
    parser.add_argument("--plot", default=None, metavar="PNG", help="error figure (default: next to the report)")
    parser.add_argument("--partial", default=None, metavar="JSONL",
                        help="append each finished trial here as one JSON line (default: REPORT.partial.jsonl)")
    parser.add_argument("--from-partial", action="store_true",
                        help="do not run: write the report and figure from the trials in --partial")
    parser.add_argument("--resume", action="store_true",
                        help="run only the trials that --partial does not hold yet (an interrupted run of the "
                             "same experiment), appending to it, and report all of them")
    parser.set_defaults(func=run_experiment_command)


def resolve_models(items: list[str], multi_phantom: bool = False) -> list[tuple[str, str]]:
    """(anatomy kind, checkpoint path) pairs from ``--model ANATOMY=CKPT`` items; with ``multi_phantom``
    the shipped multi-phantom checkpoint of every kind that no item names.  Bad items raise
    :class:`SonographerError`."""
    from pathlib import Path

    from sonographer.errors import SonographerError

    models = []
    for item in items:
        kind, sep, path = item.partition("=")
        if not sep or not path:
            raise SonographerError(f"--model {item!r}: use ANATOMY=CKPT, e.g. vessel=my.pt")
        if not Path(path).is_file():
            raise SonographerError(f"--model {item!r}: checkpoint {path} not found")
        models.append((kind, path))
    if multi_phantom:
        from sonographer.models.scoring import MULTI_PHANTOM_CHECKPOINTS, default_checkpoint

        given = {kind for kind, _ in models}
        models += [(kind, str(default_checkpoint(kind, multi_phantom=True)))
                   for kind in MULTI_PHANTOM_CHECKPOINTS if kind not in given]
    return models


def run_experiment_command(args: argparse.Namespace) -> int:
    import functools
    from pathlib import Path

    from sonographer.planning.scan_trial import ScanTrialSettings, ScorerCache, scan_trial
    from sonographer.errors import DataError, SonographerError
    from sonographer.imaging.phantoms import get_phantom
    from sonographer.planning.experiment import ExperimentConfig, plot_errors, run_experiment
    from sonographer.reporting import check_output_path, to_jsonable, write_json_report
    from sonographer.scenario import load_scenario, resolve_scenario_path

    load_scenario(args.scenario)  # fail early on a bad scenario
    for name in args.anatomies:
        get_phantom(name)  # fail early on an unknown phantom
    models = resolve_models(args.model, args.multi_phantom_models)
    report_path = check_output_path(args.report, [resolve_scenario_path(args.scenario)] + [m[1] for m in models])
    plot_path = Path(args.plot) if args.plot else report_path.with_suffix(".png")
    config = ExperimentConfig(anatomies=list(args.anatomies), rotations_deg=list(args.rotations), trials=args.trials,
                              seed=args.seed, processes=args.processes, ray_address=args.ray)
    settings = ScanTrialSettings(scenario=str(args.scenario), models=tuple(models), strategy=args.strategy or "",
                                 max_sim_time_s=args.max_sim_s)
    partial_path = Path(args.partial) if args.partial else report_path.with_suffix(".partial.jsonl")
    run_settings = {"scenario": settings.scenario, "models": dict(models), "strategy": settings.strategy or None}
    if args.from_partial and args.resume:
        raise SonographerError("--from-partial and --resume exclude each other: --resume runs the missing trials")
    if args.from_partial:
        out = experiment_from_partial(partial_path, config)
    else:
        finished = []
        if args.resume:
            finished = read_partial(partial_path, "--resume")
            for k, line in enumerate(finished):
                if "run_settings" in line and line["run_settings"] != run_settings:
                    raise DataError(f"--resume: trial {k + 1} of {partial_path} ran with {line['run_settings']}, "
                                    f"this run has {run_settings}; give the same --scenario, --model and --strategy")
        elif partial_path.is_file() and partial_path.stat().st_size > 0:
            raise DataError(f"{partial_path} already holds finished trials of an earlier run; write their report "
                            "with --from-partial, run the missing ones with --resume, or move the file away (or "
                            "pass another --partial) to start anew")
        else:
            partial_path.parent.mkdir(parents=True, exist_ok=True)
            partial_path.write_text("")

        def append(result: dict) -> None:
            with partial_path.open("a") as f:
                f.write(json.dumps(to_jsonable({**result, "run_settings": run_settings})) + "\n")

        trial = functools.partial(scan_trial, settings, scorers=ScorerCache())  # one load per model in-process
        out = run_experiment(config, trial, progress=True, on_result=append,
                             finished=finished)
        if args.resume:
            print(f"experiment: {out['resumed']} trial(s) from {partial_path}, "
                  f"{len(out['trials']) - out['resumed']} run now", file=sys.stderr)
    out["partial"] = str(partial_path)
    out["settings"] = run_settings
    plot_errors(out["trials"], plot_path, title=f"{args.trials} trial(s) per anatomy and rotation")
    out["plot"] = str(plot_path)
    write_json_report(report_path, out)
    print(format_experiment_summary(out["summary"]))
    print(f"experiment: wrote {report_path} and {plot_path}", file=sys.stderr)
    return 0


def read_partial(path, flag: str) -> list[dict]:
    """The finished trials (one dict per JSON line) of a partial-trials file.

    Raises:
        DataError: a missing, empty or unreadable file (the message names ``flag``).
    """
    from pathlib import Path

    from sonographer.errors import DataError

    path = Path(path)
    if not path.is_file():
        raise DataError(f"{flag}: {path} not found (run the experiment first, or pass --partial)")
    trials = []
    for number, line in enumerate(path.read_text().splitlines(), start=1):
        if not line.strip():
            continue
        try:
            trials.append(json.loads(line))
        except json.JSONDecodeError as error:
            raise DataError(f"{flag}: {path} line {number}: not JSON ({error.msg})") from None
    if not trials:
        raise DataError(f"{flag}: {path} holds no finished trial")
    return trials


def experiment_from_partial(path, config) -> dict:
    """The experiment report (``config``, ``summary``, ``trials``) from a ``--partial`` JSON-lines file.

    Raises:
        DataError: a missing, empty or unreadable file.
    """
    from sonographer.planning.experiment import summarize

    trials = read_partial(path, "--from-partial")
    rank = {name: k for k, name in enumerate(config.anatomies)}
    trials.sort(key=lambda r: (rank.get(r["anatomy"], len(rank)), r["phantom_yaw_deg"], r["trial"]))
    from dataclasses import asdict

    return {"config": asdict(config), "summary": summarize(trials, config), "trials": trials, "wall_s": None,
            "from_partial": True}


def _ms(stats: dict, unit: str) -> str:
    if stats["mean"] is None:
        return "n/a"
    return f"{stats['mean']:.2f} +- {stats['std']:.2f} {unit} (worst {stats['worst']:.2f})"


def format_experiment_summary(summary: dict) -> str:
    """One line per anatomy and one overall."""
    lines = []
    for name, s in summary["anatomies"].items():
        lines.append(f"{name}: position {_ms(s['e_d_mm'], 'mm')}, rotation {_ms(s['e_r_deg'], 'deg')}, "
                     f"success {s['success_rate']:.0%} of {s['n']}, max force "
                     f"{'n/a' if s['max_force_N'] is None else format(s['max_force_N'], '.1f')} N")
    o = summary["overall"]
    lines.append(f"overall: success {o['success_rate']:.0%} of {o['n']} ({o['n_failed_to_run']} failed to run)")
    return "\n".join(lines)
