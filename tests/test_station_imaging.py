"""The station with imaging enabled exports the B-mode image and its pose."""

import numpy as np
import pytest

from sonographer.scenario import load_scenario


def test_imaging_ports_give_an_image_on_the_probe_plane():
    from pydrake.math import RigidTransform
    from pydrake.systems.analysis import Simulator

    from sonographer.diagrams.station import (MakeAcquisitionStation, SetStationInitialConfiguration,
                                              SolveProbeIK)
    from sonographer.geometry import PROBE_WIDTH_M, probe_pose_from_vector
    from sonographer.imaging.presets import get_preset

    scenario = load_scenario()
    scenario.imaging.enabled = True
    scenario.imaging.rows, scenario.imaging.cols = 32, 24
    station, h = MakeAcquisitionStation(scenario, return_handles=True)
    names = [station.get_output_port(i).get_name() for i in range(station.num_output_ports())]
    assert "bmode_image" in names and "X_WImage" in names
    X_WI = h.X_WPh @ probe_pose_from_vector(0.0, 0.0, -0.0005)
    q0 = SolveProbeIK(h.control_plant, X_WI)
    simulator = Simulator(station)
    context = simulator.get_mutable_context()
    SetStationInitialConfiguration(station, context, q0)
    station.GetInputPort("X_WI_desired").FixValue(context, RigidTransform(X_WI))
    station.GetInputPort("contact_force_desired").FixValue(context, [0.0])
    simulator.Initialize()
    image = station.GetOutputPort("bmode_image").Eval(context)
    assert image.dtype == np.uint8 and image.shape == (32, 24)
    X_WImage = station.GetOutputPort("X_WImage").Eval(context)
    # pixel (col 0, row 0) lies on the probe face, half a pixel in from the -x_I end
    p00 = X_WImage @ np.array([0.0, 0.0, 0.0, 1.0])
    X_WI_meas = station.GetOutputPort("X_WI").Eval(context).GetAsMatrix4()
    p_I = np.linalg.inv(X_WI_meas) @ p00
    dx, dz = PROBE_WIDTH_M / 24, get_preset(scenario.imaging.preset).depth_m / 32
    assert p_I[0] == pytest.approx(-PROBE_WIDTH_M / 2 + 0.5 * dx, abs=1e-9)
    assert p_I[1] == pytest.approx(0.0, abs=1e-9)
    assert p_I[2] == pytest.approx(0.5 * dz, abs=1e-9)
    # one column and one row step are dx along x_I and dz along z_I
    p11 = np.linalg.inv(X_WI_meas) @ X_WImage @ np.array([1.0, 1.0, 0.0, 1.0])
    np.testing.assert_allclose(p11[:3] - p_I[:3], [dx, 0.0, dz], atol=1e-9)


def test_the_scenario_sets_the_synthesizers_contact_tolerance():
    from sonographer.diagrams.station import MakeAcquisitionStation
    from sonographer.imaging.bmode import BModeConfig

    scenario = load_scenario()
    scenario.imaging.enabled = True
    scenario.imaging.rows, scenario.imaging.cols = 16, 16
    assert scenario.imaging.contact_tolerance_mm == 3.0  # the gel-coupled default, in mm ...
    assert BModeConfig().contact_tolerance_m == pytest.approx(3e-3)  # ... equal to the B-mode model's
    scenario.imaging.contact_tolerance_mm = 2.5
    station = MakeAcquisitionStation(scenario)
    synthesizer = station.GetSubsystemByName("us_image_synthesizer")
    assert synthesizer.simulator.config.contact_tolerance_m == pytest.approx(0.0025)
