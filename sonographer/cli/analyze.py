"""``sonographer analyze ...``: the force loop analysed as a dynamical system (docs/analysis.md).

Examples::

    sonographer analyze force-step --scenario default --scenario kidney --plot steps.png --report steps.json
    sonographer analyze force-frequency --plot bode.png --report freq.json
    sonographer analyze lateral-step --step-mm 5 --plot lateral.png
    sonographer analyze linearize --compare --plot bode_linear.png --report linear.json
    sonographer analyze robustness --grid docs/robustness_grid.yaml --out robustness/ --processes 2
"""

from __future__ import annotations

import argparse
import sys
import time

from sonographer.cli import _args


def _common(parser: argparse.ArgumentParser, many: bool = False) -> None:
    if many:
        parser.add_argument("--scenario", action="append", default=None,
                            help="built-in scenario name or YAML path; repeat to compare (default: default)")
    else:
        parser.add_argument("--scenario", default="default", help="built-in scenario name or YAML path")
    parser.add_argument("--report", default=None, help="write the JSON report here")
    parser.add_argument("--plot", default=None, metavar="PNG", help="write the figure here")


def register(subparsers) -> None:
    """Adds ``sonographer analyze`` and its sub-commands."""
    analyze = subparsers.add_parser("analyze", help="step/frequency responses, linearization and robustness maps "
                                                    "of the force loop")
    sub = analyze.add_subparsers(dest="analysis", metavar="ANALYSIS")
    analyze.set_defaults(func=lambda args: (analyze.print_help(), 2)[1])

    step = sub.add_parser("force-step", help="step the desired force while pressing; rise, overshoot, settling",
                          description="Press the phantom's centre and step the desired force (default 2 -> 5 -> 10 "
                                      "-> 5 N); per step rise time (10-90 %%), overshoot, settling time (2 %% band), "
                                      "steady-state error and peak force, for the true and the sensed force.")
    _common(step, many=True)
    step.add_argument("--forces", default="2,5,10,5", help="set points, N, comma separated (default 2,5,10,5)")
    step.add_argument("--hold-s", type=_args.FiniteFloat(0.3, 30.0, unit="s"), default=1.5,
                      help="time at each set point after the first, s (default 1.5)")
    step.add_argument("--first-hold-s", type=_args.FiniteFloat(0.5, 30.0, unit="s"), default=2.0,
                      help="time at the first set point, contact included, s (default 2)")
    step.set_defaults(func=run_force_step)

    freq = sub.add_parser("force-frequency", help="closed-loop force frequency response from a multisine",
                          description="Press at a set point and add a multisine (Schroeder phases, harmonics of "
                                      "1/period, amplitudes capped so the force-rate limit never acts) to the "
                                      "desired force; the response desired -> true (and sensed) force at each "
                                      "excited frequency, the -3 dB bandwidth and a Bode plot.")
    _common(freq, many=True)
    freq.add_argument("--set-point", type=_args.FiniteFloat(0.5, 20.0, unit="N"), default=5.0, help="N (default 5)")
    freq.add_argument("--amplitude", type=_args.FiniteFloat(0.01, 2.0, unit="N"), default=0.5,
                      help="largest component amplitude, N (default 0.5)")
    freq.add_argument("--f-min", type=_args.FiniteFloat(0.1, 50.0, unit="Hz"), default=0.25, help="Hz (default 0.25)")
    freq.add_argument("--f-max", type=_args.FiniteFloat(0.5, 200.0, unit="Hz"), default=100.0, help="Hz (default 100)")
    freq.add_argument("--freqs", type=_args.IntRange(2, 60, "a count"), default=20, help="components (default 20)")
    freq.add_argument("--period-s", type=_args.FiniteFloat(1.0, 20.0, unit="s"), default=4.0,
                      help="multisine period, s (default 4: 0.25 Hz resolution)")
    freq.add_argument("--periods", type=_args.IntRange(1, 10, "a count"), default=2, help="measured periods (default 2)")
    freq.set_defaults(func=run_force_frequency)

    lat = sub.add_parser("lateral-step", help="step the pose along x_I while in contact",
                         description="Press at --force, then step the commanded pose --step-mm along the probe's "
                                     "long axis x_I: tracking error, rise, overshoot, and the force disturbance.")
    _common(lat)
    lat.add_argument("--force", type=_args.FiniteFloat(0.5, 20.0, unit="N"), default=5.0, help="N (default 5)")
    lat.add_argument("--step-mm", type=_args.FiniteFloat(0.1, 20.0, unit="mm"), default=5.0, help="mm (default 5)")
    lat.set_defaults(func=run_lateral_step)

    lin = sub.add_parser("linearize", help="linear model of controller + station around a contact equilibrium",
                         description="Settle a press, linearize the analysis plant (central differences with finite "
                                     "steps, 'secant', or Drake's FirstOrderTaylorApproximation, 'taylor') and the "
                                     "controller by central differences, close the loop; poles, DC gain, bandwidth, "
                                     "margins; with --compare also the simulated frequency response at the same "
                                     "settings, side by side.")
    _common(lin)
    lin.add_argument("--force", type=_args.FiniteFloat(0.5, 20.0, unit="N"), default=5.0, help="N (default 5)")
    lin.add_argument("--plant", choices=("secant", "taylor", "both"), default="secant",
                     help="plant linearization: 'secant' (finite steps across the friction band; predicts "
                          "0.1-0.5 N excitations), 'taylor' (exact local derivatives; predicts sub-micrometre "
                          "excitations) or both (default secant)")
    lin.add_argument("--compare", action="store_true", help="also run force-frequency and compare")
    lin.add_argument("--amplitude", type=_args.FiniteFloat(0.001, 2.0, unit="N"), default=0.5,
                     help="largest component amplitude of the --compare excitation, N (default 0.5)")
    lin.set_defaults(func=run_linearize)

    rob = sub.add_parser("robustness", help="grid of gains x tissue x sensing, each cell a short step simulation",
                         description="Each cell of --grid (a YAML product of scenario keys) is a short press with a "
                                     "force step, scored by overshoot, settling, steady error and peak force; cells "
                                     "run in parallel with the experiment runner; one heatmap per pair of axes with "
                                     "the stable region and the margin to the 25 N bound.")
    rob.add_argument("--grid", required=True, help="grid YAML file")
    rob.add_argument("--out", required=True, metavar="DIR", help="folder for report.json and the heatmaps")
    rob.add_argument("--processes", type=_args.IntRange(1, 64, "a count"), default=2, help="worker processes (default 2)")
    rob.add_argument("--ray", default=None, metavar="ADDRESS", help="run the cells on Ray ('local' for a local instance)")
    rob.add_argument("--speedup-cells", type=_args.IntRange(0, 64, "a count"), default=4,
                     help="also time this many cells with 1 and with 2 processes (default 4; 0: skip)")
    rob.add_argument("--value", default="overshoot_pct",
                     choices=("overshoot_pct", "settling_time_s", "steady_state_error_N", "peak_force_N"),
                     help="the figure each heatmap shows (default overshoot_pct)")
    rob.set_defaults(func=run_robustness)


