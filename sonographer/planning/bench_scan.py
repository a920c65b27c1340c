"""``sonographer bench scan``: where the closed loop's wall time goes, by phase and by part.

One scan (:func:`sonographer.planning.scan_run.RunScan`) runs with a
:class:`~sonographer.planning.callback_timing.CallbackTimer`; its phase log (simulated and wall time at
every phase change of the supervisor) gives the wall time and real-time factor of each phase, and the
timer the exclusive wall time of each part:

- ``imaging``: the live B-mode image (``UsImageSynthesizer``);
- ``recorder``: the sweep and video recorders;
- ``reward``: the live reward (``RewardSystem``);
- ``compounding`` and ``planner``: the coarse planner's compounding, and its slicing, scoring and
  smoothing;
- ``supervisor``: the phase machine and the fine-search strategy;
- ``monitor``: the runner's per-step monitor (phase log, progress);
- ``physics``: the rest of the simulation's wall time: the plant's contact dynamics, the station's
  controller and sensors, and the Drake framework's own event handling (wall time less the parts
  above).

The supervisor's ``plan`` phase takes no simulated time; it is reported split into ``compounding`` and
``coarse plan``.  Units: seconds; ``rtf`` = simulated / wall seconds.
"""

from __future__ import annotations

import os
import time
from typing import Any

from sonographer.planning.callback_timing import CallbackTimer

PARTS = ("physics", "imaging", "recorder", "reward", "compounding", "planner", "supervisor", "monitor")


def short_scenario(scenario):
    """A shorter scan of the same loop: one 50 mm sweep line over vessel 1 of the default phantom, a
    coarser coarse-plan grid (R_z by 15 deg, R_x -10..10 by 10 deg) and at most 10 fine-search moves
    settling 0.15 s (as ``tests/test_planning_scan.py``'s pinned short scan, at the model's image size)."""
    scenario.scan.region_mm = [[25.0, -30.0], [-25.0, -30.0], [-25.0, 0.0]]
    scenario.planner.rz_step_deg = 15.0
    scenario.planner.rx_min_deg, scenario.planner.rx_max_deg, scenario.planner.rx_step_deg = -10.0, 10.0, 10.0
    scenario.fine_search.max_moves = 10
    scenario.fine_search.settle_s = 0.15
    return scenario


def phase_table(phase_log: list[tuple[float, float, str]], end_sim_s: float, end_wall_s: float,
                timer: CallbackTimer, compound_s: float | None, plan_s: float | None) -> list[dict[str, Any]]:
    """Rows ``{phase, sim_s, wall_s, rtf, parts}`` from the phase log (``(sim s, wall s since the start,
    name)`` at each change) and the timer; the ``plan`` phase is split into compounding and coarse plan."""
    by_phase = timer.by_phase()
    rows = []
    for k, (t, w, name) in enumerate(phase_log):
        t_next, w_next = (phase_log[k + 1][0], phase_log[k + 1][1]) if k + 1 < len(phase_log) else (end_sim_s, end_wall_s)
        sim_s, wall_s = t_next - t, w_next - w
        parts = dict(by_phase.get(name, {}))
        parts["physics"] = max(0.0, wall_s - sum(parts.values()))
        if name == "plan" and compound_s is not None and plan_s is not None:
            rows.append({"phase": "compounding", "sim_s": 0.0, "wall_s": compound_s, "rtf": None,
                         "parts": {"compounding": compound_s}})
            rows.append({"phase": "coarse plan", "sim_s": 0.0, "wall_s": plan_s, "rtf": None,
                         "parts": {"planner": plan_s}})
            rest = wall_s - compound_s - plan_s
            rows.append({"phase": "plan (waiting)", "sim_s": sim_s, "wall_s": max(0.0, rest),
                         "rtf": sim_s / rest if rest > 0.1 else None,   # a few ticks: no meaningful rate
                         "parts": {k: v for k, v in parts.items() if k not in ("compounding", "planner")}})
            continue
        if name in ("done", "failed"):
            continue
        rows.append({"phase": name, "sim_s": sim_s, "wall_s": wall_s, "rtf": sim_s / wall_s if wall_s > 0 else None,
                     "parts": parts})
    return rows


