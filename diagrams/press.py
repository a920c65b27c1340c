"""The press scenario: station + probe command source + loggers, run and measured.

:func:`RunPress` builds the station from a scenario, starts the arm (by IK) with the probe hovering
above the phantom, plays :func:`~sonographer.planning.trajectories.make_press_plan` and returns a
:class:`PressResult` with the logs and the report (:func:`press_metrics`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, EventStatus
from pydrake.systems.primitives import LogVectorOutput

from sonographer.errors import SonographerError
from sonographer.geometry import probe_pose_from_vector
from sonographer.scenario import Scenario
from sonographer.systems.hybrid_controller import MONITOR_NAMES
from sonographer.planning.trajectories import ProbeCommandPlan, make_press_plan
from sonographer.systems.probe_command import ProbeCommandSource

from .station import MakeAcquisitionStation, SetStationInitialConfiguration, SolveProbeIK, phantom_pose_in_world


@dataclass
class PressOptions:
    """What to press (CLI flags of ``sonographer press``).

    Attributes:
        force_N: desired contact force, N (0 with ``depth_mm > 0``: pose-mode press to a depth).
        duration_s: press time before the slide / retract, s.
        slide_mm: slide length along the phantom's x axis, mm (0: no slide); the press starts at
            ``-slide_mm / 2`` and ends at ``+slide_mm / 2`` about the phantom centre.
        slide_speed_mm_s: slide speed, mm/s.
        depth_mm: pose-mode target depth below the surface, mm (the fault test uses 30).
        probe_yaw_deg: the probe's long axis relative to the phantom's x axis, degrees.
        hover_mm: start height of the probe face above the surface, mm.
        x_mm, y_mm: press point in the phantom frame Ph, mm.
    """

    force_N: float = 5.0
    duration_s: float = 3.0
    slide_mm: float = 0.0
    slide_speed_mm_s: float = 10.0
    depth_mm: float = 0.0
    probe_yaw_deg: float = 0.0
    hover_mm: float = 30.0
    x_mm: float = 0.0
    y_mm: float = 0.0


def validate_press_options(o: PressOptions, phantom_box_m: np.ndarray, max_speed_mm_s: float = 50.0) -> None:
    """Raises SonographerError naming the bad option.

    ``max_speed_mm_s``: the controller's Cartesian speed limit (``controller.max_speed_mm_s``), the
    fastest allowed slide.  A force above the contact-force limit is accepted: the controller clamps the
    setpoint to 1 N above the limit and the latch trips (docs/station.md, "Safety envelope")."""
    checks = [("force", o.force_N, o.force_N >= 0, "must be >= 0 N"),
              ("duration", o.duration_s, 0 < o.duration_s <= 600, "must be in (0, 600] s"),
              ("slide-mm", o.slide_mm, o.slide_mm >= 0, "must be >= 0 mm"),
              ("slide-speed", o.slide_speed_mm_s, 0 < o.slide_speed_mm_s <= max_speed_mm_s,
               f"must be in (0, {max_speed_mm_s:g}] mm/s (controller.max_speed_mm_s)"),
              ("depth-mm", o.depth_mm, 0 <= o.depth_mm <= 50, "must be in [0, 50] mm"),
              ("hover-mm", o.hover_mm, 5 <= o.hover_mm <= 300, "must be in [5, 300] mm"),
              ("probe-yaw-deg", o.probe_yaw_deg, True, "must be finite"),
              ("x-mm", o.x_mm, True, "must be finite"),
              ("y-mm", o.y_mm, True, "must be finite")]
    for name, value, ok, why in checks:
        if not (np.isfinite(value) and ok):
            raise SonographerError(f"--{name} {value:g} {why}")
    if o.force_N == 0 and o.depth_mm == 0:
        raise SonographerError("--force 0 needs --depth-mm > 0 (a pose-mode press); give a positive force")
    if o.force_N > 0 and o.depth_mm > 0:
        raise SonographerError("--depth-mm is a pose-mode press: use it with --force 0")
    half = 0.5 * np.asarray(phantom_box_m) * 1e3
    reach_x = abs(o.x_mm) + 0.5 * o.slide_mm
    if reach_x > half[0] or abs(o.y_mm) > half[1]:
        raise SonographerError(f"press point x={o.x_mm:g} mm, y={o.y_mm:g} mm with --slide-mm {o.slide_mm:g} leaves "
                               f"the phantom top ({2 * half[0]:.0f} x {2 * half[1]:.0f} mm)")


@dataclass
class PressResult:
    """Logs and report of one press run.

    Attributes:
        report: the JSON report (see :func:`press_metrics`).
        t: (N,) sample times, s; force: (N,) contact force along z_I, N; force_norm: (N,) |F|, N;
        p_WI: (N, 3) probe position, m; R_WI: (N, 3, 3); p_des: (N, 3); R_des: (N, 3, 3);
        f_des: (N,) desired force; stopped: (N,) 0/1; phase: (N,) phase index; q: (N, 7).
        plan: the command plan played.
        v: (N, 7) joint velocities, rad/s; wrench: (N, 6) true contact wrench [torque N m; force N]
        about Io in W; wrench_sensed: (N, 6) the wrench the controller sensed; force_sensed: (N,) sensed
        force along z_I, N; status: (N, 5) ``controller_status``; monitor: (N, 6) ``safety_monitor``.
    """

    report: dict
    t: np.ndarray
    force: np.ndarray
    force_norm: np.ndarray
    p_WI: np.ndarray
    R_WI: np.ndarray
    p_des: np.ndarray
    R_des: np.ndarray
    f_des: np.ndarray
    stopped: np.ndarray
    phase: np.ndarray
    q: np.ndarray
    plan: ProbeCommandPlan
    v: np.ndarray | None = None
    wrench: np.ndarray | None = None
    wrench_sensed: np.ndarray | None = None
    force_sensed: np.ndarray | None = None
    status: np.ndarray | None = None
    monitor: np.ndarray | None = None
    extra: dict = field(default_factory=dict)


def probe_poses_from_states(control_plant, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Probe positions (N, 3) and rotations (N, 3, 3) in W for joint angles ``q`` (N, 7)."""
    context = control_plant.CreateDefaultContext()
    frame_I = control_plant.GetFrameByName("probe_imaging")
    world = control_plant.world_frame()
    p = np.empty((len(q), 3))
    R = np.empty((len(q), 3, 3))
    for k, qk in enumerate(q):
        control_plant.SetPositions(context, qk)
        X = control_plant.CalcRelativeTransform(context, world, frame_I)
        p[k] = X.translation()
        R[k] = X.rotation().matrix()
    return p, R


