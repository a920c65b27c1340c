"""The acquisition station: iiwa 7 + probe + table + phantom + hybrid controller, as one Diagram.

:func:`MakeAcquisitionStation` builds it from a :class:`~sonographer.scenario.Scenario`.

.. code-block:: yaml

    name: AcquisitionStation
    input_ports:
    - X_WI_desired            # abstract RigidTransform: desired pose of the imaging frame I in W
    - contact_force_desired   # (1,) N along z_I; 0 = pose (impedance) mode, > 0 = force mode
    output_ports:
    - X_WI                    # abstract RigidTransform: measured probe pose
    - wrench_measured         # (6,) [torque N m; force N] on the probe, about Io, in W (the true contact wrench)
    - contact_force           # (1,) N along z_I, positive when pressing (true)
    - iiwa_state              # (14,) [q; v]
    - safety_stopped          # (1,) 0/1, latched
    - controller_status       # (5,) see systems/hybrid_controller.py
    - safety_monitor          # (4,) periods each safety limiter acted (systems/hybrid_controller.py)
    - wrench_sensed           # (6,) what the controller and safety monitor see (scenario.sensing)
    - contact_force_sensed    # (1,) N along z_I as sensed
    - bmode_image             # only when scenario.imaging.enabled
    - X_WImage                # only when scenario.imaging.enabled

Helpers: :func:`MakeControlPlant` (arm + probe only, for the controller and IK),
:func:`phantom_pose_in_world`, :func:`SolveProbeIK` (joint angles for a probe pose, raising
``SonographerError`` when unreachable) and :func:`SetStationInitialConfiguration`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.geometry import MeshcatVisualizer, MeshcatVisualizerParams, Role
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.inverse_kinematics import InverseKinematics
from pydrake.multibody.meshcat import ContactVisualizer, ContactVisualizerParams
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlant, MultibodyPlantConfig
from pydrake.solvers import Solve
from pydrake.systems.framework import DiagramBuilder

from sonographer.errors import SonographerError
from sonographer.geometry import TABLE_TOP_Z, rot_z
from sonographer.safety import SlowZone
from sonographer.scenario import Scenario, validate_scenario
from sonographer.sdf.models import add_package, phantom_sdf
from sonographer.systems.force_sensing import ForceSensingSystem
from sonographer.systems.hybrid_controller import HybridForceImpedanceController
from sonographer.systems.probe_sensor import ProbeSensor

IIWA_URL = "package://sonographer/iiwa7.sdf"
PROBE_URL = "package://sonographer/probe.sdf"
TABLE_URL = "package://sonographer/table.sdf"
PROBE_FRAME = "probe_imaging"
NUM_JOINTS = 7
# The probe face (sdf/probe.sdf: head 37.5 x 10 mm) in the imaging frame I: centre and corners, m.
PROBE_FACE_POINTS_I = np.array([[0.0, 0.0, 0.0]] + [[sx * 0.01875, sy * 0.005, 0.0]
                                                    for sx in (-1, 1) for sy in (-1, 1)])

# A comfortable elbow-up posture with the flange pointing down in front of the robot (IK seed).
Q_SEED = np.radians([0.0, 35.0, 0.0, -95.0, 0.0, 50.0, 0.0])


def phantom_pose_in_world(scenario: Scenario) -> np.ndarray:
    """``X_WPh`` (4, 4): the phantom frame (centre of the top surface) from the scenario and its size."""
    from sonographer.imaging.phantoms import get_phantom

    phantom = get_phantom(scenario.phantom.name)
    X = np.eye(4)
    X[:3, :3] = rot_z(np.radians(scenario.phantom.yaw_deg))
    X[:3, 3] = (scenario.phantom.x_mm * 1e-3, scenario.phantom.y_mm * 1e-3, TABLE_TOP_Z + phantom.box_size_m[2])
    return X


def _add_arm_and_probe(plant: MultibodyPlant, scenario: Scenario):
    parser = Parser(plant)
    add_package(parser)
    iiwa, = parser.AddModelsFromUrl(IIWA_URL)
    probe, = parser.AddModelsFromUrl(PROBE_URL)
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("iiwa_link_0", iiwa))
    X_FH = RigidTransform(RotationMatrix.MakeZRotation(np.radians(scenario.probe_mount.yaw_deg)))
    plant.WeldFrames(plant.GetFrameByName("iiwa_flange", iiwa), plant.GetFrameByName("probe_holder", probe), X_FH)
    return parser, iiwa, probe


def MakeControlPlant(scenario: Scenario) -> MultibodyPlant:
    """The controller's own plant: arm + probe, base welded, no scene (finalized, continuous)."""
    plant = MultibodyPlant(0.0)
    _add_arm_and_probe(plant, scenario)
    plant.Finalize()
    return plant


@dataclass
class StationHandles:
    """Subsystems of a built station, for tests and tools (not needed to use the exported ports)."""

    plant: MultibodyPlant
    control_plant: MultibodyPlant
    controller: HybridForceImpedanceController
    sensor: ProbeSensor
    X_WPh: np.ndarray
    phantom: object
    sensing: ForceSensingSystem | None = None


