"""``sonographer scan`` placement flags, the per-anatomy built-in scenarios and the one placement path
shared with the experiment trials."""

import argparse
import math

import numpy as np
import pytest

from sonographer.cli import build_parser, main


def _one_line_error(capsys, argv, fragment):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert err[0].startswith("sonographer: error:") and fragment in err[0], err[0]


def test_placement_flags_parse():
    args = build_parser().parse_args(["scan", "--phantom", "kidney_seen", "--yaw-deg", "30", "--x-mm", "600",
                                      "--y-mm", "-25.5"])
    assert (args.phantom, args.yaw_deg, args.x_mm, args.y_mm) == ("kidney_seen", 30.0, 600.0, -25.5)
    plain = build_parser().parse_args(["scan"])
    assert (plain.phantom, plain.yaw_deg, plain.x_mm, plain.y_mm) == (None, None, None, None)


@pytest.mark.parametrize("flags, fragment", [
    (["--yaw-deg", "nan"], "--yaw-deg nan must be a finite number"),
    (["--yaw-deg", "200"], "--yaw-deg 200 must be in [-180, 180] deg"),
    (["--x-mm", "inf"], "--x-mm inf must be a finite number"),
    (["--x-mm", "1500"], "--x-mm 1500 must be in [-300, 1000] mm"),
    (["--y-mm", "-700"], "--y-mm -700 must be in [-600, 600] mm"),
    (["--phantom", "liver_seen"], "unknown phantom 'liver_seen'"),
    (["--scenario", "lung"], "unknown scenario 'lung'"),
])
def test_bad_placement_is_one_line_and_exit_2(capsys, tmp_path, flags, fragment):
    out = tmp_path / "out"
    _one_line_error(capsys, ["scan", *flags, "--out", str(out)], fragment)
    assert not out.exists()


def test_scan_scenario_places_the_phantom_with_its_anatomys_preset():
    from sonographer.cli.scan import scan_scenario

    args = argparse.Namespace(scenario="default", phantom="kidney_seen", yaw_deg=30.0, x_mm=None, y_mm=-40.0,
                              strategy=None, seed=None)
    scenario = scan_scenario(args)
    p = scenario.phantom
    assert (p.name, p.yaw_deg, p.x_mm, p.y_mm) == ("kidney_seen", 30.0, 550.0, -40.0)
    assert scenario.imaging.preset == "exvivo"  # the default scenario's vessel preset is replaced
    keep = scan_scenario(argparse.Namespace(scenario="default", phantom=None, yaw_deg=None, x_mm=None, y_mm=None,
                                            strategy=None, seed=None))
    assert (keep.phantom.name, keep.phantom.yaw_deg, keep.imaging.preset) == ("vessel_seen", 0.0, "vascular")


def test_placement_moves_the_phantom_frame_in_the_world():
    from sonographer.diagrams.station import phantom_pose_in_world
    from sonographer.planning.scan_setup import place_phantom
    from sonographer.scenario import load_scenario

    base = load_scenario()
    placed = place_phantom(base, "heart_seen", yaw_deg=90.0, x_mm=600.0, y_mm=50.0)
    assert base.phantom.name == "vessel_seen" and base.phantom.yaw_deg == 0.0  # the input is not changed
    X_WPh = phantom_pose_in_world(placed)
    np.testing.assert_allclose(X_WPh[:2, 3], [0.6, 0.05], atol=1e-12)
    np.testing.assert_allclose(X_WPh[:3, 0], [0.0, 1.0, 0.0], atol=1e-12)  # x_Ph turned onto +y_W


@pytest.mark.parametrize("name, phantom, preset", [("vessel", "vessel_seen", "vascular"),
                                                   ("kidney", "kidney_seen", "exvivo"),
                                                   ("heart", "heart_seen", "exvivo")])
def test_builtin_scenario_per_anatomy_loads(name, phantom, preset):
    from sonographer.imaging.phantoms import get_phantom
    from sonographer.scenario import builtin_scenarios, load_scenario, resolve_scenario_path

    assert name in builtin_scenarios()
    assert resolve_scenario_path(name).name == f"{name}.yaml"
    scenario = load_scenario(name)
    assert scenario.phantom.name == phantom and get_phantom(phantom).kind == name
    assert scenario.imaging.preset == preset and scenario.imaging.enabled


