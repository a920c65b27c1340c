"""Running the acquisition Diagram to the end and measuring it: :func:`RunScan` -> :class:`ScanResult`.

:func:`RunScan` builds the Diagram (:func:`sonographer.diagrams.acquisition.MakeAcquisitionDiagram`),
simulates until the fine-search supervisor is done or has failed, and measures the final probe pose
against the phantom's ground truth (:mod:`sonographer.planning.metrics`); :func:`scan_report` turns
what the run left in its context into the JSON report (keys in docs/planning.md).  Report units: mm,
degrees, newtons, seconds.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import EventStatus

from sonographer.diagrams.acquisition import (AcquisitionHandles, MakeAcquisitionDiagram, region_points_Ph,
                                              timed_systems)
from sonographer.diagrams.station import SetStationInitialConfiguration
from sonographer.planning.callback_timing import CallbackTimer, attach_timer
from sonographer.planning.metrics import phantom_errors
from sonographer.planning.phases import DONE, FAILED, PHASES
from sonographer.planning.scan_setup import region_source
from sonographer.scenario import Scenario


@dataclass
class ScanResult:
    """Everything a scan produced.

    Attributes:
        report: the JSON report (see docs/planning.md for the keys).
        volume: the compounded sweep (a ``Volume`` in W) or None.
        coarse: the ``CoarseResult`` or None.
        sweep: the recorded ``TrackedSequence``.
        video: the live frames (``TrackedSequence``) for the B-mode video, or None.
        history: the fine search's visited poses and rewards.
        X_WI_final: (4, 4) measured final probe pose.
        phase_log: ``(simulated s, wall s since the start, phase name)`` at every phase change.
        extra: the diagram, simulator and handles (for tools).
    """

    report: dict[str, Any]
    volume: Any
    coarse: Any
    sweep: Any
    video: Any
    history: list[dict]
    X_WI_final: np.ndarray
    phase_log: list[tuple[float, float, str]] = field(default_factory=list)
    extra: dict[str, Any] = field(default_factory=dict)


def coarse_progress_text(done: int, total: int, elapsed_s: float) -> str:
    """``"coarse plan 12/40 batches, 9 s left"``: the plan's progress and the time left at its rate so far."""
    if done <= 0 or elapsed_s <= 0:
        return f"coarse plan {done}/{total} batches"
    left = elapsed_s / done * max(0, total - done)
    return f"coarse plan {done}/{total} batches, {left:.0f} s left"


class ScanProgress:
    """The scan's tqdm bar on stderr: simulated seconds, the supervisor's phase and, while the coarse
    planner runs (wall-clock seconds in one discrete update, no simulated time), its batches and the
    time left.  ``enabled=False`` shows nothing; the methods are then no-ops."""

    def __init__(self, enabled: bool = True, min_interval_s: float = 0.5):
        self._bar = None
        if enabled:
            from tqdm import tqdm
            self._bar = tqdm(total=None, desc="scan", unit=" sim s", leave=False, mininterval=1.0,
                             bar_format="{desc}: {n:.1f} sim s [{elapsed}]")
        self._sim_s = 0.0
        self._phase = "start"
        self._coarse_t0: float | None = None
        self._last_refresh = -math.inf
        self._min_interval_s = min_interval_s
        self.text = "scan"

    def phase(self, name: str) -> None:
        """The supervisor entered phase ``name``."""
        self._phase = name
        self._show(f"scan [{name}]", force=True)

    def advance(self, sim_s: float) -> None:
        """The simulation reached ``sim_s`` seconds."""
        if sim_s - self._sim_s < 0.5:  # the monitor runs every step; the bar needs far fewer updates
            return
        if self._bar is not None:
            self._bar.update(sim_s - self._sim_s)
        self._sim_s = sim_s

    def coarse(self, done: int, total: int) -> None:
        """The coarse planner's callback: ``done`` of ``total`` batches scored."""
        now = time.perf_counter()
        if done == 0 or self._coarse_t0 is None:
            self._coarse_t0 = now
        text = coarse_progress_text(done, total, now - self._coarse_t0)
        self._show(f"scan [{text}]", force=done in (0, total))

    def _show(self, text: str, force: bool = False) -> None:
        self.text = text
        now = time.perf_counter()
        if self._bar is None or (not force and now - self._last_refresh < self._min_interval_s):
            return
        self._last_refresh = now
        self._bar.set_description_str(text)

    def close(self) -> None:
        """Removes the bar."""
        if self._bar is not None:
            self._bar.close()