def _scenarios(names):
    from sonographer.scenario import load_scenario

    return {name: load_scenario(name) for name in (names or ["default"])}


def _write(args, report: dict, what: str) -> None:
    from sonographer.reporting import write_json_report

    if args.report:
        write_json_report(args.report, report)
        print(f"{what}: wrote {args.report}", file=sys.stderr)


def _check_outputs(args) -> None:
    from sonographer.reporting import check_output_path

    if getattr(args, "report", None):
        check_output_path(args.report, suffixes=(".json",), flag="--report")
    if getattr(args, "plot", None):
        check_output_path(args.plot, suffixes=(".png",), flag="--plot")


def _fmt(v, digits: int = 3) -> str:
    return "n/a" if v is None else f"{v:.{digits}f}"


def run_force_step(args) -> int:
    """Handler of ``sonographer analyze force-step``."""
    from sonographer.errors import SonographerError

    try:
        forces = [float(f) for f in args.forces.split(",")]
    except ValueError:
        raise SonographerError(f"--forces {args.forces!r} must be comma-separated numbers") from None
    if len(forces) < 2 or any(not (0 < f < 25) for f in forces):
        raise SonographerError(f"--forces {args.forces!r}: give at least two set points in (0, 25) N")
    _check_outputs(args)
    scenarios = _scenarios(args.scenario)
    from sonographer.analysis.runs import run_force_steps

    runs, report = {}, {"command": "analyze force-step", "scenarios": {}}
    t0 = time.perf_counter()
    for name, scenario in scenarios.items():
        r = run_force_steps(scenario, forces, hold_s=args.hold_s, first_hold_s=args.first_hold_s)
        runs[name] = r
        report["scenarios"][name] = {"phantom": scenario.phantom.name, "sensing_mode": scenario.sensing.mode,
                                     **r.report()}
        for s in r.steps:
            print(f"{name}: {s['from_N']:g} -> {s['to_N']:g} N: rise {_fmt(s['rise_time_s'])} s, overshoot "
                  f"{_fmt(s['overshoot_pct'], 1)} %, settling {_fmt(s['settling_time_s'])} s, steady error "
                  f"{_fmt(s['steady_state_error_N'])} N, peak {_fmt(s['peak_force_N'])} N")
    report["wall_s"] = time.perf_counter() - t0
    if args.plot:
        from sonographer.analysis.plots import plot_steps
        plot_steps(runs, args.plot)
        print(f"force-step: wrote {args.plot}", file=sys.stderr)
    _write(args, report, "force-step")
    return 0


