"""The autonomous acquisition loop as one Diagram: station + B-mode synthesizer + sweep recorder +
compounding and coarse planner + live reward + fine-search supervisor.

.. code-block:: yaml

    name: Acquisition
    subsystems: station (AcquisitionStation with imaging), sweep_recorder (SweepRecorder),
      video_recorder (SweepRecorder, optional), coarse_planner (CoarsePlannerSystem),
      reward (RewardSystem), supervisor (FineSearchSupervisor), visualizer (optional)
    output_ports:
    - X_WI              # measured probe pose
    - contact_force     # (1,) N
    - safety_stopped    # (1,) 0/1, the station's latched 25 N stop
    - phase             # (1,) index into systems.fine_search_supervisor.PHASES
    - search_status     # (3,) [moves, best reward, done]
    - reward            # (1,) live reward
    - bmode_image       # abstract uint8 image

:func:`MakeAcquisitionDiagram` builds it; :func:`RunScan` builds, runs it to the end and measures the
result against the phantom's ground truth (:mod:`sonographer.planning.metrics`).
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, EventStatus
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput

from sonographer.errors import SonographerError
from sonographer.imaging.presets import default_preset_name
from sonographer.geometry import PROBE_WIDTH_M, ImageGeometry, probe_pose_from_vector
from sonographer.planning.coarse import check_image_shape, model_input_size, slice_geometry
from sonographer.planning.metrics import phantom_errors
from sonographer.planning.scan_path import (ScanPath, check_region_on_surface, check_region_reachable,
                                            plan_scan_path)
from sonographer.planning.tilt_prior import loop_tilt_prior
from sonographer.scenario import Scenario
from sonographer.systems.coarse_planner import CoarsePlannerSystem
from sonographer.systems.reward_system import RewardSystem
from sonographer.systems.fine_search_supervisor import DONE, FAILED, PHASES, FineSearchSupervisor, make_sweep_plan
from sonographer.systems.sweep_recorder import SweepRecorder

from .station import MakeAcquisitionStation, SetStationInitialConfiguration, SolveProbeIK


def region_points_Ph(scenario: Scenario, box_size_m: np.ndarray) -> np.ndarray:
    """(3, 3) scan region points in Ph, metres: ``scan.region_mm`` or the top face less ``margin_mm``."""
    scan = scenario.scan
    if scan.region_mm:
        pts = np.array([[p[0] * 1e-3, p[1] * 1e-3, 0.0] for p in scan.region_mm])
    else:
        hx, hy = np.asarray(box_size_m[:2]) / 2 - scan.margin_mm * 1e-3
        if hx <= 0 or hy <= 0:
            raise SonographerError(f"scan.margin_mm = {scan.margin_mm} leaves no region on the phantom")
        pts = np.array([[hx, -hy, 0.0], [-hx, -hy, 0.0], [-hx, hy, 0.0]])
    check_region_on_surface(pts, box_size_m)
    return pts


def plan_sweep_path(scenario: Scenario, phantom, X_WPh: np.ndarray) -> ScanPath:
    """The eq. 13 path over the scenario's region, in W (points on the phantom surface)."""
    pts_Ph = region_points_Ph(scenario, phantom.box_size_m)
    pts_W = (X_WPh[:3, :3] @ pts_Ph.T).T + X_WPh[:3, 3]
    check_region_reachable(pts_W)
    return plan_scan_path(pts_W[0], pts_W[1], pts_W[2], PROBE_WIDTH_M, scenario.scan.overlap_mm * 1e-3)


def default_start_pose(X_WPh: np.ndarray, offset_m: tuple[float, float] = (0.0, 0.0), yaw_rad: float = 0.0,
                       height_m: float = 0.08) -> np.ndarray:
    """A probe pose ``height_m`` above the phantom's centre (plus an offset in W), pointing down."""
    p = X_WPh[:3, 3]
    return probe_pose_from_vector(p[0] + offset_m[0], p[1] + offset_m[1], p[2] + height_m, rz=yaw_rad)


@dataclass
class AcquisitionHandles:
    """Parts of a built acquisition diagram (for running, tests and tools)."""

    station: Any
    station_handles: Any
    recorder: SweepRecorder
    planner: CoarsePlannerSystem
    supervisor: FineSearchSupervisor
    video: SweepRecorder | None
    phantom: Any
    X_WPh: np.ndarray
    path_W: ScanPath
    sweep_plan: Any
    X_WI_start: np.ndarray
    q0: np.ndarray
    live_geometry: ImageGeometry
    loggers: dict[str, Any] = field(default_factory=dict)
    visualizer: Any = None
    tilt_prior: Any = None


