"""The acquisition LeafSystems alone: sweep plan, approach plan, SweepRecorder, CoarsePlannerSystem."""

import math

import numpy as np
import pytest
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantValueSource, ConstantVectorSource

from sonographer.errors import DataError
from sonographer.geometry import ImageGeometry, probe_pose_from_vector
from sonographer.planning.coarse import slice_geometry
from sonographer.planning.config import CoarsePlannerConfig
from sonographer.planning.scan_path import plan_scan_path
from sonographer.systems.coarse_planner import CoarsePlannerSystem, plan_from_sequence
from sonographer.planning.motion import make_approach_plan, make_sweep_plan
from sonographer.systems.sweep_recorder import SweepRecorder
from sonographer.tracked.compounding import CompoundingConfig


def test_sweep_plan_visits_every_line_in_contact():
    path = plan_scan_path([0.6, -0.03, 0.06], [0.5, -0.03, 0.06], [0.5, 0.03, 0.06], overlap_m=0.005)
    start = probe_pose_from_vector(0.55, 0.0, 0.15)
    plan = make_sweep_plan(path, start, force_N=5.0, speed_m_s=0.01, hover_m=0.02)
    assert plan.phases[0] == "approach" and plan.phases[-1] == "done"
    slide = [k for k, p in enumerate(plan.phases) if p == "slide"]
    # The slide segments end at the path's waypoints after the first (3 mm above the surface; force mode
    # presses the probe down from there).
    ends = plan.X_WI[[k + 1 for k in slide], :3, 3]
    np.testing.assert_allclose(ends, path.waypoints()[1:] + [0, 0, 0.003], atol=1e-12)
    assert all(plan.forces_N[k] == 5.0 for k in slide)
    assert plan.forces_N[0] == 0.0 and plan.forces_N[-2] == 0.0  # in the air: pose mode; retract: pose mode
    # Line durations follow the sweep speed: 100 mm at 10 mm/s.
    k_line = slide[0]
    assert plan.times_s[k_line + 1] - plan.times_s[k_line] == pytest.approx(10.0)
    assert plan.X_WI[-1][2, 3] == pytest.approx(0.06 + 0.02)


def test_approach_plan_lifts_travels_and_presses():
    X_from = probe_pose_from_vector(0.5, 0.0, 0.08)
    target = probe_pose_from_vector(0.55, 0.02, 0.058, rx=math.radians(5), rz=math.radians(30))
    plan = make_approach_plan(X_from, target, force_N=5.0, hover_m=0.015)
    np.testing.assert_allclose(plan.X_WI[-1][:3, :3], target[:3, :3])
    np.testing.assert_allclose(plan.X_WI[-1][:3, 3], target[:3, 3] - 0.003 * target[:3, 2])
    assert list(plan.forces_N) == [0.0, 0.0, 0.0, 0.0, 5.0, 5.0]
    assert np.all(np.diff(plan.times_s) > 0)
    # The last 10 mm of the descent (13 mm to 3 mm above the surface) at the guarded 6 mm/s.
    np.testing.assert_allclose(plan.X_WI[3][:3, 3], target[:3, 3] - 0.013 * target[:3, 2])
    assert plan.times_s[4] - plan.times_s[3] == pytest.approx(0.010 / 0.006)


def _recorder_diagram(force, record, period=0.02):
    builder = DiagramBuilder()
    rec = builder.AddSystem(SweepRecorder((1e-4, 2e-4), period_s=period, min_force_N=0.5))
    image = np.arange(12, dtype=np.uint8).reshape(3, 4)
    X_WI = probe_pose_from_vector(0.5, 0.0, 0.06)
    for name, value in (("bmode_image", image), ("X_WImage", np.eye(4)), ("X_WI", RigidTransform(X_WI))):
        src = builder.AddSystem(ConstantValueSource(AbstractValue.Make(value)))
        builder.Connect(src.get_output_port(), rec.GetInputPort(name))
    for name, value in (("contact_force", force), ("record", record)):
        src = builder.AddSystem(ConstantVectorSource([value]))
        builder.Connect(src.get_output_port(), rec.GetInputPort(name))
    return builder.Build(), rec, image, X_WI