def run_force_frequency(args) -> int:
    """Handler of ``sonographer analyze force-frequency``."""
    from sonographer.errors import SonographerError

    if args.f_max <= args.f_min:
        raise SonographerError(f"--f-max {args.f_max:g} must exceed --f-min {args.f_min:g}")
    _check_outputs(args)
    from sonographer.analysis.frequency import as_frd
    from sonographer.analysis.runs import run_force_frequency as run

    report, frds = {"command": "analyze force-frequency", "scenarios": {}}, []
    t0 = time.perf_counter()
    for name, scenario in _scenarios(args.scenario).items():
        r = run(scenario, set_point_N=args.set_point, f_min_hz=args.f_min, f_max_hz=args.f_max, n_freqs=args.freqs,
                period_s=args.period_s, periods=args.periods, amplitude_N=args.amplitude)
        report["scenarios"][name] = {"phantom": scenario.phantom.name, **r.report()}
        frds.append(as_frd(r.freqs_hz, r.H, name=name))
        print(f"{name}: bandwidth (-3 dB) {_fmt(r.bandwidth_hz, 1)} Hz, gain at {r.freqs_hz[0]:g} Hz "
              f"{abs(r.H[0]):.4f}, rate limited: {r.rate_limited}")
    report["wall_s"] = time.perf_counter() - t0
    if args.plot:
        from sonographer.analysis.plots import plot_bode
        plot_bode(frds, args.plot, "desired -> true contact force (simulated)")
        print(f"force-frequency: wrote {args.plot}", file=sys.stderr)
    _write(args, report, "force-frequency")
    return 0


