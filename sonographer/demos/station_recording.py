"""Recording a scripted expert's demonstration in the simulated acquisition station (``--station``).

The plan's poses (in Ph) are placed in W with the scenario's phantom placement, then played on the
station's command inputs by a :class:`~sonographer.systems.probe_command.ProbeCommandSource`: hover above
the first pose, approach in pose mode, make contact in force mode and settle (``settle_s``), then follow
the expert's poses at the expert's contact force (the hybrid controller regulates the force along z_I and
the pose in the other directions).  A :class:`~sonographer.systems.sweep_recorder.SweepRecorder` keeps
the live B-mode image, the measured probe pose ``X_WI``, the time and the measured contact force at the
image period; the frames of the expert's part are returned (time re-based to 0 at its start).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from sonographer.demos.expert import ExpertPlan
from sonographer.errors import SonographerError

HOVER_M = 0.02
STANDOFF_M = 0.002
APPROACH_SPEED_M_S = 0.02
SETTLE_S = 1.0


def station_scenario(config):
    """The recording scenario: ``config.scenario`` with the phantom and the imaging settings of ``config``."""
    from sonographer.imaging.presets import default_preset_name
    from sonographer.imaging.phantoms import get_phantom
    from sonographer.scenario import load_scenario

    scenario = load_scenario(config.scenario)
    phantom = get_phantom(config.phantom)
    imaging = dataclasses.replace(scenario.imaging, enabled=True,
                                  preset=config.preset or default_preset_name(phantom.kind),
                                  rows=config.rows, cols=config.cols, period_s=1.0 / config.expert.rate_hz,
                                  gain_db=float(config.gain_db or 0.0))
    return dataclasses.replace(scenario, phantom=dataclasses.replace(scenario.phantom, name=config.phantom),
                               imaging=imaging)


def record_in_station(config, plan: ExpertPlan, index: int):
    """Plays ``plan`` in the station; returns (frames (N, rows, cols), X_WI (N, 4, 4), forces (N,), t (N,))."""
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource

    from sonographer.diagrams.station import MakeAcquisitionStation, SetStationInitialConfiguration, SolveProbeIK
    from sonographer.imaging.presets import get_preset
    from sonographer.planning.trajectories import ProbeCommandPlan
    from sonographer.systems.probe_command import ProbeCommandSource
    from sonographer.systems.sweep_recorder import SweepRecorder

    scenario = station_scenario(config)
    builder = DiagramBuilder()
    station, handles = MakeAcquisitionStation(scenario, return_handles=True)
    builder.AddNamedSystem("station", station)
    X_WI = handles.X_WPh @ plan.X_PhI
    n = X_WI[0][:3, 2]

    def lifted(X: np.ndarray, height: float) -> np.ndarray:
        out = X.copy()
        out[:3, 3] -= height * n
        return out

    t_contact = (HOVER_M - STANDOFF_M) / APPROACH_SPEED_M_S
    t0 = t_contact + SETTLE_S
    t_end = t0 + float(plan.timestamps_s[-1])
    # A last knot shortly after the plan's end keeps the final pose and force commanded at t_end.
    times = [0.0, t_contact, *(t0 + plan.timestamps_s), t_end + 0.5]
    poses = [lifted(X_WI[0], HOVER_M), lifted(X_WI[0], STANDOFF_M), *X_WI, X_WI[-1]]
    forces = [0.0, float(plan.contact_force_N[0]), *plan.contact_force_N, float(plan.contact_force_N[-1])]
    phases = ["approach", "press", *(["slide"] * len(X_WI)), "hold"]
    command = builder.AddNamedSystem("command", ProbeCommandSource(ProbeCommandPlan(times, poses, forces, phases)))
    preset = get_preset(scenario.imaging.preset)
    geometry = preset.geometry(scenario.imaging.rows, scenario.imaging.cols)
    recorder = builder.AddNamedSystem("recorder", SweepRecorder((geometry.dx, geometry.dz),
                                                               period_s=scenario.imaging.period_s, min_force_N=0.5))
    record = builder.AddSystem(ConstantVectorSource([1.0]))
    c = builder.Connect
    c(command.GetOutputPort("X_WI_desired"), station.GetInputPort("X_WI_desired"))
    c(command.GetOutputPort("contact_force_desired"), station.GetInputPort("contact_force_desired"))
    for name in ("bmode_image", "X_WImage", "X_WI", "contact_force"):
        c(station.GetOutputPort(name), recorder.GetInputPort(name))
    c(record.get_output_port(0), recorder.GetInputPort("record"))
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    q0 = SolveProbeIK(handles.control_plant, poses[0], what=f"demonstration {index} start pose")
    SetStationInitialConfiguration(station, station.GetMyMutableContextFromRoot(context), q0)
    simulator.Initialize()
    simulator.AdvanceTo(t_end + 1e-6)
    stopped = station.GetOutputPort("safety_stopped").Eval(station.GetMyContextFromRoot(context))[0]
    if stopped > 0.5:
        raise SonographerError(
            f"demonstration {index}: the station's safety stop latched during the recording (contact force above "
            f"{scenario.controller.safety_force_limit_n:g} N, e.g. where the expert's path runs over the block's "
            "edge); try another --seed, or --kinematic")
    seq = recorder.sequence(context)
    keep = np.flatnonzero((seq.timestamps_s >= t0 - 1e-9) & (seq.timestamps_s <= t_end + 1e-9))
    if len(keep) < 2:
        raise SonographerError(f"demonstration {index}: the probe lost contact; no frames were recorded")
    return (seq.frames[keep], seq.X_RefProbe[keep], seq.contact_force_N[keep], seq.timestamps_s[keep] - t0)
