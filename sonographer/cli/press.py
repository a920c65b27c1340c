"""``sonographer press``: approach, press (and optionally slide), retract; and ``sonographer bench station``.

Examples::

    sonographer press                                  # 5 N for 3 s on the default scenario
    sonographer press --force 5 --slide-mm 40 --slide-speed 10 --report press.json
    sonographer press --force 0 --depth-mm 30          # pose command 30 mm into the phantom (trips the stop)
    sonographer press --html press.html                # self-contained replay with contact-force arrows
    sonographer bench station --runs 3 --report bench_station.json
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys


def _add_press_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--scenario", default="default",
                        help="built-in scenario name or YAML path (default: default)")
    parser.add_argument("--force", type=float, default=5.0, help="desired contact force, N (default 5)")
    parser.add_argument("--duration", type=float, default=3.0,
                        help="press time before the slide / retract, s (default 3)")
    parser.add_argument("--slide-mm", type=float, default=0.0,
                        help="slide this far along the phantom's x axis while pressing, mm (default 0)")
    parser.add_argument("--slide-speed", type=float, default=10.0, help="slide speed, mm/s (default 10)")
    parser.add_argument("--depth-mm", type=float, default=0.0,
                        help="with --force 0: command the probe this far into the phantom in pose mode, mm")
    parser.add_argument("--probe-yaw-deg", type=float, default=0.0,
                        help="probe long axis relative to the phantom's x axis, degrees (default 0)")
    parser.add_argument("--x-mm", type=float, default=0.0, help="press point x in the phantom frame, mm")
    parser.add_argument("--y-mm", type=float, default=0.0, help="press point y in the phantom frame, mm")
    parser.add_argument("--hover-mm", type=float, default=30.0,
                        help="start height of the probe face above the surface, mm (default 30)")


def register(subparsers) -> None:
    """Adds ``sonographer press``."""
    parser = subparsers.add_parser(
        "press", help="simulate the station: approach, press at a force, optionally slide, retract",
        description="Start above the phantom, approach, press at --force N (hybrid force/impedance control, "
                    "25 N safety stop, safety envelope of docs/station.md), optionally slide, retract; print "
                    "and save a JSON report.")
    _add_press_arguments(parser)
    parser.add_argument("--report", default=None, help="write the JSON report here")
    parser.add_argument("--log", default=None, metavar="FILE.npz",
                        help="write the run's signals (joint state, probe pose and command, true and sensed wrench, "
                             "desired force, phase, safety status; every control period) as one .npz "
                             "(docs/analysis.md)")
    parser.add_argument("--meshcat", action="store_true",
                        help="serve a live Meshcat view on localhost and run at real-time speed")
    parser.add_argument("--html", default=None, metavar="PATH",
                        help="write a self-contained HTML replay of the run (with contact-force arrows)")
    parser.set_defaults(func=run_press_command)


def register_bench(bench_subparsers) -> None:
    """Adds ``sonographer bench station``."""
    parser = bench_subparsers.add_parser(
        "station", help="real-time factor of the press scenario (median of several runs)")
    parser.add_argument("--scenario", default="default", help="built-in scenario name or YAML path")
    parser.add_argument("--runs", type=int, default=3, help="number of runs (default 3)")
    parser.add_argument("--duration", type=float, default=3.0, help="press time per run, s (default 3)")
    parser.add_argument("--report", default=None, help="write the JSON report here")
    parser.set_defaults(func=run_bench_command)


def _options(args):
    from sonographer.diagrams.press import PressOptions

    return PressOptions(force_N=args.force, duration_s=args.duration, slide_mm=args.slide_mm,
                        slide_speed_mm_s=args.slide_speed, depth_mm=args.depth_mm,
                        probe_yaw_deg=args.probe_yaw_deg, hover_mm=args.hover_mm, x_mm=args.x_mm, y_mm=args.y_mm)


def _check_report_path(path, inputs):
    from sonographer.reporting import check_output_path

    if path is not None:
        check_output_path(path, inputs if isinstance(inputs, list) else [inputs])


def _print_summary(report: dict) -> None:
    def fmt(key, unit="", digits=3):
        value = report.get(key)
        if value is None:
            return f"{key}=n/a"
        if isinstance(value, bool):
            return f"{key}={value}"
        return f"{key}={value:.{digits}f}{unit}"

    keys = [("desired_force_N", " N"), ("mean_force_N", " N"), ("std_force_N", " N"), ("max_force_N", " N"),
            ("settle_time_s", " s"), ("lateral_error_mm", " mm"), ("tilt_error_deg", " deg"),
            ("safety_stopped", ""), ("real_time_factor", "")]
    print("press: " + ", ".join(fmt(k, u) for k, u in keys))
    if report.get("safety_stopped"):
        print(f"press: SAFETY STOP latched at t={report['safety_trip_time_s']:.3f} s "
              f"(force > {report['safety_force_limit_N']:g} N); force below 2 N after "
              f"{report.get('force_below_2N_after_trip_s')} s", file=sys.stderr)


def run_press_command(args) -> int:
    """Handler of ``sonographer press``."""
    from sonographer.scenario import load_scenario, resolve_scenario_path

    scenario_path = resolve_scenario_path(args.scenario)
    scenario = load_scenario(scenario_path)
    options = _options(args)
    _check_report_path(args.report, scenario_path)
    if args.html is not None:
        _check_report_path(args.html, [scenario_path] + ([args.report] if args.report else []))
    if args.log is not None:
        from sonographer.reporting import check_output_path

        check_output_path(args.log, [scenario_path] + [p for p in (args.report, args.html) if p],
                          suffixes=(".npz",), flag="--log")

    from sonographer.cli._meshcat import start_meshcat, write_html_replay
    from sonographer.diagrams.press import RunPress, validate_press_options
    from sonographer.imaging.phantoms import get_phantom

    from sonographer.safety import SETPOINT_MARGIN_N

    validate_press_options(options, get_phantom(scenario.phantom.name).box_size_m,
                           scenario.controller.max_speed_mm_s)
    limit = scenario.controller.safety_force_limit_n
    if options.force_N > limit:
        print(f"press: --force {options.force_N:g} N is above the {limit:g} N contact-force limit: the controller "
              f"clamps the setpoint to {limit + SETPOINT_MARGIN_N:g} N and the safety stop trips at the limit",
              file=sys.stderr)
    meshcat = start_meshcat("press", args.meshcat, args.html, scenario.visualization.publish_period_s)
    result = RunPress(scenario, options, meshcat, progress=True, realtime=args.meshcat)
    report = dict(result.report)
    report["scenario"] = str(scenario_path)
    write_html_replay("press", meshcat, args.html, report)
    _print_summary(report)
    if args.log:
        from sonographer.analysis.signal_log import press_signals, write_signal_log
        from sonographer.systems.hybrid_controller import MONITOR_NAMES
        from sonographer.systems.probe_command import PHASES

        write_signal_log(args.log, press_signals(result), list(PHASES), list(MONITOR_NAMES))
        print(f"press: wrote {args.log}", file=sys.stderr)
    if args.report:
        from sonographer.reporting import write_json_report

        write_json_report(args.report, report)
        print(f"press: wrote {args.report}", file=sys.stderr)
    return 0


def run_bench_command(args) -> int:
    """Handler of ``sonographer bench station``: median real-time factor of several press runs."""
    import os

    from sonographer.diagrams.press import PressOptions, RunPress
    from sonographer.errors import SonographerError
    from sonographer.scenario import load_scenario, resolve_scenario_path

    if args.runs < 1:
        raise SonographerError(f"--runs {args.runs} must be at least 1")
    if not (math.isfinite(args.duration) and args.duration > 0):
        raise SonographerError(f"--duration {args.duration:g} must be positive")
    scenario_path = resolve_scenario_path(args.scenario)
    scenario = load_scenario(scenario_path)
    _check_report_path(args.report, scenario_path)
    from tqdm import tqdm

    rtfs, cpu_rtfs, walls, sims = [], [], [], []
    for _ in tqdm(range(args.runs), desc="bench station", unit="run", file=sys.stderr):
        result = RunPress(scenario, PressOptions(force_N=5.0, duration_s=args.duration))
        rtfs.append(result.report["real_time_factor"])
        cpu_rtfs.append(result.report["cpu_real_time_factor"])
        walls.append(result.report["wall_time_s"])
        sims.append(result.report["sim_time_s"])
    try:
        load = os.getloadavg()[0]
    except OSError:  # pragma: no cover
        load = None
    report = {"benchmark": "station", "scenario": str(scenario_path), "runs": args.runs,
              "time_step_s": scenario.plant.time_step, "sim_time_s": sims[0],
              "real_time_factor": statistics.median(rtfs), "real_time_factors": rtfs,
              "cpu_real_time_factor": statistics.median(cpu_rtfs), "cpu_real_time_factors": cpu_rtfs,
              "wall_time_s": walls, "load_average_1min": load, "cpu_count": os.cpu_count()}
    print(f"bench station: real_time_factor={report['real_time_factor']:.2f} (median of {args.runs}; "
          f"runs {', '.join(f'{r:.2f}' for r in rtfs)}; CPU-time factor {report['cpu_real_time_factor']:.2f}; "
          f"load {load})")
    if args.report:
        from sonographer.reporting import write_json_report

        write_json_report(args.report, report)
    return 0