def MakeAcquisitionStation(scenario: Scenario, meshcat=None, *, return_handles: bool = False):
    """Builds the station Diagram (see module docstring for its ports).

    Args:
        scenario: the station description.
        meshcat: a ``pydrake.geometry.Meshcat`` to draw into (with contact-force arrows), or None.
        return_handles: also return a :class:`StationHandles`.
    Returns:
        The Diagram, or ``(diagram, handles)``.

    Raises:
        ConfigError: a scenario value outside its allowed range (:func:`~sonographer.scenario.
            validate_scenario`; also for scenarios built in code, so the safety envelope holds for
            every station).
    """
    from sonographer.imaging.phantoms import get_phantom

    validate_scenario(scenario)
    phantom = get_phantom(scenario.phantom.name)
    builder = DiagramBuilder()
    config = MultibodyPlantConfig(time_step=scenario.plant.time_step,
                                  discrete_contact_approximation=scenario.plant.discrete_contact_approximation,
                                  contact_model=scenario.plant.contact_model)
    plant, scene_graph = AddMultibodyPlant(config, builder)
    parser, iiwa, probe = _add_arm_and_probe(plant, scenario)
    table, = parser.AddModelsFromUrl(TABLE_URL)
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("table_top", table),
                     RigidTransform([0.0, 0.0, TABLE_TOP_Z]))
    phantom_model, = parser.AddModelsFromString(
        phantom_sdf(phantom.box_size_m, phantom.material, scenario.phantom.hydroelastic_modulus_pa), "sdf")
    X_WPh = phantom_pose_in_world(scenario)
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("phantom_block", phantom_model), RigidTransform(X_WPh))
    plant.set_name("plant")
    plant.Finalize()

    control_plant = MakeControlPlant(scenario)
    zone = SlowZone(X_PhW=np.linalg.inv(X_WPh), half_extents_m=0.5 * np.asarray(phantom.box_size_m, float),
                    points_I=PROBE_FACE_POINTS_I, speed_m_s=scenario.controller.approach_speed_mm_s * 1e-3)
    controller = builder.AddNamedSystem("controller", HybridForceImpedanceController(
        control_plant, PROBE_FRAME, scenario.controller, period_s=scenario.plant.time_step, slow_zone=zone))
    probe_body = plant.GetBodyByName("probe_holder", probe)
    sensor = builder.AddNamedSystem("probe_sensor", ProbeSensor(plant, probe_body, control_plant, PROBE_FRAME))

    builder.Connect(plant.get_state_output_port(iiwa), controller.get_input_port(0))
    builder.Connect(plant.get_state_output_port(iiwa), sensor.GetInputPort("iiwa_state"))
    builder.Connect(plant.get_contact_results_output_port(), sensor.GetInputPort("contact_results"))
    sensing = None
    if scenario.sensing.mode == "ideal":  # the true wrench, bit-identical to a station without sensing models
        wrench_sensed, force_sensed = sensor.GetOutputPort("wrench_measured"), sensor.GetOutputPort("contact_force")
    else:
        sensing = builder.AddNamedSystem("force_sensing", ForceSensingSystem(
            control_plant, PROBE_FRAME, scenario.sensing, scenario.plant.time_step))
        builder.Connect(sensor.GetOutputPort("wrench_measured"), sensing.GetInputPort("wrench_true"))
        builder.Connect(plant.get_state_output_port(iiwa), sensing.GetInputPort("iiwa_state"))
        wrench_sensed, force_sensed = sensing.GetOutputPort("wrench_sensed"), sensing.GetOutputPort(
            "contact_force_sensed")
    # the controller and its safety monitor (the latch included) act on the sensed wrench
    builder.Connect(wrench_sensed, controller.GetInputPort("wrench_measured"))
    builder.Connect(controller.GetOutputPort("iiwa_torque"), plant.get_actuation_input_port(iiwa))

    builder.ExportInput(controller.GetInputPort("X_WI_desired"), "X_WI_desired")
    builder.ExportInput(controller.GetInputPort("contact_force_desired"), "contact_force_desired")
    builder.ExportOutput(sensor.GetOutputPort("X_WI"), "X_WI")
    builder.ExportOutput(sensor.GetOutputPort("wrench_measured"), "wrench_measured")
    builder.ExportOutput(sensor.GetOutputPort("contact_force"), "contact_force")
    builder.ExportOutput(plant.get_state_output_port(iiwa), "iiwa_state")
    builder.ExportOutput(controller.GetOutputPort("safety_stopped"), "safety_stopped")
    builder.ExportOutput(controller.GetOutputPort("controller_status"), "controller_status")
    builder.ExportOutput(controller.GetOutputPort("safety_monitor"), "safety_monitor")
    builder.ExportOutput(wrench_sensed, "wrench_sensed")
    builder.ExportOutput(force_sensed, "contact_force_sensed")

    if scenario.imaging.enabled:
        _add_imaging(builder, scenario, phantom, X_WPh, sensor, meshcat)

    if meshcat is not None:
        vis = scenario.visualization
        MeshcatVisualizer.AddToBuilder(builder, scene_graph, meshcat,
                                       MeshcatVisualizerParams(role=Role.kIllustration,
                                                               publish_period=vis.publish_period_s))
        if vis.show_contact_forces:
            ContactVisualizer.AddToBuilder(builder, plant, meshcat, ContactVisualizerParams(
                publish_period=vis.publish_period_s, newtons_per_meter=1.0 / vis.force_arrow_scale_m_per_n,
                force_threshold=0.05))
    diagram = builder.Build()
    diagram.set_name("AcquisitionStation")
    if return_handles:
        return diagram, StationHandles(plant, control_plant, controller, sensor, X_WPh, phantom, sensing)
    return diagram