def _shape_scorer():
    """A stand-in reward model of 64 x 64 images, without a checkpoint (the Diagram is built, never run)."""
    from sonographer.models.scoring import RewardScorer

    class ShapeScorer(RewardScorer):
        def __init__(self):  # no checkpoint: skip RewardScorer.__init__
            self.image_shape = (64, 64)

        def score(self, images):
            return np.zeros(len(np.atleast_3d(images)))

    return ShapeScorer()


def _leaves(diagram):
    from pydrake.systems.framework import Diagram

    out = []
    for system in diagram.GetSystems():
        out += _leaves(system) if isinstance(system, Diagram) else [system]
    return out


def test_graphviz_source_names_every_leaf_system_of_the_acquisition_diagram():
    from sonographer.cli.diagram import FULL_DEPTH, leaf_system_names
    from sonographer.diagrams.acquisition import MakeAcquisitionDiagram
    from sonographer.scenario import load_scenario

    scenario = load_scenario()
    scenario.imaging.rows = scenario.imaging.cols = 64
    diagram, _ = MakeAcquisitionDiagram(scenario, _shape_scorer())
    text = diagram.GetGraphvizString(max_depth=FULL_DEPTH)
    leaves = [s.get_name() for s in _leaves(diagram)]
    assert leaf_system_names(diagram) == leaves
    for name in ("sweep_recorder", "coarse_planner", "reward", "supervisor", "us_image_synthesizer", "plant",
                 "controller", "phase_logger"):
        assert name in leaves, name
    missing = [name for name in leaves if name not in text]
    assert not missing, missing
    shallow = diagram.GetGraphvizString(max_depth=1)
    assert "us_image_synthesizer" not in shallow  # depth 1 draws the station as one block


def test_diagram_command_writes_the_acquisition_dot_source(tmp_path, capsys):
    import json

    out, report = tmp_path / "acquisition.dot", tmp_path / "r.json"
    assert main(["diagram", "--acquisition", "--out", str(out), "--report", str(report)]) == 0
    text = out.read_text()
    data = json.loads(report.read_text())
    assert data["format"] == "dot" and "supervisor" in data["leaf_systems"]
    assert all(name in text for name in data["leaf_systems"])
    assert "leaf systems in the acquisition Diagram" in capsys.readouterr().err


def test_diagram_without_dot_writes_the_source_and_says_so(tmp_path, capsys, monkeypatch):
    from sonographer.cli import diagram

    monkeypatch.setattr(diagram.shutil, "which", lambda name: None)
    written, fmt = diagram.render("digraph {}", tmp_path / "d.png")
    assert (written, fmt) == (tmp_path / "d.dot", "dot") and written.read_text() == "digraph {}"
    assert not (tmp_path / "d.png").exists()
    assert "Graphviz 'dot' not found" in capsys.readouterr().err


def test_diagram_model_flag_needs_acquisition(capsys, tmp_path):
    _one_line_error(capsys, ["diagram", "--model", "m.pt", "--out", str(tmp_path / "d.dot")], "--acquisition")


def test_camera_frames_the_phantom_and_turns_with_it():
    from sonographer.cli._meshcat import phantom_camera_pose
    from sonographer.geometry import rot_z

    size = np.array([0.12, 0.10, 0.06])
    X_WPh = np.eye(4)
    X_WPh[:3, 3] = [0.55, 0.0, 0.1]
    p_WC, p_WT = phantom_camera_pose(X_WPh, size)
    np.testing.assert_allclose(p_WT[:2], [0.55, 0.0])
    assert X_WPh[2, 3] - size[2] < p_WT[2] < X_WPh[2, 3] + 0.1  # between the phantom's bottom and the probe
    view = p_WC - p_WT
    assert view[2] > 0 and view[0] > 0  # from above, on the far side from the robot
    # The whole phantom fits in the 75 deg field of view at that distance, with a margin.
    half = math.degrees(math.atan(0.5 * np.linalg.norm([*size[:2], size[2] + 0.1]) / np.linalg.norm(view)))
    assert half < 37.5
    X_turned = X_WPh.copy()
    X_turned[:3, :3] = rot_z(math.radians(90.0))
    p_WC2, p_WT2 = phantom_camera_pose(X_turned, size)
    np.testing.assert_allclose(p_WC2 - p_WT2, rot_z(math.radians(90.0)) @ view, atol=1e-12)