def run_lateral_step(args) -> int:
    """Handler of ``sonographer analyze lateral-step``."""
    _check_outputs(args)
    from sonographer.analysis.runs import run_lateral_step as run
    from sonographer.scenario import load_scenario

    r = run(load_scenario(args.scenario), force_N=args.force, step_mm=args.step_mm)
    report = {k: v for k, v in r.items() if not k.startswith("_")}
    print(f"lateral step {args.step_mm:g} mm: tracking error {_fmt(report['tracking_error_mm'])} mm, final "
          f"{_fmt(report['final_error_mm'])} mm, rise {_fmt(report['rise_time_s'])} s, overshoot "
          f"{_fmt(report['overshoot_pct'], 1)} %, force {report['force_min_N']:.3f}-{report['force_max_N']:.3f} N "
          f"(disturbance {report['force_disturbance_N']:.3f} N)")
    if args.plot:
        from sonographer.analysis.plots import plot_lateral
        plot_lateral(r, args.plot)
    _write(args, report, "lateral-step")
    return 0


def _linear_response(lin, freqs_hz):
    import numpy as np

    return np.array([complex(lin.sys(np.exp(2j * np.pi * f * lin.sys.dt))) for f in freqs_hz])


def run_linearize(args) -> int:
    """Handler of ``sonographer analyze linearize``."""
    import numpy as np

    _check_outputs(args)
    from sonographer.analysis.frequency import as_frd, bandwidth_hz
    from sonographer.analysis.linearize import (PlantSteps, contact_stiffness, equilibrium_from_press, linear_report,
                                                linearize_loop)
    from sonographer.scenario import load_scenario

    scenario = load_scenario(args.scenario)
    t0 = time.perf_counter()
    eq = equilibrium_from_press(scenario, args.force)
    kinds = ("secant", "taylor") if args.plant == "both" else (args.plant,)
    models = {kind: linearize_loop(scenario, eq=eq, plant_steps=PlantSteps() if kind == "secant" else None)
              for kind in kinds}
    sim = None
    if args.compare:
        from sonographer.analysis.runs import run_force_frequency as run
        sim = run(scenario, set_point_N=args.force, amplitude_N=args.amplitude)
        freqs = sim.freqs_hz
    else:
        freqs = np.geomspace(0.25, 100.0, 20)
    report = {"command": "analyze linearize", "scenario": args.scenario, "phantom": scenario.phantom.name,
              "plant": args.plant, "contact": contact_stiffness(scenario, eq)}
    dense = np.geomspace(0.1, 0.499 / scenario.plant.time_step, 400)
    for kind, lin in models.items():
        key = "linear" if kind == kinds[0] else "linear_taylor"
        report[key] = linear_report(lin, freqs)
        report[key]["bandwidth_dense_hz"] = bandwidth_hz(dense, _linear_response(lin, dense))
    if sim is not None:
        report["simulated"] = sim.report()
        report["comparison"] = {"freqs_hz": sim.freqs_hz.tolist(), "excitation_amplitude_N": args.amplitude,
                                "low_frequency_gain_simulated": float(abs(sim.H[0]))}
        for kind in kinds:
            key = "linear" if kind == kinds[0] else "linear_taylor"
            H_lin = np.array(report[key]["magnitude"])
            report["comparison"][f"magnitude_ratio_{kind}_over_simulated"] = (H_lin / np.abs(sim.H)).tolist()
            report["comparison"][f"low_frequency_gain_{kind}"] = float(H_lin[0])
    report["wall_s"] = time.perf_counter() - t0
    c = report["contact"]
    print(f"contact stiffness along z_I: {c['contact_stiffness_local_N_m']:.0f} N/m over +-"
          f"{c['local_half_span_m'] * 1e6:g} um, {c['contact_stiffness_secant_N_m']:.0f} N/m over +-"
          f"{c['secant_half_span_m'] * 1e6:g} um")
    for kind in kinds:
        lr = report["linear" if kind == kinds[0] else "linear_taylor"]
        print(f"linear model ({kind}): stable {lr['stable']} (largest |z| {lr['max_pole_magnitude']:.6f}), DC gain "
              f"{lr['dc_gain']:.4f}, -3 dB bandwidth {_fmt(lr['bandwidth_dense_hz'], 1)} Hz, gain at {freqs[0]:g} Hz "
              f"{lr['magnitude'][0]:.4f}, gain margin {_fmt(lr['gain_margin'], 2)}, phase margin "
              f"{_fmt(lr['phase_margin_deg'], 1)} deg")
    if sim is not None:
        print(f"simulated ({args.amplitude:g} N multisine): -3 dB bandwidth {_fmt(sim.bandwidth_hz, 1)} Hz, gain at "
              f"{freqs[0]:g} Hz {abs(sim.H[0]):.4f}, rate limited: {sim.rate_limited}")
    _write(args, report, "linearize")
    if args.plot:
        import control

        from sonographer.analysis.plots import plot_bode
        # python-control refuses '.' in system names: the amplitude is given in mN
        items = [as_frd(sim.freqs_hz, sim.H, f"simulated {args.amplitude * 1e3:.0f} mN")] if sim is not None else []
        f_plot = sim.freqs_hz if sim is not None else freqs
        for kind, lin in models.items():
            items.append(control.frd(_linear_response(lin, f_plot), 2 * np.pi * f_plot, name=f"linear ({kind})"))
        plot_bode(items, args.plot, f"desired -> contact force, {scenario.phantom.name}")
        print(f"linearize: wrote {args.plot}", file=sys.stderr)
    return 0