def RunScan(scenario: Scenario, scorer, meshcat=None, X_WI_start: np.ndarray | None = None,
            progress: bool = True, max_sim_time_s: float = 1200.0, video_period_s: float | None = 0.1,
            realtime: bool = False, timer: CallbackTimer | None = None,
            on_demand_imaging: bool = True, signal_log_period_s: float | None = None) -> ScanResult:
    """Builds the acquisition diagram, runs it until the supervisor is done (or fails), measures.

    A run that ends in the supervisor's ``failed`` phase (safety stop, failed coarse plan) or does not
    finish within ``max_sim_time_s`` still returns, with ``report["status"] == "failed"`` and the reason
    in ``report["failure"]``.

    Args:
        progress: a tqdm bar with the phase and the coarse plan's time left (:class:`ScanProgress`).
        realtime: pace the simulation at real time (a live Meshcat view).
        timer: charge the systems' callbacks to this timer by part and by phase (``sonographer bench
            scan``); the runner's monitor is charged as "monitor".  None: untimed.
        on_demand_imaging: see :func:`MakeAcquisitionDiagram` (False: a live image at every tick).
        signal_log_period_s: sample the run's signals this often (``extra["signals"]``, for
            :func:`sonographer.analysis.signal_log.write_signal_log`); None: no signal log.

    Raises:
        SonographerError: bad inputs (see :func:`MakeAcquisitionDiagram`); a coarse plan that finds no
            valid virtual slice (``DataError``).
    """
    wall0 = time.perf_counter()
    bar = ScanProgress(enabled=progress)
    try:
        diagram, h = MakeAcquisitionDiagram(scenario, scorer, meshcat, X_WI_start, video_period_s,
                                            progress=bar.coarse if progress else False,
                                            on_demand_imaging=on_demand_imaging)
        if timer is not None:
            attach_timer(timed_systems(diagram, h), timer)
        build_s = time.perf_counter() - wall0
        simulator = Simulator(diagram)
        context = simulator.get_mutable_context()
        SetStationInitialConfiguration(h.station, h.station.GetMyMutableContextFromRoot(context), h.q0)
        phase_port = diagram.GetOutputPort("phase")
        phase_log: list[tuple[float, float, str]] = []
        recorder = None
        if signal_log_period_s:
            from sonographer.analysis.signal_log import SignalRecorder
            recorder = SignalRecorder(diagram, h.station, h.supervisor, signal_log_period_s)

        def monitor(root_context):
            t = root_context.get_time()
            phase = int(phase_port.Eval(root_context)[0])
            if not phase_log or phase_log[-1][2] != PHASES[phase]:
                phase_log.append((t, time.perf_counter() - wall0, PHASES[phase]))
                bar.phase(PHASES[phase])
                if timer is not None:
                    timer.phase = PHASES[phase]
            bar.advance(t)
            if recorder is not None:
                recorder(root_context)
            if phase in (DONE, FAILED):
                return EventStatus.ReachedTermination(None, PHASES[phase])
            return EventStatus.Succeeded()

        simulator.set_monitor(monitor if timer is None else lambda c: timer.call("monitor", monitor, c))
        if realtime:
            simulator.set_target_realtime_rate(1.0)
        simulator.Initialize()
        simulator.AdvanceTo(max_sim_time_s)
    finally:
        bar.close()
    wall = time.perf_counter() - wall0
    report, parts = scan_report(scenario, diagram, h, context, max_sim_time_s,
                                timings={"build_s": build_s, "total_wall_s": wall})
    return ScanResult(report=report, phase_log=phase_log, **parts,
                      extra={"diagram": diagram, "simulator": simulator, "handles": h,
                             "signals": recorder.signals() if recorder is not None else None})


