"""sonographer reward end-frames (sonographer.models.end_frames): re-planned end poses scored beside the
recorded last frames."""

import json

import numpy as np
import pytest
from conftest import record_quick_demos

from sonographer.cli import main
from sonographer.errors import SonographerError
from sonographer.geometry import make_transform, rot_x, rot_z
from sonographer.models.end_frames import EndFrameConfig, moved_along_axis, moved_along_beam, pose_offset
from sonographer.models.scoring import default_checkpoint


def test_a_kinematic_recording_scores_its_last_frame_like_the_replanned_end_pose(tmp_path, capsys):
    """In a kinematic recording the last frame is the simulator's image at the plan's end pose, so the two
    scores must agree: a wrong seed, expert or pose would make them differ."""
    record_quick_demos(tmp_path / "demos", "kidney_seen", 7, off_target=(1,))
    report = tmp_path / "end.json"
    assert main(["reward", "end-frames", "--model", str(default_checkpoint("kidney")), "--demos",
                 str(tmp_path / "demos"), "--along-beam-mm", "-5", "0", "--speckle-seeds", "2",
                 "--across-plane-mm", "0", "15", "--tissue", "sinus", "--report", str(report)]) == 0
    written = json.loads(report.read_text())
    rows = written["demonstrations"]
    assert written["tissue"] == "sinus"
    assert [r["name"] for r in rows] == ["kidney_seen_00", "kidney_seen_01"]
    for r in rows:
        assert r["station_last"] == pytest.approx(r["kinematic_end"], abs=1e-6)
        assert r["at_recorded"] == pytest.approx(r["station_last"], abs=1e-6)  # the recorded pose re-rendered
        assert r["along_beam"]["offsets_mm"] == [-5.0, 0.0]
        assert r["along_beam"]["rewards"][1] == pytest.approx(r["at_recorded"], abs=1e-6)
    # 5 mm up, the face is lifted 4 mm off the surface (recorded 1 mm pressed), beyond the 3 mm gel
    # bridge: no contact, a dark image, which scores below the on-target end frame
    assert rows[0]["along_beam"]["rewards"][0] < rows[0]["at_recorded"] - 0.3
    assert rows[0]["kinematic_standard"] == rows[1]["kinematic_standard"]
    speckle = rows[0]["other_speckle"]
    assert speckle["seeds"] == [1, 2] and len(speckle["rewards"]) == 2
    assert speckle["rewards"][0] != speckle["rewards"][1]  # other scatterers, other images, other scores
    assert speckle["mean"] == pytest.approx(np.mean(speckle["rewards"]))
    assert rows[1]["kinematic_end"] < rows[0]["kinematic_end"]  # the planted off-target end scores lower
    assert "kidney_seen_01" in capsys.readouterr().out
    assert "station_vs_plan_mm" not in rows[0]  # kinematic poses are the plan's own
    across = written["standard_across_plane"]
    assert across["offsets_mm"] == [0.0, 15.0]
    assert across["rewards"][0] == pytest.approx(rows[0]["kinematic_standard"], abs=1e-6)  # the same image
    assert across["rewards"][1] < across["rewards"][0] - 0.1  # 15 mm out of plane: beside the kidney
    assert all(0.0 <= v <= 1.0 for v in across["raw_rewards"])
    # the standard plane cuts kidney_seen's sinus; 15 mm out of plane there is no kidney at all
    assert across["tissue_fraction"][0] > 0.0 and across["tissue_fraction"][1] == 0.0
    assert rows[0]["tissue_fraction"] > 0.0 and rows[1]["tissue_fraction"] == 0.0  # off target: beside it
    # the planted off-target demonstration's plan ends far from the standard pose, the normal one near it
    assert np.linalg.norm(rows[1]["plan_vs_standard_mm"]) > 5 * np.linalg.norm(rows[0]["plan_vs_standard_mm"])
    assert np.linalg.norm(rows[0]["plan_vs_standard_mm"]) < 3.0 and rows[0]["plan_vs_standard_deg"] < 5.0
    # an unknown tissue of the same recording is a one-line error
    assert main(["reward", "end-frames", "--model", str(default_checkpoint("kidney")), "--demos",
                 str(tmp_path / "demos"), "--tissue", "liver"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("sonographer: error:") and "no tissue 'liver'" in err and "sinus" in err


def test_pose_offset_hand_computed():
    """A recorded pose 1 mm along the planned beam axis and turned 2 deg about it, phantom moved in W."""
    X_PhI = make_transform(rot_x(0.3), [0.01, -0.02, -0.001])
    X_WPh = make_transform(rot_z(0.7), [0.5, 0.1, 0.2])
    X_IplanIrec = make_transform(rot_z(np.deg2rad(2.0)), [0.0, 0.0, 0.001])
    offset_mm, angle_deg = pose_offset(X_PhI, X_WPh, X_WPh @ X_PhI @ X_IplanIrec)
    np.testing.assert_allclose(offset_mm, [0.0, 0.0, 1.0], atol=1e-9)
    assert angle_deg == pytest.approx(2.0)


def test_moved_along_axis_translates_along_the_pose_own_y_axis():
    X = make_transform(rot_z(np.pi / 2), [0.01, 0.02, 0.03])  # y_I along -x_Ph
    np.testing.assert_allclose(moved_along_axis(X, 1, 0.001)[:3, 3], [0.009, 0.02, 0.03], atol=1e-12)


def test_moved_along_beam_translates_along_the_pose_own_z_axis():
    X = make_transform(rot_x(np.pi / 2), [0.01, 0.02, 0.03])  # z_I along -y_Ph
    moved = moved_along_beam(X, 0.002)
    np.testing.assert_allclose(moved[:3, 3], [0.01, 0.018, 0.03], atol=1e-12)
    np.testing.assert_array_equal(moved[:3, :3], X[:3, :3])
    assert X[1, 3] == 0.02  # the input is not modified


@pytest.mark.parametrize("kwargs, message", [({"along_beam_mm": [float("nan")]}, "finite"),
                                             ({"along_beam_mm": [25.0]}, "within"),
                                             ({"across_plane_mm": [float("inf")]}, "across-plane-mm"),
                                             ({"speckle_seeds": -1}, ">= 0")])
def test_bad_settings_are_refused(kwargs, message):
    with pytest.raises(SonographerError, match=message):
        EndFrameConfig(**kwargs)


@pytest.mark.parametrize("flags, message", [(["--along-beam-mm", "25"], "within"),
                                            (["--speckle-seeds", "-1"], ">= 0")])
def test_bad_options_are_one_line_errors(flags, message, capsys):
    assert main(["reward", "end-frames", "--model", "m.pt", "--demos", "d", *flags]) == 2
    err = capsys.readouterr().err
    assert err.startswith("sonographer: error:") and message in err


def test_a_folder_without_demos_json_is_a_one_line_error(tmp_path, capsys):
    assert main(["reward", "end-frames", "--model", str(default_checkpoint("kidney")), "--demos", str(tmp_path)]) == 2
    assert "demos.json not found" in capsys.readouterr().err


def test_a_demos_json_of_another_kind_is_a_one_line_error(tmp_path, capsys):
    (tmp_path / "demos.json").write_text('{"something": "else"}')
    assert main(["reward", "end-frames", "--model", str(default_checkpoint("kidney")), "--demos", str(tmp_path)]) == 2
    assert "is not a recording listing" in capsys.readouterr().err