def run_robustness(args) -> int:
    """Handler of ``sonographer analyze robustness``."""
    from pathlib import Path

    from sonographer.analysis.plots import plot_heatmap
    from sonographer.analysis.robustness import CellTrial, cell_specs, load_grid, pair_maps
    from sonographer.planning.experiment import run_trials
    from sonographer.reporting import check_output_path, write_json_report

    grid = load_grid(args.grid)
    out = Path(args.out)
    report_path = check_output_path(out / "report.json", [args.grid])
    cells = grid.cells()
    trial = CellTrial(grid)
    report = {"command": "analyze robustness", "grid": str(args.grid), "axes": grid.axes, "fixed": grid.fixed,
              "cells": len(cells), "processes": args.processes, "ray": args.ray}
    if args.speedup_cells:
        k = min(args.speedup_cells, len(cells))
        walls = {}
        for p in (1, 2):
            t0 = time.perf_counter()
            run_trials(cell_specs(k), trial, processes=p, progress=False)
            walls[p] = time.perf_counter() - t0
        report["speedup"] = {"cells": k, "wall_1_process_s": walls[1], "wall_2_processes_s": walls[2],
                             "speedup": walls[1] / walls[2]}
        print(f"robustness: {k} cells: 1 process {walls[1]:.1f} s, 2 processes {walls[2]:.1f} s, speed-up "
              f"{walls[1] / walls[2]:.2f}")
    t0 = time.perf_counter()
    results = run_trials(cell_specs(len(cells)), trial, processes=args.processes, ray_address=args.ray)
    report["wall_s"] = time.perf_counter() - t0
    report["results"] = results
    report["stable_cells"] = int(sum(bool(r.get("stable")) for r in results))
    peaks = [r["peak_force_N"] for r in results if r.get("peak_force_N") is not None]
    report["worst_peak_force_N"] = max(peaks) if peaks else None
    heatmaps = []
    for (ky, kx), (v, s, m) in pair_maps(grid, results, args.value).items():
        name = f"heatmap_{ky.replace('.', '-')}__{kx.replace('.', '-')}.png"
        plot_heatmap(v, s, m, [f"{x:g}" for x in grid.axes[kx]], [f"{y:g}" for y in grid.axes[ky]], kx, ky,
                     args.value, out / name)
        heatmaps.append(str(out / name))
    report["heatmaps"] = heatmaps
    write_json_report(report_path, report)
    print(f"robustness: {len(cells)} cells in {report['wall_s']:.0f} s, {report['stable_cells']} stable, worst peak "
          f"{_fmt(report['worst_peak_force_N'], 2)} N; wrote {report_path} and {len(heatmaps)} heatmaps")
    return 0