def RunPress(scenario: Scenario, options: PressOptions, meshcat=None, *, progress: bool = False,
             log_period_s: float | None = None, stop_after_trip_s: float = 1.0,
             realtime: bool = False) -> PressResult:
    """Builds and runs the press scenario; returns logs and the report.

    The run ends ``stop_after_trip_s`` after a safety stop latches (the arm holds still from then on).
    ``realtime`` paces the simulation at real-time speed (for a live Meshcat view); ``meshcat``
    recording (for an HTML replay) is the caller's: ``meshcat.StartRecording()`` before, then
    ``StopRecording``/``PublishRecording``/``StaticHtml`` after.

    Raises:
        SonographerError: bad options or an unreachable start / press / slide pose.
    """
    from sonographer.imaging.phantoms import get_phantom

    phantom = get_phantom(scenario.phantom.name)
    validate_press_options(options, phantom.box_size_m, scenario.controller.max_speed_mm_s)
    X_WPh = phantom_pose_in_world(scenario)
    x0 = (options.x_mm - 0.5 * options.slide_mm) * 1e-3
    X_PhI = probe_pose_from_vector(x0, options.y_mm * 1e-3, 0.0, rz=np.radians(options.probe_yaw_deg))
    X_WI_surface = X_WPh @ X_PhI
    plan = make_press_plan(X_WI_surface, options.force_N, options.duration_s, hover_m=options.hover_mm * 1e-3,
                           slide_m=options.slide_mm * 1e-3, slide_speed_m_s=options.slide_speed_mm_s * 1e-3,
                           slide_direction_W=X_WPh[:3, 0], depth_m=options.depth_mm * 1e-3,
                           contact_speed_m_s=scenario.controller.approach_speed_mm_s * 1e-3)
    result = RunPlan(scenario, plan, meshcat, progress=progress, log_period_s=log_period_s,
                     stop_after_trip_s=stop_after_trip_s, realtime=realtime)
    extra = result.extra
    result.report = press_metrics(result, options, scenario, sim_time_s=extra["sim_time_s"],
                                  wall_time_s=extra["wall_time_s"])
    result.report["safety_monitor_periods"] = extra["safety_monitor_periods"]
    # CPU time of this process: on a shared, loaded machine a fairer speed figure than wall time
    cpu = extra["cpu_time_s"]
    result.report["cpu_time_s"] = cpu
    result.report["cpu_real_time_factor"] = extra["sim_time_s"] / cpu if cpu > 0 else None
    return result


