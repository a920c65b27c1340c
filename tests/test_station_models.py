"""Model files: the iiwa numbers, the flange and imaging frames, the phantom bodies and their pose."""

import numpy as np
import pytest

from sonographer.geometry import PROBE_THICKNESS_M, PROBE_WIDTH_M, TABLE_TOP_Z, rot_z
from sonographer.scenario import Scenario

ROTOR = [7.171875e-5, 1.737109e-4, 1.266406e-4, 7.09765e-5, 5.4375e-5, 5.4765e-5, 5.4375e-5]
LIMIT_DEG = [170, 120, 170, 120, 170, 120, 175]
EFFORT = [176, 176, 110, 110, 110, 40, 40]


@pytest.fixture(scope="module")
def control_plant():
    from sonographer.diagrams.station import MakeControlPlant

    return MakeControlPlant(Scenario())


def test_iiwa_limits_and_reflected_rotor_inertia(control_plant):
    plant = control_plant
    np.testing.assert_allclose(plant.GetPositionUpperLimits(), np.radians(LIMIT_DEG), rtol=1e-5)
    efforts = [plant.get_joint_actuator(i).effort_limit() for i in plant.GetJointActuatorIndices()]
    np.testing.assert_allclose(efforts, EFFORT)
    # reflected rotor inertia (gear 160) appears on the mass matrix diagonal
    reflected = [plant.get_joint_actuator(i).default_reflected_inertia() for i in plant.GetJointActuatorIndices()]
    np.testing.assert_allclose(reflected, np.array(ROTOR) * 160**2, rtol=1e-6)
    context = plant.CreateDefaultContext()
    M = plant.CalcMassMatrix(context)
    assert np.all(np.diag(M) > np.array(ROTOR) * 160**2)
    # joint 7 at q = 0 turns link 7 and the probe about their own axis (both CoMs on it):
    # M77 = Izz(link 7) + Izz(probe + holder) + rotor * gear^2
    assert M[6, 6] == pytest.approx(0.0005 + 1.5e-4 + 5.4375e-5 * 160**2, rel=1e-9)


def test_flange_and_imaging_frames_at_zero(control_plant):
    plant = control_plant
    context = plant.CreateDefaultContext()
    X_WF = plant.GetFrameByName("iiwa_flange").CalcPoseInWorld(context)
    np.testing.assert_allclose(X_WF.translation(), [0, 0, 1.265], atol=1e-9)
    X_FI = plant.CalcRelativeTransform(context, plant.GetFrameByName("iiwa_flange"),
                                       plant.GetFrameByName("probe_imaging"))
    yaw = np.radians(Scenario().probe_mount.yaw_deg)
    np.testing.assert_allclose(X_FI.translation(), [0, 0, 0.125], atol=1e-12)
    np.testing.assert_allclose(X_FI.rotation().matrix(), rot_z(yaw), atol=1e-12)
    # total mass: links (21.1 kg incl. base) + probe and holder 0.4 kg
    masses = sum(plant.get_body(i).default_mass() for i in plant.GetBodyIndices(plant.GetModelInstanceByName("iiwa7")))
    assert masses == pytest.approx(3.863 + 2.7025 + 2.7258 + 3.175 + 2.73 + 1.69 + 1.8 + 0.4, abs=1e-9)


def test_probe_footprint_matches_geometry_constants():
    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
    from pydrake.systems.framework import DiagramBuilder

    from sonographer.sdf.models import add_package

    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
    parser = Parser(plant)
    add_package(parser)
    parser.AddModelsFromUrl("package://sonographer/probe.sdf")
    plant.Finalize()
    gid, = plant.GetCollisionGeometriesForBody(plant.GetBodyByName("probe_holder"))
    inspector = scene_graph.model_inspector()
    box = inspector.GetShape(gid)
    np.testing.assert_allclose([box.width(), box.depth()], [PROBE_WIDTH_M, PROBE_THICKNESS_M])
    # the collision box ends exactly at the probe face, where the imaging frame sits
    X_BG = inspector.GetPoseInFrame(gid)
    face_z = plant.GetFrameByName("probe_imaging").GetFixedPoseInBodyFrame().translation()[2]
    assert X_BG.translation()[2] + box.height() / 2 == pytest.approx(face_z)
    assert inspector.GetProximityProperties(gid).HasProperty("hydroelastic", "compliance_type")


@pytest.mark.parametrize("yaw", [0.0, 30.0, 90.0])
def test_phantom_pose_and_compliance(yaw):
    from sonographer.diagrams.station import MakeAcquisitionStation
    from sonographer.imaging.phantoms import get_phantom

    scenario = Scenario()
    scenario.phantom.yaw_deg = yaw
    scenario.phantom.x_mm, scenario.phantom.y_mm = 520.0, -40.0
    diagram, h = MakeAcquisitionStation(scenario, return_handles=True)
    phantom = get_phantom(scenario.phantom.name)
    plant = h.plant
    context = plant.CreateDefaultContext()
    X_WB = plant.GetBodyByName("phantom_block").EvalPoseInWorld(context)
    np.testing.assert_allclose(X_WB.translation(), [0.52, -0.04, TABLE_TOP_Z + phantom.box_size_m[2]], atol=1e-12)
    np.testing.assert_allclose(X_WB.rotation().matrix(), rot_z(np.radians(yaw)), atol=1e-12)
    np.testing.assert_allclose(h.X_WPh, X_WB.GetAsMatrix4(), atol=1e-12)
    gid, = plant.GetCollisionGeometriesForBody(plant.GetBodyByName("phantom_block"))
    sg = diagram.GetSubsystemByName("scene_graph")
    props = sg.model_inspector().GetProximityProperties(gid)
    assert props.HasProperty("hydroelastic", "compliance_type")
    E = props.GetProperty("hydroelastic", "hydroelastic_modulus")
    assert 1e4 <= E <= 1e7  # realistic range for soft phantoms, simulation-safe
    box = sg.model_inspector().GetShape(gid)
    np.testing.assert_allclose([box.width(), box.depth(), box.height()], phantom.box_size_m)
