"""``sonographer scan``: the whole autonomous acquisition; ``sonographer bench plan``: coarse-planner speed.

Examples::

    sonographer scan                                   # default vessel phantom, shipped reward model
    sonographer scan --scenario kidney                 # the built-in kidney scenario (also: vessel, heart)
    sonographer scan --phantom kidney_seen --yaw-deg 30          # that phantom, turned 30 deg, its model
    sonographer scan --phantom heart_seen --x-mm 600 --y-mm -50  # placed elsewhere on the table
    sonographer scan --phantom vessel_unseen --operator-region --operator-seed 4  # region over the target
    sonographer scan --region-mm 45 -25 -45 -25 -45 0  # sweep these three points (phantom frame, mm)
    sonographer scan --scenario my.yaml --model ckpt.pt --report scan.json
    sonographer scan --strategy grid                   # the paper's 625-move fine search
    sonographer scan --html scan.html --meshcat        # replay page / live view
    sonographer bench scan --short --report bench_scan.json   # wall time per phase and per part
    sonographer bench plan --report bench_plan.json
    sonographer bench fine-search --starts 5 --report bench_fine.json
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from sonographer.cli import _args
from sonographer.devices import add_device_argument, resolve_device


def register(subparsers) -> None:
    """Adds ``sonographer scan``."""
    parser = subparsers.add_parser(
        "scan", help="autonomous acquisition: sweep, compound, coarse plan, fine search, report",
        description="Sweep the region of interest under force control, compound the sweep into a volume, "
                    "plan the coarse pose on virtual slices scored by the reward model, approach it and "
                    "fine-search the live image reward; print e_d, e_r and the timings and write the report, "
                    "the compounded volume and a B-mode video of the run.")
    parser.add_argument("--scenario", default="default",
                        help="built-in scenario name (default, imaging, vessel, kidney, heart) or YAML path "
                             "(default: default)")
    parser.add_argument("--phantom", default=None, metavar="NAME",
                        help="scan this phantom instead of the scenario's (e.g. kidney_seen, heart_random_3); "
                             "imaged with its anatomy's preset and scored by its anatomy's model")
    parser.add_argument("--yaw-deg", type=float, default=None, metavar="D",
                        help="turn the phantom by D degrees about the table normal, in [-180, 180] "
                             "(default: the scenario's phantom.yaw_deg)")
    parser.add_argument("--x-mm", type=float, default=None, metavar="X",
                        help="phantom position x on the table in the world frame, mm, in [-300, 1000] "
                             "(default: the scenario's phantom.x_mm)")
    parser.add_argument("--y-mm", type=float, default=None, metavar="Y",
                        help="phantom position y on the table in the world frame, mm, in [-600, 600] "
                             "(default: the scenario's phantom.y_mm)")
    parser.add_argument("--model", default=None, metavar="CKPT",
                        help="reward checkpoint (default: the shipped model for the phantom's anatomy)")
    parser.add_argument("--multi-phantom-model", action="store_true",
                        help="without --model: the shipped multi-phantom model of the anatomy (trained on the seen "
                             "and randomized phantoms) instead of the one-phantom default")
    parser.add_argument("--strategy", default=None, choices=("grid", "pattern", "golden"),
                        help="fine-search strategy (default: the scenario's fine_search.strategy)")
    parser.add_argument("--out", default=None, metavar="DIR",
                        help="folder for the volume (volume.nrrd), the B-mode video (bmode.mp4), the run's log "
                             "(scan.log) and, without --report, report.json (default: a new folder "
                             "~/sonographer-runs/scan-<date>-<time>, or under $SONOGRAPHER_RUNS)")
    parser.add_argument("--report", default=None, help="write the JSON report here (default: DIR/report.json)")
    parser.add_argument("--meshcat", action="store_true",
                        help="serve a live Meshcat view on localhost and run at real-time speed")
    parser.add_argument("--html", default=None, metavar="PATH", help="write a self-contained HTML replay")
    parser.add_argument("--log", default=None, metavar="FILE.npz",
                        help="write the run's signals (joint state, probe pose and command, true and sensed "
                             "wrench, desired force, phase, reward, safety status; every 10 ms) as one .npz "
                             "(docs/analysis.md); separate from DIR/scan.log")
    parser.add_argument("--seed", type=_args.seed, default=None, help="override the scenario's random_seed (speckle)")
    region = parser.add_mutually_exclusive_group()
    region.add_argument("--region-mm", type=_args.FiniteFloat(unit="mm"), nargs=6, default=None,
                        metavar=("X1", "Y1", "X2", "Y2", "X3", "Y3"),
                        help="sweep the parallelogram P1, P2, P3, P1 + P3 - P2 given by three points on the "
                             "phantom's top face, phantom frame, mm (P2 the shared corner; default: the "
                             "scenario's scan.region_mm, or the top face less scan.margin_mm)")
    region.add_argument("--operator-region", action="store_true",
                        help="sweep a region drawn over the target as an operator would pick it from outside "
                             "the block, with a seeded 3 mm / 5 deg imprecision (docs/planning.md)")
    parser.add_argument("--operator-seed", type=_args.seed, default=None, metavar="S",
                        help="seed of the operator's imprecision with --operator-region (default 0)")
    add_device_argument(parser, "the reward model (live and virtual images)")
    parser.set_defaults(func=run_scan_command)


def register_bench(bench_subparsers) -> None:
    """Adds ``sonographer bench scan``, ``bench plan`` and ``bench fine-search``."""
    parser = bench_subparsers.add_parser(
        "scan", help="one scan with its wall time and real-time factor per phase and per part (physics, imaging, ...)")
    parser.add_argument("--scenario", default="default", help="scenario name or YAML path (default: default)")
    parser.add_argument("--short", action="store_true",
                        help="a shorter scan: one 50 mm sweep line, a coarser coarse-plan grid, at most 10 fine moves")
    parser.add_argument("--eager-imaging", action="store_true",
                        help="make a live image at every imaging tick, as before on-demand imaging (for comparison)")
    parser.add_argument("--model", default=None, metavar="CKPT", help="reward checkpoint (default: shipped, by anatomy)")
    parser.add_argument("--report", default=None, help="write the JSON report here")
    add_device_argument(parser, "the reward model (live and virtual images)")
    parser.set_defaults(func=run_bench_scan)
    parser = bench_subparsers.add_parser(
        "plan", help="coarse planner on a default volume: slice and reward ms per image, plan time, images")
    parser.add_argument("--model", default=None, metavar="CKPT", help="reward checkpoint (default: shipped vessel)")
    parser.add_argument("--phantom", default="vessel_seen", help="phantom of the default volume (default vessel_seen)")
    parser.add_argument("--report", default=None, help="write the JSON report here")
    parser.set_defaults(func=run_bench_plan)
    parser = bench_subparsers.add_parser(
        "fine-search", help="fine-search strategies on the live-image reward without the robot: moves and errors")
    parser.add_argument("--model", default=None, metavar="CKPT", help="reward checkpoint (default: shipped, by anatomy)")
    parser.add_argument("--phantom", default="vessel_seen", help="phantom (default vessel_seen)")
    parser.add_argument("--starts", type=_args.IntRange(1, 1000, "a count"), default=5, help="random coarse poses around the truth (default 5)")
    parser.add_argument("--start-error-mm", type=_args.FiniteFloat(0.0, 50.0, unit="mm"), default=6.0, help="start offset range in x, y, mm (default 6)")
    parser.add_argument("--start-error-deg", type=_args.FiniteFloat(0.0, 90.0, unit="deg"), default=6.0, help="start offset range in R_z, R_x, deg (default 6)")
    parser.add_argument("--seed", type=_args.seed, default=0, help="seed of the start poses and the speckle (default 0)")
    parser.add_argument("--report", default=None, help="write the JSON report here")
    parser.set_defaults(func=run_bench_fine_search)


def load_scorer(model: str | None, anatomy: str, multi_phantom: bool = False, device: str = "cpu"):
    """The RewardScorer of ``model`` or the shipped checkpoint for ``anatomy`` (the multi-phantom one if
    ``multi_phantom``) on torch device ``device`` ("cpu" or "cuda", see :mod:`sonographer.devices`)."""
    from sonographer.models.scoring import RewardScorer, default_checkpoint

    path = Path(model) if model else default_checkpoint(anatomy, multi_phantom=multi_phantom)
    return RewardScorer.from_checkpoint(path, device=device), path


def scan_scenario(args):
    """The scenario of the command line, with its overrides applied: the phantom and its placement
    (:func:`sonographer.planning.scan_setup.place_phantom`, as the experiment trials place it), the
    fine-search strategy and the seed.

    Raises:
        SonographerError: a bad scenario, an unknown phantom, a non-finite or off-table placement.
    """
    from sonographer.planning.scan_setup import check_placement, place_phantom
    from sonographer.scenario import load_scenario

    yaw, x, y = (getattr(args, k, None) for k in ("yaw_deg", "x_mm", "y_mm"))
    check_placement(yaw, x, y, flags=("--yaw-deg", "--x-mm", "--y-mm"))
    phantom = getattr(args, "phantom", None)
    if phantom is not None:
        from sonographer.imaging.phantoms import get_phantom

        get_phantom(phantom)  # an unknown name is refused before the scenario is read
    scenario = place_phantom(load_scenario(args.scenario), phantom, yaw_deg=yaw, x_mm=x, y_mm=y)
    if getattr(args, "strategy", None):
        scenario.fine_search.strategy = args.strategy
    if getattr(args, "seed", None) is not None:
        scenario.random_seed = args.seed
        scenario.imaging.seed = args.seed
    return scenario


def scan_region(args, scenario):
    """``(scenario, source)``: the scenario with the sweep region of ``--region-mm`` or
    ``--operator-region`` (:func:`sonographer.planning.scan_setup.set_scan_region`) and how it was made
    ("operator", "given" or "whole_face").

    Raises:
        SonographerError: points off the top face, not finite or collinear; ``--operator-seed`` without
            ``--operator-region``; no operator region for the phantom.
    """
    from sonographer.errors import SonographerError
    from sonographer.planning.scan_setup import set_scan_region

    operator = bool(getattr(args, "operator_region", False))
    seed = getattr(args, "operator_seed", None)
    if seed is not None and not operator:
        raise SonographerError("--operator-seed needs --operator-region")
    return set_scan_region(scenario, getattr(args, "region_mm", None), operator=operator,
                           operator_seed=0 if seed is None else seed)


def write_video(frames, path: Path, fps: float) -> Path:
    """Writes uint8 frames (N, rows, cols) as an mp4 (OpenCV ``mp4v``) atomically; returns the path."""
    import os
    import tempfile

    import cv2
    import numpy as np

    from sonographer.errors import SonographerError
    from sonographer.reporting import give_default_file_mode

    frames = np.asarray(frames)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".mp4", dir=path.parent)
    os.close(fd)
    try:
        writer = cv2.VideoWriter(tmp, cv2.VideoWriter_fourcc(*"mp4v"), float(fps), (frames.shape[2], frames.shape[1]),
                                 True)
        if not writer.isOpened():
            raise SonographerError(f"cannot write video {path}")
        for frame in frames:
            writer.write(cv2.cvtColor(frame, cv2.COLOR_GRAY2BGR))
        writer.release()
        give_default_file_mode(tmp)
        os.replace(tmp, path)
    finally:
        Path(tmp).unlink(missing_ok=True)
    return path


def run_scan_command(args: argparse.Namespace) -> int:
    """Handler of ``sonographer scan``: validates the flags, runs the loop, writes and lists its files."""
    from sonographer.errors import SonographerError

    if args.model and args.multi_phantom_model:
        raise SonographerError("give --model CKPT or --multi-phantom-model, not both")
    scenario = scan_scenario(args)  # flags are checked before torch and Drake load
    scenario, region_source = scan_region(args, scenario)
    device = resolve_device(args.device)
    import torch

    torch.set_num_threads(1)
    from sonographer.cli._meshcat import frame_phantom, start_meshcat, write_html_replay
    from sonographer.diagrams.station import phantom_pose_in_world
    from sonographer.imaging.phantoms import get_phantom
    from sonographer.planning.scan_run import RunScan, phase_log_lines
    from sonographer.planning.scan_setup import match_live_image_size
    from sonographer.reporting import atomic_write_bytes, check_output_path, default_run_folder, write_json_report
    from sonographer.scenario import resolve_scenario_path
    from sonographer.tracked.volume import write_volume

    phantom = get_phantom(scenario.phantom.name)
    scorer, model_path = load_scorer(args.model, phantom.kind, args.multi_phantom_model, device)
    scenario_path = resolve_scenario_path(args.scenario)
    match_live_image_size(scenario, scorer, scenario_path)  # unless the file sets it
    inputs = [scenario_path, model_path]
    out = Path(args.out) if args.out else default_run_folder("scan")
    report_path = check_output_path(args.report or out / "report.json", inputs)
    volume_path = check_output_path(out / "volume.nrrd", inputs)
    video_path = check_output_path(out / "bmode.mp4", inputs)
    log_path = check_output_path(out / "scan.log", inputs)
    if args.html:
        check_output_path(args.html, inputs)
    if args.log:
        check_output_path(args.log, inputs + [report_path, volume_path, video_path, log_path], suffixes=(".npz",),
                          flag="--log")
    meshcat = start_meshcat("scan", args.meshcat, args.html, scenario.visualization.publish_period_s)
    if meshcat is not None:
        frame_phantom(meshcat, phantom_pose_in_world(scenario), phantom.box_size_m)
    result = RunScan(scenario, scorer, meshcat, progress=True, realtime=args.meshcat,
                     signal_log_period_s=0.01 if args.log else None)
    report = dict(result.report)
    report["scan_region_source"] = region_source
    report["scenario"] = str(scenario_path)
    report["model"] = str(model_path)
    report["device"] = device
    written: list[tuple[str, Path]] = []
    if result.volume is not None:
        write_volume(result.volume, volume_path)
        report["volume"] = str(volume_path)
        written.append(("volume", volume_path))
    if result.video is not None and len(result.video):
        period = float(scenario.visualization.publish_period_s)
        times = result.video.timestamps_s
        fps = 1.0 / float(times[1] - times[0]) if len(times) > 1 else 1.0 / period
        write_video(result.video.frames, video_path, fps)
        report["video"] = str(video_path)
        written.append(("B-mode video", video_path))
    if write_html_replay("scan", meshcat, args.html, report, announce=False) is not None:
        written.append(("HTML replay", Path(args.html)))
    summary = format_scan_summary(report)
    log = [f"scenario {scenario_path}", f"model {model_path}",
           f"phantom {phantom.name} at x {scenario.phantom.x_mm:g} mm, y {scenario.phantom.y_mm:g} mm, "
           f"yaw {scenario.phantom.yaw_deg:g} deg", "phases:", *phase_log_lines(result.phase_log), summary]
    atomic_write_bytes(log_path, ("\n".join(log) + "\n").encode())
    report["log"] = str(log_path)
    written.append(("log", log_path))
    if args.log:
        from sonographer.analysis.signal_log import write_signal_log
        from sonographer.planning.phases import PHASES
        from sonographer.systems.hybrid_controller import MONITOR_NAMES

        write_signal_log(args.log, result.extra["signals"], list(PHASES), list(MONITOR_NAMES))
        report["signal_log"] = str(args.log)
        written.append(("signal log", Path(args.log)))
    write_json_report(report_path, report)
    written.insert(0, ("report", report_path))
    print(summary)
    for what, path in written:
        print(f"scan: wrote {path} ({what})", file=sys.stderr)
    if report["status"] != "done":
        print(f"sonographer: scan failed: {report['failure']}", file=sys.stderr)
        return 1
    return 0


def _fmt(value, spec: str) -> str:
    return "n/a" if value is None or (isinstance(value, float) and not math.isfinite(value)) else format(value, spec)


def format_scan_summary(r: dict) -> str:
    """The few lines ``sonographer scan`` prints."""
    kind = "e_d" if r.get("target_kind") == "line" else "position error"
    rot = "e_r" if r.get("target_kind") == "line" else "rotation error"
    lines = [
        f"phantom {r['phantom']} ({r['anatomy']}), status {r['status']}",
        f"{kind} = {_fmt(r.get('e_d_mm'), '.2f')} mm, {rot} = {_fmt(r.get('e_r_deg'), '.2f')} deg "
        f"(coarse: {_fmt(r.get('coarse_e_d_mm'), '.2f')} mm, {_fmt(r.get('coarse_e_r_deg'), '.2f')} deg)",
        f"max force {_fmt(r.get('max_force_N'), '.1f')} N (safety stop {'TRIPPED' if r.get('safety_stopped') else 'not tripped'}); sweep {r.get('sweep_frames')} frames; "
        f"coarse plan {_fmt(r.get('coarse_plan_s'), '.1f')} s over {r.get('n_coarse_images')} images "
        f"({_fmt(r.get('coarse_slice_ms_per_image'), '.2f')} + {_fmt(r.get('coarse_reward_ms_per_image'), '.2f')} ms/image); "
        f"fine search {r.get('fine_strategy')}: {r.get('fine_moves')} moves"
        + (f" (from live-checked candidate {r.get('chosen_candidate')} of {len(r['coarse_candidates'])})"
           if r.get("coarse_candidates") else ""),
        f"total {_fmt(r.get('total_wall_s'), '.1f')} s wall for {_fmt(r.get('sim_time_s'), '.1f')} s simulated",
    ]
    return "\n".join(lines)


def run_bench_scan(args: argparse.Namespace) -> int:
    """Handler of ``sonographer bench scan``: runs one timed scan, prints the tables, writes the report."""
    from sonographer.imaging.phantoms import get_phantom
    from sonographer.planning.bench_scan import bench_scan, format_bench_scan
    from sonographer.planning.scan_setup import match_live_image_size
    from sonographer.reporting import check_output_path, write_json_report
    from sonographer.scenario import resolve_scenario_path

    if args.report:
        check_output_path(args.report)
    scenario = scan_scenario(args)
    device = resolve_device(args.device)
    import torch

    torch.set_num_threads(1)
    scorer, model_path = load_scorer(args.model, get_phantom(scenario.phantom.name).kind, device=device)
    match_live_image_size(scenario, scorer, resolve_scenario_path(args.scenario))
    report = bench_scan(scenario, scorer, short=args.short, on_demand_imaging=not args.eager_imaging,
                        progress=sys.stderr.isatty())
    report["model"] = str(model_path)
    report["device"] = device
    print(format_bench_scan(report))
    if args.report:
        write_json_report(args.report, report)
        print(f"bench scan: wrote {args.report}", file=sys.stderr)
    return 0 if report["status"] == "done" else 1


def run_bench_plan(args: argparse.Namespace) -> int:
    import torch

    torch.set_num_threads(1)
    from sonographer.planning.bench import bench_plan
    from sonographer.reporting import write_json_report

    report = bench_plan(args.model, args.phantom, progress=True)
    for key in ("slice_ms_per_image", "reward_ms_per_image", "plan_ms_per_image", "coarse_plan_s", "n_images",
                "speedup_vs_paper"):
        print(f"{key}: {report[key]:.3f}" if isinstance(report[key], float) else f"{key}: {report[key]}")
    if args.report:
        write_json_report(args.report, report)
        print(f"bench plan: wrote {args.report}", file=sys.stderr)
    return 0


def run_bench_fine_search(args: argparse.Namespace) -> int:
    import torch

    torch.set_num_threads(1)
    from sonographer.geometry import ImageGeometry
    from sonographer.imaging.phantoms import get_phantom
    from sonographer.imaging.presets import default_preset_name, get_preset
    from sonographer.planning.bench import bench_fine_search
    from sonographer.reporting import write_json_report

    phantom = get_phantom(args.phantom)
    scorer, path = load_scorer(args.model, phantom.kind)
    depth = get_preset(default_preset_name(phantom.kind)).depth_m
    rows, cols = scorer.image_shape
    report = bench_fine_search(scorer.score, args.phantom, n_starts=args.starts, start_error_mm=args.start_error_mm,
                               start_error_deg=args.start_error_deg, seed=args.seed,
                               geometry=ImageGeometry(depth_m=depth, rows=rows, cols=cols))
    report["model"] = str(path)
    grid_moves = report["strategies"]["grid"]["mean_moves"]
    for name, s in report["strategies"].items():
        print(f"{name}: {s['mean_moves']:.0f} moves ({100 * s['mean_moves'] / grid_moves:.0f} % of grid), "
              f"e_d {s['mean_e_d_mm']:.2f} mm (worst {s['worst_e_d_mm']:.2f}), "
              f"e_r {s['mean_e_r_deg']:.2f} deg (worst {s['worst_e_r_deg']:.2f})")
    if args.report:
        write_json_report(args.report, report)
    return 0