def RunPlan(scenario: Scenario, plan: ProbeCommandPlan, meshcat=None, *, progress: bool = False,
            log_period_s: float | None = None, stop_after_trip_s: float = 1.0, realtime: bool = False,
            end_time_s: float | None = None) -> PressResult:
    """Plays any probe command ``plan`` on the station from its first pose (the arm placed there by IK)
    and returns the logs (``report`` empty; ``extra`` holds ``sim_time_s``, ``wall_time_s``,
    ``cpu_time_s``, ``safety_monitor_periods`` and the diagram, simulator and station).

    The run lasts until ``end_time_s`` (default: the plan's end + 0.3 s) or ``stop_after_trip_s`` after
    a safety stop latches.  Every distinct pose of the plan is checked for reachability first.

    Raises:
        SonographerError: an unreachable pose of the plan.
    """
    builder = DiagramBuilder()
    station, handles = MakeAcquisitionStation(scenario, meshcat, return_handles=True)
    builder.AddNamedSystem("station", station)
    # reachability of the start and of every distinct pose of the plan (a plan with many knots, e.g. a
    # force excitation, repeats its poses)
    q0 = SolveProbeIK(handles.control_plant, plan.X_WI[0], what="start (hover) pose")
    q_prev = q0
    for k in range(1, len(plan.times_s)):
        if np.array_equal(plan.X_WI[k], plan.X_WI[k - 1]):
            continue
        q_prev = SolveProbeIK(handles.control_plant, plan.X_WI[k], q_seed=q_prev, what=f"{plan.phases[k - 1]} pose")

    source = builder.AddNamedSystem("probe_command", ProbeCommandSource(plan))
    builder.Connect(source.GetOutputPort("X_WI_desired"), station.GetInputPort("X_WI_desired"))
    builder.Connect(source.GetOutputPort("contact_force_desired"), station.GetInputPort("contact_force_desired"))
    dt = scenario.plant.time_step
    period = log_period_s or dt
    log_force = LogVectorOutput(station.GetOutputPort("contact_force"), builder, period)
    log_wrench = LogVectorOutput(station.GetOutputPort("wrench_measured"), builder, period)
    log_stop = LogVectorOutput(station.GetOutputPort("safety_stopped"), builder, period)
    log_state = LogVectorOutput(station.GetOutputPort("iiwa_state"), builder, period)
    log_fdes = LogVectorOutput(source.GetOutputPort("contact_force_desired"), builder, period)
    log_phase = LogVectorOutput(source.GetOutputPort("phase"), builder, period)
    log_sensed = LogVectorOutput(station.GetOutputPort("wrench_sensed"), builder, period)
    log_force_sensed = LogVectorOutput(station.GetOutputPort("contact_force_sensed"), builder, period)
    log_status = LogVectorOutput(station.GetOutputPort("controller_status"), builder, period)
    log_monitor = LogVectorOutput(station.GetOutputPort("safety_monitor"), builder, period)
    diagram = builder.Build()

    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    SetStationInitialConfiguration(station, station.GetMyMutableContextFromRoot(context), q0)
    end = plan.end_time_s + 0.3 if end_time_s is None else float(end_time_s)
    station_context = station.GetMyContextFromRoot(context)
    stop_port = station.GetOutputPort("safety_stopped")
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=end, desc="press", leave=False,
                   bar_format="{desc}: {percentage:3.0f}%|{bar}| {n:.1f}/{total:.1f} sim s [{elapsed}<{remaining}]")
    watch = {"last": 0.0, "trip": None}

    def monitor(root_context):
        t = root_context.get_time()
        if bar is not None and t - watch["last"] >= 0.1:
            bar.update(min(t, end) - bar.n)
            watch["last"] = t
        if watch["trip"] is None:
            if stop_port.Eval(station_context)[0] > 0.5:
                watch["trip"] = t
        elif t >= watch["trip"] + stop_after_trip_s:
            return EventStatus.ReachedTermination(None, "safety stop latched")
        return EventStatus.Succeeded()

    simulator.set_monitor(monitor)
    if realtime:
        simulator.set_target_realtime_rate(1.0)
    wall0, cpu0 = time.perf_counter(), time.process_time()
    simulator.Initialize()
    simulator.AdvanceTo(end)
    wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
    end = context.get_time()
    if bar is not None:
        bar.close()

    def data(log):
        return log.FindLog(context).data()

    t = log_force.FindLog(context).sample_times()
    state = data(log_state)
    p_WI, R_WI = probe_poses_from_states(handles.control_plant, state[:7].T)
    X_des = np.array([plan.pose(ti) for ti in t])
    wrench = data(log_wrench)
    result = PressResult(report={}, t=t, force=data(log_force)[0], force_norm=np.linalg.norm(wrench[3:], axis=0),
                         p_WI=p_WI, R_WI=R_WI, p_des=X_des[:, :3, 3], R_des=X_des[:, :3, :3],
                         f_des=data(log_fdes)[0], stopped=data(log_stop)[0], phase=data(log_phase)[0],
                         q=state[:7].T, plan=plan, v=state[7:].T, wrench=wrench.T,
                         wrench_sensed=data(log_sensed).T, force_sensed=data(log_force_sensed)[0],
                         status=data(log_status).T, monitor=data(log_monitor).T)
    monitor_counts = station.GetOutputPort("safety_monitor").Eval(station.GetMyContextFromRoot(context))
    result.extra.update({
        "sim_time_s": end, "wall_time_s": wall, "cpu_time_s": cpu,
        "safety_monitor_periods": {name: int(count) for name, count in zip(MONITOR_NAMES, monitor_counts)},
        "diagram": diagram, "simulator": simulator, "station": station, "handles": handles})
    return result