def test_sweep_recorder_records_at_its_period_only_in_contact():
    diagram, rec, image, X_WI = _recorder_diagram(force=5.0, record=1.0)
    sim = Simulator(diagram)
    sim.AdvanceTo(0.1)
    seq = rec.sequence(sim.get_context())
    # t = 0, 0.02, ..., 0.08 (Drake handles the update due at 0.1 at the start of the next step)
    assert len(seq) == 5
    np.testing.assert_allclose(seq.timestamps_s, np.arange(5) * 0.02, atol=1e-12)
    assert np.array_equal(seq.frames[3], image)
    np.testing.assert_allclose(seq.X_RefProbe[0], X_WI)
    np.testing.assert_allclose(seq.contact_force_N, 5.0)
    for force, record in ((0.2, 1.0), (5.0, 0.0)):
        diagram, rec, _, _ = _recorder_diagram(force=force, record=record)
        sim = Simulator(diagram)
        sim.AdvanceTo(0.1)
        assert len(rec.sequence(sim.get_context())) == 0


def _small_sweep(region_mm):
    from sonographer.planning.bench import kinematic_sweep

    geometry = ImageGeometry(depth_m=0.05, rows=32, cols=32)
    seq, _ = kinematic_sweep("vessel_seen", region_mm=region_mm, geometry=geometry, step_m=0.001)
    return seq


def _darkness(images):
    """Stand-in reward: darkness of the band 33-39 mm deep (vessel 1 of vessel_seen is 36 mm deep)."""
    images = np.asarray(images, float)
    band = images[:, 21:25, :].mean(axis=(1, 2))
    return 1.0 - band / 255.0


def _planner_diagram(seq, config):
    builder = DiagramBuilder()
    planner = builder.AddSystem(CoarsePlannerSystem(
        _darkness, slice_geometry((32, 32), 0.05), config, CompoundingConfig(spacing_m=(1e-3,) * 3)))
    src = builder.AddSystem(ConstantValueSource(AbstractValue.Make(seq)))
    req = builder.AddSystem(ConstantVectorSource([1.0]))
    builder.Connect(src.get_output_port(), planner.GetInputPort("sequence"))
    builder.Connect(req.get_output_port(), planner.GetInputPort("plan_request"))
    return builder.Build(), planner


def test_coarse_planner_system_plans_once_requested():
    seq = _small_sweep(((30.0, -30.0), (-30.0, -30.0), (-30.0, 5.0)))
    config = CoarsePlannerConfig(xy_step_mm=4.0, rz_step_deg=30.0, rx_min_deg=0.0, rx_max_deg=0.0, window=[1, 1, 1, 1])
    diagram, planner = _planner_diagram(seq, config)
    sim = Simulator(diagram)
    context = sim.get_mutable_context()
    planner_context = planner.GetMyContextFromRoot(context)
    assert planner.GetOutputPort("coarse_ready").Eval(planner_context)[0] == 0.0
    sim.AdvanceTo(0.02)
    assert planner.GetOutputPort("coarse_ready").Eval(planner_context)[0] == 1.0
    volume, result, compound_s, error = planner.result(context)
    assert error is None and compound_s > 0
    # Same answer as the pure function; the output port carries the pose.
    _, expected, _ = plan_from_sequence(seq, _darkness, slice_geometry((32, 32), 0.05), config,
                                        CompoundingConfig(spacing_m=(1e-3,) * 3))
    np.testing.assert_allclose(result.vector, expected.vector)
    np.testing.assert_allclose(planner.GetOutputPort("coarse_vector").Eval(planner_context), expected.vector)
    X = planner.GetOutputPort("X_WI_coarse").Eval(planner_context).GetAsMatrix4()
    np.testing.assert_allclose(X, expected.pose, atol=1e-12)
    # The dark band is the vessel 12 mm off the centre line along x: the plane lies along it.
    assert abs(result.vector[1] + 0.012) <= 0.002 + 1e-9 and abs(math.sin(result.vector[5])) < 1e-9