def bench_scan(scenario, scorer, short: bool = False, on_demand_imaging: bool = True,
               progress: bool = False) -> dict[str, Any]:
    """Runs one scan with callback timing and returns the report (``phases``, ``parts``, the scan's
    own report keys, the load average)."""
    from sonographer.planning.scan_run import RunScan

    if short:
        scenario = short_scenario(scenario)
    timer = CallbackTimer()
    load_before = os.getloadavg()
    t0 = time.perf_counter()
    result = RunScan(scenario, scorer, progress=progress, timer=timer, on_demand_imaging=on_demand_imaging)
    wall = time.perf_counter() - t0
    r = result.report
    build_s = float(r["build_s"])
    sim_wall = float(r["total_wall_s"]) - build_s
    phase_log = [(t, w - build_s, name) for t, w, name in result.phase_log]
    # The plan phase's split: compounding and coarse plan (slicing, scoring, smoothing) wall seconds.
    rows = phase_table(phase_log, float(r["sim_time_s"]), sim_wall, timer, r.get("compounding_s"),
                       r.get("coarse_plan_s"))
    parts = {k: 0.0 for k in PARTS}
    parts.update(timer.by_part())
    parts["physics"] = max(0.0, sim_wall - sum(v for k, v in parts.items() if k != "physics"))
    synth = result.extra["handles"].station.GetSubsystemByName("us_image_synthesizer")
    return {
        "command": "bench scan", "variant": "short" if short else "default",
        "phantom": r["phantom"], "status": r["status"], "on_demand_imaging": on_demand_imaging,
        "sim_time_s": r["sim_time_s"], "total_wall_s": wall, "build_s": build_s, "simulate_wall_s": sim_wall,
        "realtime_factor": r["sim_time_s"] / sim_wall if sim_wall > 0 else None,
        "phases": rows, "parts_s": parts, "part_calls": timer.calls_by_part(),
        "live_images_made": int(getattr(synth, "n_images", 0)),
        "sweep_frames": r["sweep_frames"], "n_coarse_images": r["n_coarse_images"],
        "compounding_s": r.get("compounding_s"), "coarse_plan_s": r.get("coarse_plan_s"),
        "fine_moves": r["fine_moves"], "e_d_mm": r["e_d_mm"], "e_r_deg": r["e_r_deg"],
        "max_force_N": r["max_force_N"],
        "load_average_before": [round(v, 2) for v in load_before],
        "load_average_after": [round(v, 2) for v in os.getloadavg()], "cpu_count": os.cpu_count(),
    }


def format_bench_scan(report: dict[str, Any]) -> str:
    """The printed tables: one row per phase, then the parts over the whole run."""
    def num(v, spec=".1f"):
        return "-" if v is None else format(v, spec)

    lines = [f"{'phase':<16}{'sim s':>8}{'wall s':>9}{'rtf':>7}  largest parts (wall s)"]
    for row in report["phases"]:
        top = sorted(row["parts"].items(), key=lambda kv: -kv[1])[:3]
        lines.append(f"{row['phase']:<16}{num(row['sim_s']):>8}{num(row['wall_s']):>9}{num(row['rtf'], '.2f'):>7}  "
                     + ", ".join(f"{k} {v:.1f}" for k, v in top if v > 0.05))
    lines.append(f"{'total':<16}{num(report['sim_time_s']):>8}{num(report['simulate_wall_s']):>9}"
                 f"{num(report['realtime_factor'], '.2f'):>7}  (+ {report['build_s']:.1f} s to build)")
    lines.append("")
    lines.append(f"{'part':<14}{'wall s':>9}{'share':>8}{'calls':>9}")
    total = sum(report["parts_s"].values()) or 1.0
    for part, seconds in sorted(report["parts_s"].items(), key=lambda kv: -kv[1]):
        calls = report["part_calls"].get(part, "")
        lines.append(f"{part:<14}{seconds:>9.1f}{100 * seconds / total:>7.0f}%{calls:>9}")
    lines.append(f"live images made: {report['live_images_made']}; status {report['status']}, "
                 f"e_d {num(report['e_d_mm'], '.2f')} mm, e_r {num(report['e_r_deg'], '.2f')} deg; "
                 f"load average before {report['load_average_before']}, after {report['load_average_after']}")
    return "\n".join(lines)
