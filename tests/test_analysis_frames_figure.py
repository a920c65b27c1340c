"""sonographer reward frames (sonographer.models.frames_figure): a row of a demonstration's frames."""

import json

import cv2
import numpy as np
import pytest
from conftest import record_quick_demos

from sonographer.cli import main
from sonographer.errors import SonographerError
from sonographer.models.frames_figure import frames_figure, nearest_frames


def test_nearest_frames_by_time_and_from_the_end():
    t = np.array([10.0, 10.2, 10.4, 10.6])  # timestamps need not start at 0
    assert nearest_frames(t, [0.0, 0.25, 0.59, -1, -2]) == [0, 1, 3, 3, 2]
    with pytest.raises(SonographerError, match="counts frames from the end"):
        nearest_frames(t, [-5])
    with pytest.raises(SonographerError, match="give a whole number"):
        nearest_frames(t, [-1.5])


def test_tiles_are_the_frames_enlarged_with_a_caption_strip():
    frames = np.zeros((3, 4, 5), np.uint8)
    frames[1] = 200
    figure = frames_figure(frames, np.array([0.0, 0.1, 0.2]), [1, 0], scale=2)
    assert figure.shape == (4 * 2 + 28, 2 * (5 * 2 + 8))
    assert (figure[24:32, 4:14] == 200).all() and (figure[24:32, 22:32] == 0).all()


def test_the_command_writes_a_png_and_refuses_bad_times(tmp_path, capsys):
    folder = record_quick_demos(tmp_path / "demos", "vessel_seen", 3)
    demo = sorted(folder.glob("*.igs.mha"))[0]
    out, report = tmp_path / "row.png", tmp_path / "row.json"
    assert main(["reward", "frames", "--demo", str(demo), "--times", "0", "-1", "--out", str(out),
                 "--report", str(report)]) == 0
    image = cv2.imread(str(out), cv2.IMREAD_GRAYSCALE)
    assert image.shape == (128 * 2 + 28, 2 * (128 * 2 + 8))
    frames = json.loads(report.read_text())["frames"]
    assert frames[0]["index"] == 0 and frames[0]["time_s"] == 0.0 and frames[1]["time_s"] > 0.0
    assert main(["reward", "frames", "--demo", str(demo), "--times", "-100000", "--out", str(tmp_path / "x.png")]) == 2
    assert "counts frames from the end" in capsys.readouterr().err
    assert main(["reward", "frames", "--demo", str(demo), "--times", "0", "--out", str(tmp_path / "x.jpg")]) == 2
    assert ".png" in capsys.readouterr().err
    assert main(["reward", "frames", "--demo", str(demo), "--times", "-1.5", "--out", str(tmp_path / "x.png")]) == 2
    assert "give a whole number" in capsys.readouterr().err
    assert not (tmp_path / "x.png").exists()