def MakeAcquisitionDiagram(scenario: Scenario, scorer, meshcat=None, X_WI_start: np.ndarray | None = None,
                           video_period_s: float | None = 0.1, progress: bool = False):
    """Builds the acquisition Diagram.

    Args:
        scenario: the station and the ``scan``, ``planner``, ``fine_search`` sections; imaging is
            switched on whatever ``imaging.enabled`` says.
        scorer: a ``RewardScorer``; its image size must equal
            ``imaging.rows x imaging.cols``.
        meshcat: draw the station, the sweep path, candidate poses, chosen plane and live image.
        X_WI_start: the probe's start pose (default: 80 mm above the phantom centre).
        video_period_s: record every live image at this period for the B-mode video (None: no video).
        progress: tqdm bar of the coarse planner.

    Returns:
        ``(diagram, AcquisitionHandles)``.

    Raises:
        SonographerError: bad region, unreachable start or path, model for another image size.
    """
    from sonographer.imaging.phantoms import get_phantom
    from sonographer.imaging.presets import get_preset
    from sonographer.tracked.compounding import CompoundingConfig

    scenario = dataclasses.replace(scenario, imaging=dataclasses.replace(scenario.imaging, enabled=True))
    im = scenario.imaging
    check_image_shape(scorer.image_shape, im.rows, im.cols, source="the live images (imaging.rows/cols)")
    phantom = get_phantom(scenario.phantom.name)
    scenario = dataclasses.replace(scenario, fine_search=scenario.fine_search.for_kind(phantom.kind))
    preset = get_preset(im.preset)
    live_geometry = ImageGeometry(depth_m=preset.depth_m, rows=im.rows, cols=im.cols)

    builder = DiagramBuilder()
    station, st = MakeAcquisitionStation(scenario, meshcat, return_handles=True)
    builder.AddNamedSystem("station", station)
    X_WPh = st.X_WPh
    path_W = plan_sweep_path(scenario, phantom, X_WPh)
    if X_WI_start is None:
        X_WI_start = default_start_pose(X_WPh)
    scan = scenario.scan
    force = scan.contact_force_n
    contact_speed = scenario.controller.approach_speed_mm_s * 1e-3
    sweep_plan = make_sweep_plan(path_W, X_WI_start, force, scan.speed_mm_s * 1e-3, scan.hover_mm * 1e-3,
                                 contact_speed_m_s=contact_speed)
    # Reachability: the start, and every corner of the sweep (the fine search stays within 10 mm/deg).
    q0 = SolveProbeIK(st.control_plant, X_WI_start, what="start pose")
    q_prev = q0
    for k, X in enumerate(sweep_plan.X_WI[1:], start=1):
        q_prev = SolveProbeIK(st.control_plant, X, q_seed=q_prev, what=f"sweep waypoint {k}")

    recorder = builder.AddNamedSystem("sweep_recorder", SweepRecorder(
        (live_geometry.dx, live_geometry.dz), period_s=im.period_s, min_force_N=0.5 * force))
    compounding = CompoundingConfig(spacing_m=(scan.spacing_mm * 1e-3,) * 3, interpolation=scan.interpolation,
                                    compounding=scan.compounding)
    tilt_prior = loop_tilt_prior(getattr(getattr(scorer, "checkpoint", None), "tilt_prior", None),
                                 scenario.planner.tilt_prior_weight, math.radians(scenario.planner.rx_step_deg))
    planner = builder.AddNamedSystem("coarse_planner", CoarsePlannerSystem(
        scorer.score, slice_geometry(scorer.image_shape, preset.depth_m), scenario.planner, compounding,
        progress=progress, input_size=model_input_size(scorer), tilt_prior=tilt_prior))
    reward = builder.AddNamedSystem("reward", RewardSystem(scorer))
    supervisor = builder.AddNamedSystem("supervisor", FineSearchSupervisor(
        sweep_plan, scenario.fine_search, force, scan.hover_mm * 1e-3, contact_speed_m_s=contact_speed,
        n_candidates=scenario.planner.candidates, tilt_prior=tilt_prior))

    c = builder.Connect
    c(station.GetOutputPort("bmode_image"), recorder.GetInputPort("bmode_image"))
    c(station.GetOutputPort("X_WImage"), recorder.GetInputPort("X_WImage"))
    c(station.GetOutputPort("X_WI"), recorder.GetInputPort("X_WI"))
    c(station.GetOutputPort("contact_force"), recorder.GetInputPort("contact_force"))
    c(supervisor.GetOutputPort("record"), recorder.GetInputPort("record"))
    c(recorder.GetOutputPort("sequence"), planner.GetInputPort("sequence"))
    c(supervisor.GetOutputPort("plan_request"), planner.GetInputPort("plan_request"))
    c(station.GetOutputPort("bmode_image"), reward.GetInputPort("bmode_image"))
    c(station.GetOutputPort("X_WI"), supervisor.GetInputPort("X_WI"))
    c(station.GetOutputPort("contact_force"), supervisor.GetInputPort("contact_force"))
    c(reward.GetOutputPort("reward"), supervisor.GetInputPort("reward"))
    c(planner.GetOutputPort("coarse_ready"), supervisor.GetInputPort("coarse_ready"))
    c(planner.GetOutputPort("coarse_vector"), supervisor.GetInputPort("coarse_vector"))
    c(planner.GetOutputPort("coarse_candidates"), supervisor.GetInputPort("coarse_candidates"))
    c(planner.GetOutputPort("coarse_result"), supervisor.GetInputPort("coarse_result"))
    c(station.GetOutputPort("safety_stopped"), supervisor.GetInputPort("safety_stopped"))
    c(supervisor.GetOutputPort("X_WI_desired"), station.GetInputPort("X_WI_desired"))
    c(supervisor.GetOutputPort("contact_force_desired"), station.GetInputPort("contact_force_desired"))

    video = None
    if video_period_s:
        video = builder.AddNamedSystem("video_recorder", SweepRecorder(
            (live_geometry.dx, live_geometry.dz), period_s=video_period_s, min_force_N=-1.0))
        always = builder.AddNamedSystem("video_on", ConstantVectorSource([1.0]))
        c(always.get_output_port(), video.GetInputPort("record"))
        for name in ("bmode_image", "X_WImage", "X_WI", "contact_force"):
            c(station.GetOutputPort(name), video.GetInputPort(name))

    dt = scenario.plant.time_step
    loggers = {"contact_force": LogVectorOutput(station.GetOutputPort("contact_force"), builder, dt),
               "wrench": LogVectorOutput(station.GetOutputPort("wrench_measured"), builder, dt),
               "phase": LogVectorOutput(supervisor.GetOutputPort("phase"), builder, 0.01)}
    visualizer = None
    if meshcat is not None:
        from sonographer.systems.acquisition_visualizer import AcquisitionVisualizer
        visualizer = builder.AddNamedSystem("visualizer", AcquisitionVisualizer(
            meshcat, path_W, live_geometry, publish_period_s=scenario.visualization.publish_period_s))
        c(planner.GetOutputPort("coarse_ready"), visualizer.GetInputPort("coarse_ready"))
        c(planner.GetOutputPort("coarse_result"), visualizer.GetInputPort("coarse_result"))

    builder.ExportOutput(station.GetOutputPort("X_WI"), "X_WI")
    builder.ExportOutput(station.GetOutputPort("contact_force"), "contact_force")
    builder.ExportOutput(station.GetOutputPort("safety_stopped"), "safety_stopped")
    builder.ExportOutput(supervisor.GetOutputPort("phase"), "phase")
    builder.ExportOutput(supervisor.GetOutputPort("search_status"), "search_status")
    builder.ExportOutput(reward.GetOutputPort("reward"), "reward")
    builder.ExportOutput(station.GetOutputPort("bmode_image"), "bmode_image")
    diagram = builder.Build()
    diagram.set_name("Acquisition")
    handles = AcquisitionHandles(station=station, station_handles=st, recorder=recorder, planner=planner,
                                 supervisor=supervisor, video=video, phantom=phantom, X_WPh=X_WPh, path_W=path_W,
                                 sweep_plan=sweep_plan, X_WI_start=X_WI_start, q0=q0, live_geometry=live_geometry,
                                 loggers=loggers, visualizer=visualizer, tilt_prior=tilt_prior)
    return diagram, handles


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
    """

    report: dict[str, Any]
    volume: Any
    coarse: Any
    sweep: Any
    video: Any
    history: list[dict]
    X_WI_final: np.ndarray
    extra: dict[str, Any] = field(default_factory=dict)


def RunScan(scenario: Scenario, scorer, meshcat=None, X_WI_start: np.ndarray | None = None,
            progress: bool = True, max_sim_time_s: float = 1200.0, video_period_s: float | None = 0.1,
            realtime: bool = False) -> ScanResult:
    """Builds the acquisition diagram, runs it until the supervisor is done (or fails), measures.

    A run that ends in the supervisor's ``failed`` phase (safety stop, failed coarse plan) or does not
    finish within ``max_sim_time_s`` still returns, with ``report["status"] == "failed"`` and the reason
    in ``report["failure"]``.

    Raises:
        SonographerError: bad inputs (see :func:`MakeAcquisitionDiagram`); a coarse plan that finds no
            valid virtual slice (``DataError``).
    """
    wall0 = time.perf_counter()
    diagram, h = MakeAcquisitionDiagram(scenario, scorer, meshcat, X_WI_start, video_period_s,
                                        progress=False)
    build_s = time.perf_counter() - wall0
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    SetStationInitialConfiguration(h.station, h.station.GetMyMutableContextFromRoot(context), h.q0)
    phase_port = diagram.GetOutputPort("phase")
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=None, desc="scan", unit=" sim s", leave=False, mininterval=1.0,
                   bar_format="{desc}: {n:.1f} sim s [{elapsed}]")
    marks = {"last": 0.0, "phase": -1}

    def monitor(root_context):
        t = root_context.get_time()
        phase = int(phase_port.Eval(root_context)[0])
        if phase != marks["phase"]:
            marks["phase"] = phase
            if bar is not None:
                bar.set_description_str(f"scan [{PHASES[phase]}]")
        if bar is not None and t - marks["last"] >= 0.5:
            bar.update(t - marks["last"])
            marks["last"] = t
        if phase in (DONE, FAILED):
            return EventStatus.ReachedTermination(None, PHASES[phase])
        return EventStatus.Succeeded()

    simulator.set_monitor(monitor)
    if realtime:
        simulator.set_target_realtime_rate(1.0)
    try:
        simulator.Initialize()
        simulator.AdvanceTo(max_sim_time_s)
    finally:
        if bar is not None:
            bar.close()
    wall = time.perf_counter() - wall0
    sim_t = context.get_time()
    phase = int(phase_port.Eval(context)[0])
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
        "compounding_s": compound_s if volume is not None else None,
        "volume_shape_xyz": list(volume.shape_xyz) if volume is not None else None,
        "sim_time_s": sim_t,
        "build_s": build_s,
        "total_wall_s": wall,
        "realtime_factor": sim_t / wall if wall > 0 else None,
        "final_offset": _offset_report(summary["final_offset"]),
        "chosen_candidate": summary["chosen_candidate"],
        "fine_corrections": summary["corrections"],
    }
    if coarse is not None:
        timings = coarse.timings_s
        coarse_errors = phantom_errors(h.phantom, h.X_WPh, coarse.pose)
        report.update({
            "n_coarse_images": coarse.n_images,
            "coarse_plan_s": timings["total"],
            "coarse_slice_ms_per_image": 1e3 * timings["slice"] / max(1, coarse.n_images),
            "coarse_reward_ms_per_image": 1e3 * timings["score"] / max(1, coarse.n_images),
            "coarse_slice_shape": list(coarse.slice_shape) if coarse.slice_shape else None,
            "coarse_e_d_mm": coarse_errors.position_m * 1e3,
            "coarse_e_r_deg": math.degrees(coarse_errors.rotation_rad),
            "coarse_reward": coarse.reward, "coarse_smoothed_reward": coarse.smoothed_reward,
            "coarse_pose_vector": _vector_report(coarse.vector)})
        candidates = []
        for k, (v, sm) in enumerate(zip(coarse.candidate_vectors, coarse.candidate_smoothed)):
            e = phantom_errors(h.phantom, h.X_WPh, coarse.grid.poses(coarse.candidate_index[k][None])[0]
                               if coarse.candidate_index is not None else coarse.pose)
            live = summary["candidates"][k]["live_reward"] if k < len(summary["candidates"]) else None
            penalty = float(h.tilt_prior.penalty(v[3])) if h.tilt_prior is not None else 0.0
            candidates.append({"pose_vector": _vector_report(v), "smoothed_reward": float(sm), "live_reward": live,
                               "tilt_penalty": penalty, "e_d_mm": e.position_m * 1e3, "e_r_deg": math.degrees(e.rotation_rad)})
        report["coarse_candidates"] = candidates
    return ScanResult(report=report, volume=volume, coarse=coarse, sweep=sweep, video=video,
                      history=summary["history"], X_WI_final=X_WI_final,
                      extra={"diagram": diagram, "simulator": simulator, "handles": h})


def _vector_report(v: np.ndarray) -> dict[str, float]:
    return {"x_mm": v[0] * 1e3, "y_mm": v[1] * 1e3, "z_mm": v[2] * 1e3, "rx_deg": math.degrees(v[3]),
            "ry_deg": math.degrees(v[4]), "rz_deg": math.degrees(v[5])}


def _offset_report(o: np.ndarray | None) -> dict[str, float] | None:
    if o is None:
        return None
    return {"dx_mm": o[0] * 1e3, "dy_mm": o[1] * 1e3, "drz_deg": math.degrees(o[2]), "drx_deg": math.degrees(o[3])}


def explicit_imaging_size(scenario_path) -> bool:
    """True when the scenario file itself sets ``imaging.rows`` or ``imaging.cols``."""
    import yaml

    try:
        raw = yaml.safe_load(Path(scenario_path).read_text()) or {}
    except (OSError, yaml.YAMLError):
        return False
    imaging = raw.get("imaging") if isinstance(raw, dict) else None
    return isinstance(imaging, dict) and ("rows" in imaging or "cols" in imaging)


def match_live_image_size(scenario, scorer, scenario_path) -> None:
    """Sets the live image size to the reward model's, unless the scenario file sets it (then a mismatch
    is the user's to fix and the acquisition diagram refuses it with a clear error)."""
    if not explicit_imaging_size(scenario_path):
        scenario.imaging.rows, scenario.imaging.cols = (int(v) for v in scorer.image_shape)