def scan_report(scenario: Scenario, diagram, h: AcquisitionHandles, context, max_sim_time_s: float,
                timings: dict[str, float]) -> tuple[dict[str, Any], dict[str, Any]]:
    """The report of a finished (or stopped) run and the products it left in ``context``.

    Args:
        scenario: the scenario the diagram was built from (its placement and fine-search settings).
        diagram, h: from :func:`MakeAcquisitionDiagram`.
        context: the diagram's root context at the end of the run.
        max_sim_time_s: the run's limit (named in the failure of a run that did not finish).
        timings: ``build_s`` and ``total_wall_s``, wall seconds.

    Returns:
        ``(report, parts)``: parts holds ``volume``, ``coarse``, ``sweep``, ``video``, ``history`` and
        ``X_WI_final`` for :class:`ScanResult`.
    """
    sim_t = context.get_time()
    phase = int(diagram.GetOutputPort("phase").Eval(context)[0])
    volume, coarse, compound_s, plan_error = h.planner.result(context)
    summary = h.supervisor.summary(context)
    failure = None
    if phase != DONE:
        failure = plan_error or ("the station's safety stop latched (contact force above the limit)"
                                 if phase == FAILED else
                                 f"the scan did not finish within {max_sim_time_s:.0f} s of simulated time "
                                 f"(phase {PHASES[phase]})")
    X_WI_final = diagram.GetOutputPort("X_WI").Eval(context).GetAsMatrix4()
    errors = phantom_errors(h.phantom, h.X_WPh, X_WI_final).as_report() if phase == DONE else {
        "e_d_mm": None, "e_r_deg": None, "e_3d_mm": None}
    # The safety stop acts on the force magnitude, so report that (not only the component along z_I).
    forces = np.linalg.norm(h.loggers["wrench"].FindLog(context).data()[3:6], axis=0)
    kind_fine = h.supervisor.fine  # resolved for the phantom's kind by MakeAcquisitionDiagram
    sweep = h.recorder.sequence(context)
    video = h.video.sequence(context) if h.video is not None else None
    wall = timings["total_wall_s"]
    report: dict[str, Any] = {
        "status": "done" if phase == DONE else "failed", "failure": failure,
        "phantom": h.phantom.name, "anatomy": h.phantom.kind, "target_kind": h.phantom.target_kind,
        "phantom_pose": {"x_mm": scenario.phantom.x_mm, "y_mm": scenario.phantom.y_mm,
                         "yaw_deg": scenario.phantom.yaw_deg},
        **errors,
        "max_force_N": float(np.max(forces)) if len(forces) else 0.0,
        "safety_stopped": bool(diagram.GetOutputPort("safety_stopped").Eval(context)[0] > 0.5),
        "n_coarse_images": None, "coarse_plan_s": None,
        "fine_strategy": scenario.fine_search.strategy,
        "fine_moves": summary["fine_moves"],
        "fine_best_reward": summary["best_reward"],
        "fine_best_score": summary["best_score"],
        "fine_coarse_prior_weight": scenario.fine_search.coarse_prior_weight,
        "fine_turn_margin": kind_fine.turn_margin,
        "fine_coarse_prior_position": kind_fine.coarse_prior_position,
        "fine_candidate_tilt_sigmas": kind_fine.candidate_tilt_sigmas,
        "tilt_prior": h.tilt_prior.to_report() if h.tilt_prior is not None else None,
        "sweep_frames": len(sweep),
        "sweep_lines": int(len(h.path_W.lines)),
        "scan_region_mm": [[float(p[0]) * 1e3, float(p[1]) * 1e3]
                           for p in region_points_Ph(scenario, h.phantom.box_size_m)],
        "scan_region_source": region_source(scenario),
        "compounding_s": compound_s if volume is not None else None,
        "volume_shape_xyz": list(volume.shape_xyz) if volume is not None else None,
        "sim_time_s": sim_t,
        "build_s": timings["build_s"],
        "total_wall_s": wall,
        "realtime_factor": sim_t / wall if wall > 0 else None,
        "final_offset": offset_report(summary["final_offset"]),
        "chosen_candidate": summary["chosen_candidate"],
        "fine_corrections": summary["corrections"],
    }
    if coarse is not None:
        report.update(coarse_report(coarse, h, summary))
    parts = {"volume": volume, "coarse": coarse, "sweep": sweep, "video": video, "history": summary["history"],
             "X_WI_final": X_WI_final}
    return report, parts