def _angle_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.degrees(np.arccos(np.clip(np.sum(a * b, axis=-1), -1.0, 1.0)))


def press_metrics(r: PressResult, o: PressOptions, scenario: Scenario, sim_time_s: float,
                  wall_time_s: float) -> dict:
    """The press report.

    Keys: ``desired_force_N``; ``mean_force_N``, ``std_force_N`` over the settled window (the last
    second of the press, before any slide); ``max_force_N`` (largest |F| of the run);
    ``settle_time_s`` from first contact until |F - F_des| stays within ``settle_band_N``
    (max(0.2 N, 4 %)) for the rest of the press; ``lateral_error_mm`` (largest position error
    orthogonal to z_I and, while sliding, to the slide direction, over the settled window and the slide);
    ``tracking_error_mm`` (largest in-plane error incl. along the slide); ``tilt_error_deg`` (largest
    angle between measured and desired z_I over the same windows); slide force range; safety fields;
    ``sensing_mode`` and ``mean_force_sensed_N``, ``std_force_sensed_N``, ``max_force_sensed_N`` (what the
    controller saw; every other force figure is the true contact force); ``sim_time_s``, ``wall_time_s``, ``real_time_factor``.  :func:`RunPress` adds ``cpu_time_s``,
    ``cpu_real_time_factor`` and ``safety_monitor_periods`` (how many control periods each limiter of
    the safety monitor acted).
    """
    t, F = r.t, r.force
    f_des = o.force_N
    contact = np.nonzero(r.force_norm > 0.1)[0]
    first_contact = float(t[contact[0]]) if len(contact) else None
    press = r.plan.phase_window("press")
    slide = r.plan.phase_window("slide")
    report: dict = {"desired_force_N": f_des}
    stopped_idx = np.nonzero(r.stopped > 0.5)[0]
    stopped = bool(len(stopped_idx))
    trip_time = float(t[stopped_idx[0]]) if stopped else None
    press_end = press[1] if press else t[-1]
    if stopped:
        press_end = min(press_end, trip_time)
    window = (t >= press_end - 1.0) & (t < press_end)
    band = max(0.2, 0.04 * f_des)
    settle = None
    if first_contact is not None and f_des > 0 and not stopped:
        in_press = (t >= first_contact) & (t < press_end)
        outside = np.nonzero(in_press & (np.abs(F - f_des) > band))[0]
        t_settled = float(t[outside[-1] + 1]) if len(outside) else first_contact
        settle = t_settled - first_contact if t_settled < press_end else None
    mask = window.copy()
    if slide and not stopped:
        mask |= (t >= slide[0]) & (t < slide[1])
    n_des = r.R_des[:, :, 2]
    err = r.p_des - r.p_WI
    err_plane = err - n_des * np.sum(err * n_des, axis=1, keepdims=True)
    lateral = err_plane.copy()
    if slide and not stopped:
        d = r.plan.X_WI[r.plan.phases.index("hold"), :3, 3] - r.plan.X_WI[r.plan.phases.index("slide"), :3, 3]
        d /= np.linalg.norm(d)
        in_slide = (t >= slide[0]) & (t < slide[1] + 0.5)
        lateral[in_slide] -= np.outer(lateral[in_slide] @ d, d)
    tilt = _angle_between(r.R_WI[:, :, 2], n_des)
    report.update({
        "mean_force_N": float(np.mean(F[window])) if window.any() else None,
        "std_force_N": float(np.std(F[window])) if window.any() else None,
        "max_force_N": float(np.max(r.force_norm)),
        "first_contact_time_s": first_contact,
        "settle_time_s": settle,
        "settle_band_N": band,
        "lateral_error_mm": float(np.max(np.linalg.norm(lateral[mask], axis=1)) * 1e3) if mask.any() else None,
        "tracking_error_mm": float(np.max(np.linalg.norm(err_plane[mask], axis=1)) * 1e3) if mask.any() else None,
        "tilt_error_deg": float(np.max(tilt[mask])) if mask.any() else None,
        "max_force_during_approach_N": float(np.max(r.force_norm[t < first_contact + 0.2]))
        if first_contact is not None else 0.0,
    })
    if slide:
        settled_slide = (t >= slide[0]) & (t < slide[1])
        report["slide_mm"] = o.slide_mm
        report["slide_speed_mm_s"] = o.slide_speed_mm_s
        report["slide_force_min_N"] = float(np.min(F[settled_slide])) if settled_slide.any() else None
        report["slide_force_max_N"] = float(np.max(F[settled_slide])) if settled_slide.any() else None
        report["slide_distance_mm"] = float(np.linalg.norm(
            r.p_WI[np.searchsorted(t, slide[1]) - 1] - r.p_WI[np.searchsorted(t, slide[0])]) * 1e3)
    report["safety_stopped"] = stopped
    report["safety_trip_time_s"] = trip_time
    report["safety_force_limit_N"] = scenario.controller.safety_force_limit_n
    if stopped:
        after = t >= trip_time
        below = np.nonzero(after & (r.force_norm < 2.0))[0]
        report["force_below_2N_after_trip_s"] = float(t[below[0]] - trip_time) if len(below) else None
        report["peak_force_after_trip_N"] = float(np.max(r.force_norm[after]))
    report.update({"sim_time_s": float(sim_time_s), "wall_time_s": float(wall_time_s),
                   "real_time_factor": float(sim_time_s / wall_time_s) if wall_time_s > 0 else None,
                   "time_step_s": scenario.plant.time_step, "phantom": scenario.phantom.name,
                   "phantom_yaw_deg": scenario.phantom.yaw_deg, "depth_mm": o.depth_mm})
    # the controller and the latch act on the sensed force; the figures above are the true force
    report["sensing_mode"] = scenario.sensing.mode
    if r.force_sensed is not None:
        sensed = r.force_sensed
        report["mean_force_sensed_N"] = float(np.mean(sensed[window])) if window.any() else None
        report["std_force_sensed_N"] = float(np.std(sensed[window])) if window.any() else None
        report["max_force_sensed_N"] = float(np.max(np.linalg.norm(r.wrench_sensed[:, 3:], axis=1)))
    return report
