"""sonographer reward contact-split (sonographer.models.contact_split): Spearman over the frames without
partial contact loss."""

import json
from types import SimpleNamespace

import numpy as np
import pytest
from conftest import record_quick_demos

from sonographer.cli import main
from sonographer.errors import SonographerError
from sonographer.models.contact_split import contact_split


def test_frames_with_contact_loss_are_left_out_of_the_second_spearman():
    """Five frames, reward rising with 1 - D except frame 1, which is dark at one edge and scored low: all
    frames give Spearman 0.9 (rank differences [1, -1, 0, 0, 0]: 1 - 6 * 2 / 120), the other four rank
    perfectly."""
    frames = np.full((5, 4, 8), 50, np.uint8)
    frames[1, :, :6] = 0
    report = {"demonstrations": [{"name": "d", "spearman": 0.9, "frame_index": [0, 1, 2, 3, 4],
                                  "reward": [0.1, 0.0, 0.5, 0.7, 0.9], "reference": [0.1, 0.5, 0.6, 0.8, 0.9]}]}
    result = contact_split(report, {"d": SimpleNamespace(frames=frames)}, max_black_columns=5)
    row = result["demonstrations"][0]
    assert row["spearman_full_contact"] == pytest.approx(1.0)
    assert row["contact_loss_fraction"] == pytest.approx(0.2)
    assert result["contact_loss_fraction"] == pytest.approx(0.2)
    assert contact_split(report, {"d": SimpleNamespace(frames=frames)}, 6)["demonstrations"][0][
        "spearman_full_contact"] == pytest.approx(0.9)  # six black columns are tolerated: every frame counts
    with pytest.raises(SonographerError, match="not in the given demonstrations"):
        contact_split(report, {}, 5)
    with pytest.raises(SonographerError, match="beyond its 3 frames"):
        contact_split(report, {"d": SimpleNamespace(frames=frames[:3])}, 5)


def test_the_command_reads_an_evaluation_report_and_its_recordings(tmp_path, capsys):
    from sonographer.models.datasets import load_demonstrations
    from sonographer.models.evaluation import evaluate_demonstrations

    demos = load_demonstrations([record_quick_demos(tmp_path / "demos", "vessel_seen", 3)])
    report = evaluate_demonstrations(lambda images: images.mean(axis=(1, 2)) / 255.0, demos)
    (tmp_path / "eval.json").write_text(json.dumps(report))
    out = tmp_path / "split.json"
    args = ["reward", "contact-split", "--evaluation", str(tmp_path / "eval.json"), "--demos", str(tmp_path / "demos")]
    assert main([*args, "--report", str(out)]) == 0
    written = json.loads(out.read_text())
    assert [r["spearman"] for r in written["demonstrations"]] == pytest.approx(
        [r["spearman"] for r in report["demonstrations"]])
    assert written["max_black_columns"] == 5
    assert "full-contact frames only" in capsys.readouterr().out
    assert main([*args, "--report", str(tmp_path / "eval.json")]) == 2  # never overwrites its input
    assert "also an input" in capsys.readouterr().err
    assert main([*args, "--max-black-columns", "-1"]) == 2
    assert ">= 0" in capsys.readouterr().err
    (tmp_path / "bad.json").write_text("{")
    assert main(["reward", "contact-split", "--evaluation", str(tmp_path / "bad.json"), "--demos",
                 str(tmp_path / "demos")]) == 2
    assert "cannot read the evaluation report" in capsys.readouterr().err
