"""``sonographer demos record`` and ``sonographer demos clean``.

Examples::

    sonographer demos record --phantom vessel_seen --count 10 --seed 0 --off-target 9 --out runs/demos/vessel_seen
    sonographer demos record --phantom vessel_unseen --count 3 --seed 100 --gain-db 48 --out runs/demos/vessel_unseen
    sonographer demos clean --demos runs/demos/vessel_seen --report clean.json
"""

from __future__ import annotations

from sonographer.cli import _args


def register(subparsers) -> None:
    """Adds ``sonographer demos record|clean``."""
    parser = subparsers.add_parser("demos", help="record and clean expert demonstrations")
    sub = parser.add_subparsers(dest="demos_command", metavar="ACTION")
    parser.set_defaults(func=lambda args: (parser.print_help(), 2)[1])
    rec = sub.add_parser("record", help="record scripted human-like expert demonstrations as PLUS sequences",
                         description="A scripted expert searches for the standard plane (approach, sweep, overshoot, "
                                     "revisit, rotate) and comes to rest near it; frames at 50 Hz with the 6-DoF "
                                     "probe pose, timestamp and contact force are written as .igs.mha files.")
    rec.add_argument("--phantom", required=True, help="built-in phantom name (see sonographer.imaging.phantoms)")
    rec.add_argument("--count", type=_args.IntRange(1, 1000, "a count"), default=10, help="number of demonstrations (default 10)")
    rec.add_argument("--seed", type=_args.seed, default=0, help="base seed (default 0)")
    rec.add_argument("--out", required=True, help="output folder")
    rec.add_argument("--off-target", type=_args.non_negative_int, nargs="*", default=[], metavar="K",
                     help="indices of demonstrations that end off target (a lapse cleaning should reject)")
    rec.add_argument("--preset", default="", help="B-mode preset (default: vascular for vessels, exvivo for organs)")
    rec.add_argument("--gain-db", type=_args.gain_db, default=None,
                     help="override the preset's gain, dB in [0, 120] (e.g. 48)")
    rec.add_argument("--rows", type=_args.image_side, default=128, help="image rows (default 128, the station's live images)")
    rec.add_argument("--cols", type=_args.image_side, default=128, help="image columns (default 128)")
    mode = rec.add_mutually_exclusive_group()
    mode.add_argument("--station", dest="mode", action="store_const", const="station",
                      help="drive the simulated iiwa station with the live image synthesizer (default)")
    mode.add_argument("--kinematic", dest="mode", action="store_const", const="kinematic",
                      help="interim mode without the robot: render along the commanded trajectory")
    rec.set_defaults(mode="station")
    rec.add_argument("--fan-deg", type=_args.FiniteFloat(unit="deg"), nargs=2, default=None, metavar=("MIN", "MAX"),
                     help="fan the probe: range of the expert's two fanning tilts about the probe's long axis, "
                          "degrees, e.g. 6 14 (default 0 0: no fan, the expert of the shipped checkpoints)")
    rec.add_argument("--scenario", default="default", help="station mode: scenario name or YAML (default: default)")
    rec.add_argument("--overwrite", action="store_true",
                     help="replace the files of an earlier recording in --out (refused without it)")
    rec.add_argument("--report", default=None, help="write the JSON report here")
    rec.set_defaults(func=run_record)
    clean = sub.add_parser("clean", help="test demonstrations' final poses (paper eqs. 11-12, leave-one-out)",
                           description="Leave-one-out Gaussian confidence test of every demonstration's final pose; "
                                       "prints and reports the rejected ones.")
    clean.add_argument("--demos", nargs="+", required=True, metavar="DIR", help="demonstration folders or files")
    clean.add_argument("--significance", type=_args.significance, default=0.05, help="significance level (default 0.05)")
    clean.add_argument("--covariance", choices=["auto", "full", "diagonal"], default="auto")
    clean.add_argument("--test", choices=["hotelling", "chi2"], default="hotelling")
    clean.add_argument("--report", default=None, help="write the JSON report here")
    clean.set_defaults(func=run_clean)


def run_record(args) -> int:
    import dataclasses
    import os
    from pathlib import Path

    import numpy as np

    from sonographer.demos.expert import ExpertConfig
    from sonographer.demos.recording import RecordConfig, check_record_folder, record_demonstrations, recording_bytes
    from sonographer.errors import SonographerError
    from sonographer.imaging.phantoms import get_phantom
    from sonographer.reporting import check_output_path, write_json_report

    expert = ExpertConfig()
    if args.fan_deg is not None:
        low, high = args.fan_deg
        if not (0.0 <= low <= high <= 30.0):
            raise SonographerError(f"--fan-deg {low:g} {high:g}: give 0 <= MIN <= MAX <= 30 degrees "
                                   "(0 0 leaves the fan out)")
        expert = dataclasses.replace(expert, fan_tilt_rad=(float(np.deg2rad(low)), float(np.deg2rad(high))))
    config = RecordConfig(phantom=args.phantom, count=args.count, seed=args.seed, off_target=tuple(args.off_target),
                          preset=args.preset, gain_db=args.gain_db, rows=args.rows, cols=args.cols, mode=args.mode,
                          scenario=args.scenario, expert=expert)
    out = Path(args.out)
    check_record_folder(out, args.overwrite)
    if args.report:
        report = check_output_path(args.report, [out], suffixes=(".json",), flag="--report")
        if os.path.realpath(report).startswith(os.path.realpath(out) + os.sep):
            raise SonographerError(f"--report {report} is inside --out {out}, which the recording replaces; "
                                   "write the report elsewhere")
    _args.check_memory(recording_bytes(config, get_phantom(config.phantom)),
                       f"recording {config.count} demonstrations of {config.rows} x {config.cols} images")
    paths = record_demonstrations(config, args.out, overwrite=args.overwrite)
    for path in paths:
        print(path)
    if args.report:
        write_json_report(args.report, {"out": args.out, "files": [str(p) for p in paths], "mode": config.mode,
                                        "phantom": config.phantom, "count": config.count, "seed": config.seed})
    return 0


def run_clean(args) -> int:
    import numpy as np

    from sonographer.demos.cleaning import clean_demonstrations
    from sonographer.models.datasets import load_demonstrations
    from sonographer.reporting import check_distinct_inputs, check_output_path, write_json_report

    check_distinct_inputs(args.demos, "--demos")
    if args.report:
        check_output_path(args.report, args.demos, suffixes=(".json",), flag="--report")
    demos = load_demonstrations(args.demos)
    result = clean_demonstrations(np.stack([d.X_RefI[-1] for d in demos]), args.significance, args.covariance,
                                  args.test)
    for demo, kept, stat, p in zip(demos, result.kept, result.statistic, result.p_value):
        print(f"{demo.name:28s} {'kept' if kept else 'REJECTED':9s} statistic {stat:8.2f} p {p:.4f}")
    test = result.test if result.covariance == "full" else "max-t (Sidak)"
    print(f"{len(result.rejected)} of {len(demos)} rejected ({result.covariance} covariance, {test} test, "
          f"threshold {result.threshold:.2f} at significance {result.significance})")
    if args.report:
        write_json_report(args.report, {"demonstrations": [d.name for d in demos],
                                        "rejected_names": [demos[k].name for k in result.rejected],
                                        **result.to_dict()})
    return 0