@dataclass(frozen=True)
class ScanTrialSettings:
    """What every trial of ``sonographer experiment`` shares (picklable, for worker processes).

    Attributes:
        scenario: scenario name or path (its phantom placement gives the rotation point).
        models: anatomy -> checkpoint path ("" = the shipped model of that anatomy).
        strategy: fine-search strategy, or "" for the scenario's.
        max_sim_time_s: a trial that has not finished by then fails.
    """

    scenario: str = "default"
    models: tuple[tuple[str, str], ...] = ()
    strategy: str = ""
    max_sim_time_s: float = 900.0


_SCORERS: dict[str, Any] = {}


def _trial_scorer(kind: str, settings: ScanTrialSettings):
    from sonographer.models.scoring import RewardScorer, default_checkpoint

    path = dict(settings.models).get(kind) or str(default_checkpoint(kind))
    if path not in _SCORERS:  # one load per worker process
        _SCORERS[path] = RewardScorer.from_checkpoint(path)
    return _SCORERS[path]


def scan_trial(settings: ScanTrialSettings, spec) -> dict[str, Any]:
    """One experiment trial: the scenario with ``spec``'s phantom, rotation, seed and start pose.

    The phantom is rotated by ``spec.phantom_yaw_deg`` about its placement point; organs use the
    "exvivo" imaging preset and vessels "vascular"; the live image size follows the reward model unless
    the scenario file sets ``imaging.rows/cols``.
    Returns the trial's ``e_d_mm``, ``e_r_deg``, ``max_force_N``, ``fine_moves``, ``n_coarse_images``,
    ``coarse_plan_s`` and its status.
    """
    from sonographer.imaging.phantoms import get_phantom
    from sonographer.scenario import load_scenario

    from .station import phantom_pose_in_world

    from sonographer.scenario import resolve_scenario_path

    scenario = load_scenario(settings.scenario)
    phantom = get_phantom(spec.anatomy)
    scorer = _trial_scorer(phantom.kind, settings)
    rows, cols = scorer.image_shape
    if explicit_imaging_size(resolve_scenario_path(settings.scenario)):
        rows, cols = scenario.imaging.rows, scenario.imaging.cols  # a mismatch is then refused clearly
    scenario = dataclasses.replace(
        scenario, random_seed=spec.seed,
        phantom=dataclasses.replace(scenario.phantom, name=spec.anatomy, yaw_deg=spec.phantom_yaw_deg),
        imaging=dataclasses.replace(scenario.imaging, seed=spec.seed % (2 ** 31), rows=rows, cols=cols,
                                    preset=default_preset_name(phantom.kind)))
    if settings.strategy:
        scenario = dataclasses.replace(scenario, fine_search=dataclasses.replace(scenario.fine_search,
                                                                                 strategy=settings.strategy))
    X_WPh = phantom_pose_in_world(scenario)
    X_start = default_start_pose(X_WPh, spec.start_offset_m, spec.start_yaw_rad)
    result = RunScan(scenario, scorer, X_WI_start=X_start, progress=False, video_period_s=None,
                     max_sim_time_s=settings.max_sim_time_s)
    r = result.report
    keys = ("status", "failure", "e_d_mm", "e_r_deg", "e_3d_mm", "coarse_e_d_mm", "coarse_e_r_deg", "max_force_N",
            "fine_moves", "n_coarse_images", "coarse_plan_s", "sim_time_s", "total_wall_s", "chosen_candidate",
            "coarse_candidates", "fine_corrections")
    out = {k: r.get(k) for k in keys}
    if r["status"] != "done":
        out["error"] = f"scan failed: {r['failure']}"
    return out