def _add_imaging(builder: DiagramBuilder, scenario: Scenario, phantom, X_WPh: np.ndarray, sensor,
                 meshcat=None) -> None:
    """Adds the B-mode synthesizer (systems/us_image_synthesizer.py) fed by the probe sensor."""
    from sonographer.geometry import ImageGeometry
    from sonographer.imaging.bmode import BModeConfig
    from sonographer.imaging.presets import get_preset
    from sonographer.systems.us_image_synthesizer import UsImageSynthesizer

    im = scenario.imaging
    preset = get_preset(im.preset, im.gain_db if im.gain_db > 0 else None)
    geometry = ImageGeometry(depth_m=preset.depth_m, rows=im.rows, cols=im.cols)
    synth = builder.AddNamedSystem("us_image_synthesizer", UsImageSynthesizer(
        phantom, RigidTransform(X_WPh), preset, geometry, period_s=im.period_s, seed=im.seed, meshcat=meshcat,
        bmode_config=BModeConfig(contact_tolerance_m=im.contact_tolerance_mm * 1e-3)))
    builder.Connect(sensor.GetOutputPort("X_WI"), synth.GetInputPort("X_WI"))
    builder.Connect(sensor.GetOutputPort("contact_force"), synth.GetInputPort("contact_force"))
    builder.ExportOutput(synth.GetOutputPort("bmode_image"), "bmode_image")
    builder.ExportOutput(synth.GetOutputPort("X_WImage"), "X_WImage")


def SolveProbeIK(control_plant: MultibodyPlant, X_WI: np.ndarray, q_seed: np.ndarray | None = None,
                 position_tolerance_m: float = 1e-5, angle_tolerance_rad: float = 1e-4,
                 what: str = "probe pose") -> np.ndarray:
    """Joint angles (7,) placing the imaging frame I at ``X_WI`` (4, 4), within joint limits.

    Raises:
        SonographerError: no solution (the pose is unreachable); the message names the pose.
    """
    X_WI = np.asarray(X_WI, float)
    frame_I = control_plant.GetFrameByName(PROBE_FRAME)
    world = control_plant.world_frame()
    q_seed = Q_SEED if q_seed is None else np.asarray(q_seed, float)
    best = None
    seeds = [q_seed] + [q_seed + np.radians(d) * np.eye(NUM_JOINTS)[6] for d in (90.0, -90.0)]
    for seed in seeds:
        ik = InverseKinematics(control_plant)
        p = X_WI[:3, 3]
        ik.AddPositionConstraint(frame_I, np.zeros(3), world, p - position_tolerance_m, p + position_tolerance_m)
        ik.AddOrientationConstraint(frame_I, RotationMatrix(), world, RotationMatrix(X_WI[:3, :3]),
                                    angle_tolerance_rad)
        prog = ik.get_mutable_prog()
        # stay inside the controller's joint-limit margin (5 deg) to keep limit repulsion inactive
        margin = np.radians(6.0)
        lower = control_plant.GetPositionLowerLimits() + margin
        upper = control_plant.GetPositionUpperLimits() - margin
        prog.AddBoundingBoxConstraint(lower, upper, ik.q())
        prog.AddQuadraticErrorCost(np.eye(NUM_JOINTS), Q_SEED, ik.q())
        prog.SetInitialGuess(ik.q(), np.clip(seed, lower, upper))
        result = Solve(prog)
        if result.is_success():
            q = result.GetSolution(ik.q())
            cost = float(np.sum((q - Q_SEED) ** 2))
            if best is None or cost < best[0]:
                best = (cost, q)
            if seed is q_seed:
                break
    if best is None:
        x, y, z = X_WI[:3, 3] * 1e3
        raise SonographerError(f"{what} at ({x:.0f}, {y:.0f}, {z:.0f}) mm in W is unreachable for the iiwa "
                               "within its joint limits; move the phantom closer (phantom.x_mm/y_mm) or "
                               "change the probe pose")
    return best[1]


def SetStationInitialConfiguration(diagram, context, q0: np.ndarray) -> None:
    """Sets the arm's joint angles (velocities zero) in a station ``context``."""
    plant = diagram.GetSubsystemByName("plant")
    plant_context = diagram.GetMutableSubsystemContext(plant, context)
    iiwa = plant.GetModelInstanceByName("iiwa7")
    plant.SetPositions(plant_context, iiwa, q0)
    plant.SetVelocities(plant_context, iiwa, np.zeros(NUM_JOINTS))
