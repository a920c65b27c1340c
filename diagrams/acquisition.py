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
    - phase             # (1,) index into sonographer.planning.phases.PHASES
    - search_status     # (3,) [moves, best reward, done]
    - reward            # (1,) live reward
    - bmode_image       # abstract uint8 image

:func:`MakeAcquisitionDiagram` builds it and returns :class:`AcquisitionHandles` (the parts a runner or
a tool needs).  Running it to the end and measuring the result is :mod:`sonographer.planning.scan_run`;
one experiment trial is :mod:`sonographer.planning.scan_trial`.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput

from sonographer.errors import SonographerError
from sonographer.geometry import PROBE_WIDTH_M, ImageGeometry, probe_pose_from_vector
from sonographer.planning.callback_timing import TimedCallbacks
from sonographer.planning.coarse import check_image_shape, model_input_size, slice_geometry
from sonographer.planning.motion import make_sweep_plan
from sonographer.planning.scan_path import (ScanPath, check_region_on_surface, check_region_reachable,
                                            plan_scan_path)
from sonographer.planning.tilt_prior import loop_tilt_prior
from sonographer.scenario import Scenario
from sonographer.systems.coarse_planner import CoarsePlannerSystem
from sonographer.systems.reward_system import RewardSystem
from sonographer.systems.fine_search_supervisor import FineSearchSupervisor
from sonographer.systems.sweep_recorder import SweepRecorder

from .station import MakeAcquisitionStation, SolveProbeIK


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


class _TimedSupervisor(FineSearchSupervisor):
    """The supervisor with its event and output callbacks charged to an optional ``CallbackTimer`` as
    "supervisor" (the callbacks are the base class's, unchanged)."""

    def __init__(self, *args, **kwargs):
        self._callbacks = TimedCallbacks("supervisor")
        super().__init__(*args, **kwargs)

    def set_callback_timer(self, timer) -> None:
        """Charge the supervisor's callbacks to ``timer``; None: untimed."""
        self._callbacks.timer = timer

    def _take_sample(self, context, discrete_state):
        return self._callbacks.wrap(super()._take_sample)(context, discrete_state)

    def _commit(self, context, state):
        return self._callbacks.wrap(super()._commit)(context, state)

    def _calc_pose(self, context, output) -> None:
        self._callbacks.wrap(super()._calc_pose)(context, output)

    def _calc_force(self, context, output) -> None:
        self._callbacks.wrap(super()._calc_force)(context, output)

    def _calc_record(self, context, output) -> None:
        self._callbacks.wrap(super()._calc_record)(context, output)


def timed_systems(diagram, h: "AcquisitionHandles") -> list:
    """The systems of an acquisition diagram that take a ``CallbackTimer`` (``set_callback_timer``):
    the live-image synthesizer inside the station, the recorders, the planner, the reward and the
    supervisor."""
    systems = [h.recorder, h.planner, diagram.GetSubsystemByName("reward"), h.supervisor]
    if h.video is not None:
        systems.append(h.video)
    if h.station.HasSubsystemNamed("us_image_synthesizer"):
        systems.append(h.station.GetSubsystemByName("us_image_synthesizer"))
    return [s for s in systems if hasattr(s, "set_callback_timer")]


def MakeAcquisitionDiagram(scenario: Scenario, scorer, meshcat=None, X_WI_start: np.ndarray | None = None,
                           video_period_s: float | None = 0.1,
                           progress: bool | Callable[[int, int], None] = False,
                           on_demand_imaging: bool = True):
    """Builds the acquisition Diagram.

    Args:
        scenario: the station and the ``scan``, ``planner``, ``fine_search`` sections; imaging is
            switched on whatever ``imaging.enabled`` says.
        scorer: a ``RewardScorer``; its image size must equal
            ``imaging.rows x imaging.cols``.
        meshcat: draw the station, the sweep path, candidate poses, chosen plane and live image.
        X_WI_start: the probe's start pose (default: 80 mm above the phantom centre).
        video_period_s: record every live image at this period for the B-mode video (None: no video).
        progress: the coarse planner's progress: True for its own tqdm bar, or a callback
            ``(batches done, batches in all)`` called after every scored batch (a runner's bar).
        on_demand_imaging: make each tick's live image only when a system reads it (the recorders, the
            reward), not at every imaging tick (``UsImageSynthesizer.set_on_demand``): the same images
            and results, fewer of them made (none while the coarse plan is computed or the probe
            travels between search poses); False: every tick, as the station alone does.

    Returns:
        ``(diagram, AcquisitionHandles)``.

    Raises:
        SonographerError: bad region, unreachable start or path, model for another image size.
    """
    from sonographer.imaging.phantoms import get_phantom
    from sonographer.imaging.presets import get_preset
    from sonographer.tracked.compounding_config import CompoundingConfig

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
    if on_demand_imaging and station.HasSubsystemNamed("us_image_synthesizer"):
        station.GetSubsystemByName("us_image_synthesizer").set_on_demand(True)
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
    supervisor = builder.AddNamedSystem("supervisor", _TimedSupervisor(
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
    for name, logger in loggers.items():
        logger.set_name(f"{name}_logger")  # named in the Graphviz drawing (`sonographer diagram --acquisition`)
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