def test_coarse_planner_system_reports_volume_without_valid_slice():
    # Three frames 1 mm apart: the covered footprint is a 2 mm x 37 mm sliver, too short for the 37.5 mm probe
    # line in any direction.
    seq = _small_sweep(((30.0, -30.0), (-30.0, -30.0), (-30.0, 5.0))).subset(slice(0, 3))
    config = CoarsePlannerConfig(xy_step_mm=1.0, rz_step_deg=5.0, rx_min_deg=0.0, rx_max_deg=0.0)
    diagram, planner = _planner_diagram(seq, config)
    sim = Simulator(diagram)
    with pytest.raises(DataError, match="no virtual probe line"):
        sim.AdvanceTo(0.02)
    volume, result, _, error = planner.result(sim.get_context())
    assert result is None and "no virtual probe line" in error


def test_visualizer_draws_path_candidates_and_plane():
    from pydrake.geometry import Meshcat, MeshcatParams

    from sonographer.planning.coarse import make_pose_grid, plan_coarse
    from sonographer.systems.acquisition_visualizer import AcquisitionVisualizer, reward_colors
    from sonographer.tracked.volume import ProjectionMask

    path = plan_scan_path([0.6, -0.03, 0.06], [0.5, -0.03, 0.06], [0.5, 0.03, 0.06])
    mask = ProjectionMask(mask=np.ones((61, 101), bool), origin_m=np.array([0.5, -0.03]),
                          spacing_m=np.array([0.001, 0.001]))
    config = CoarsePlannerConfig(xy_step_mm=10.0, rz_step_deg=45.0, rx_min_deg=0.0, rx_max_deg=0.0)
    grid = make_pose_grid(mask, config, surface_z_m=0.06)
    result = plan_coarse(grid, lambda X: -np.abs(X[:, 1, 3]), config)
    meshcat = Meshcat(MeshcatParams(host="localhost"))
    builder = DiagramBuilder()
    vis = builder.AddSystem(AcquisitionVisualizer(meshcat, path, ImageGeometry(), publish_period_s=0.1))
    ready = builder.AddSystem(ConstantVectorSource([1.0]))
    res = builder.AddSystem(ConstantValueSource(AbstractValue.Make(result)))
    builder.Connect(ready.get_output_port(), vis.GetInputPort("coarse_ready"))
    builder.Connect(res.get_output_port(), vis.GetInputPort("coarse_result"))
    sim = Simulator(builder.Build())
    sim.AdvanceTo(0.15)
    for name in ("sweep_path", "candidates", "chosen_plane"):
        assert meshcat.HasPath(f"/acquisition/{name}"), name
    # Colours run from blue (worst) to yellow (best).
    c = reward_colors(np.array([0.0, 0.5, 1.0]))
    np.testing.assert_allclose(c[:, 0], [0.15, 0.2, 0.8])
    np.testing.assert_allclose(c[:, 2], [1.0, 0.9, 0.1])


@pytest.mark.parametrize("rz_deg", [180.0, 95.0, -90.0, 140.0, -50.0, 0.0, 134.0, -46.0])
def test_mirror_to_band_keeps_the_plane_and_the_comfortable_yaw(rz_deg):
    from sonographer.planning.motion import COMFORT_RZ_DEG, mirror_to_band

    v = np.array([0.5, 0.01, 0.06, math.radians(12.0), 0.0, math.radians(rz_deg)])
    m = mirror_to_band(v)
    X, Xm = probe_pose_from_vector(*v), probe_pose_from_vector(*m)
    np.testing.assert_allclose(Xm[:3, 2], X[:3, 2], atol=1e-12)          # same beam
    np.testing.assert_allclose(abs(Xm[:3, 0] @ X[:3, 0]), 1.0, atol=1e-12)  # same long axis line
    np.testing.assert_allclose(Xm[:3, 3], X[:3, 3])
    d = (math.degrees(m[5]) - COMFORT_RZ_DEG + 180.0) % 360.0 - 180.0
    assert abs(d) <= 90.0 + 1e-9