def coarse_report(coarse, h: AcquisitionHandles, summary: dict[str, Any]) -> dict[str, Any]:
    """The coarse plan's report keys: images, timings, errors of the coarse pose and of every candidate."""
    timings = coarse.timings_s
    coarse_errors = phantom_errors(h.phantom, h.X_WPh, coarse.pose)
    out: dict[str, Any] = {
        "n_coarse_images": coarse.n_images,
        "coarse_plan_s": timings["total"],
        "coarse_slice_ms_per_image": 1e3 * timings["slice"] / max(1, coarse.n_images),
        "coarse_reward_ms_per_image": 1e3 * timings["score"] / max(1, coarse.n_images),
        "coarse_slice_shape": list(coarse.slice_shape) if coarse.slice_shape else None,
        "coarse_e_d_mm": coarse_errors.position_m * 1e3,
        "coarse_e_r_deg": math.degrees(coarse_errors.rotation_rad),
        "coarse_reward": coarse.reward, "coarse_smoothed_reward": coarse.smoothed_reward,
        "coarse_pose_vector": vector_report(coarse.vector)}
    candidates = []
    for k, (v, sm) in enumerate(zip(coarse.candidate_vectors, coarse.candidate_smoothed)):
        e = phantom_errors(h.phantom, h.X_WPh, coarse.grid.poses(coarse.candidate_index[k][None])[0]
                           if coarse.candidate_index is not None else coarse.pose)
        live = summary["candidates"][k]["live_reward"] if k < len(summary["candidates"]) else None
        penalty = float(h.tilt_prior.penalty(v[3])) if h.tilt_prior is not None else 0.0
        candidates.append({"pose_vector": vector_report(v), "smoothed_reward": float(sm), "live_reward": live,
                           "tilt_penalty": penalty, "e_d_mm": e.position_m * 1e3,
                           "e_r_deg": math.degrees(e.rotation_rad)})
    out["coarse_candidates"] = candidates
    return out


def vector_report(v: np.ndarray) -> dict[str, float]:
    """A pose vector (x, y, z m; rx, ry, rz rad) as report keys in mm and degrees."""
    return {"x_mm": v[0] * 1e3, "y_mm": v[1] * 1e3, "z_mm": v[2] * 1e3, "rx_deg": math.degrees(v[3]),
            "ry_deg": math.degrees(v[4]), "rz_deg": math.degrees(v[5])}


def offset_report(o: np.ndarray | None) -> dict[str, float] | None:
    """The fine search's final offset (dx, dy m; drz, drx rad) in mm and degrees, or None."""
    if o is None:
        return None
    return {"dx_mm": o[0] * 1e3, "dy_mm": o[1] * 1e3, "drz_deg": math.degrees(o[2]), "drx_deg": math.degrees(o[3])}


def phase_log_lines(phase_log: list[tuple[float, float, str]]) -> list[str]:
    """One text line per phase change: ``"sim 12.34 s  wall 56.7 s  sweep"``."""
    return [f"sim {t:8.2f} s  wall {w:8.1f} s  {name}" for t, w, name in phase_log]
