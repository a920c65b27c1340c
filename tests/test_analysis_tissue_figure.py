"""sonographer reward tissue-figure (sonographer.models.tissue_figure): last-frame reward against a
structure's share of the last frame."""

import json
import math

import pytest

from sonographer.cli import main
from sonographer.models.tissue_figure import rank_correlation


def write_end_frames(path, fractions, rewards, across=True):
    report = {"tissue": "sinus", "demonstrations": [{"name": f"d{k}", "tissue_fraction": f, "station_last": r}
                                                    for k, (f, r) in enumerate(zip(fractions, rewards))]}
    if across:
        report["standard_across_plane"] = {"offsets_mm": [-0.5, 0.0, 0.5], "rewards": [1.0, 1.0, 0.85],
                                           "raw_rewards": [0.9, 0.9, 0.8], "tissue_fraction": [0.02, 0.01, 0.0]}
    path.write_text(json.dumps(report))


def test_rank_correlation_hand_computed():
    assert rank_correlation([0.0, 0.1, 0.2], [0.5, 0.7, 0.9]) == pytest.approx(1.0)
    assert rank_correlation([0.0, 0.1, 0.2], [0.9, 0.7, 0.5]) == pytest.approx(-1.0)
    assert math.isnan(rank_correlation([0.0, 0.0, 0.0], [0.9, 0.7, 0.5]))  # a constant: undefined


def test_a_figure_and_its_report_are_written(tmp_path, capsys):
    write_end_frames(tmp_path / "a.json", [0.0, 0.004, 0.02], [0.8, 0.88, 0.97])
    write_end_frames(tmp_path / "b.json", [0.03, 0.02, 0.025], [1.0, 0.97, 0.99], across=False)
    out, report = tmp_path / "fig.png", tmp_path / "fig.json"
    assert main(["reward", "tissue-figure", "--end-frames", f"unseen={tmp_path}/a.json", "--end-frames",
                 f"seen={tmp_path}/b.json", "--out", str(out), "--report", str(report)]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and out.stat().st_size > 10_000
    labels = json.loads(report.read_text())["labels"]
    assert labels["unseen"]["rank_correlation"] == pytest.approx(1.0)
    assert labels["seen"]["rank_correlation"] == pytest.approx(1.0)  # ranks 3 1 2 for both
    assert labels["unseen"]["median_tissue_fraction"] == pytest.approx(0.004)
    assert "wrote" in capsys.readouterr().out
    assert main(["reward", "tissue-figure", "--end-frames", f"a={tmp_path}/a.json", "--out", str(tmp_path / "g.png"),
                 "--report", str(tmp_path / "a.json")]) == 2
    assert "also an input" in capsys.readouterr().err
    assert main(["reward", "tissue-figure", "--end-frames", f"a={tmp_path}/a.json",
                 "--out", str(tmp_path / "f.jpg")]) == 2
    assert ".png, .pdf or .svg" in capsys.readouterr().err


@pytest.mark.parametrize("text, message", [("a.json", "LABEL=REPORT"), ("x=missing.json", "missing.json"),
                                           ("x=plain.json", "no tissue_fraction")])
def test_bad_reports_give_one_line_errors(tmp_path, capsys, monkeypatch, text, message):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "plain.json").write_text(json.dumps({"demonstrations": [{"station_last": 0.9}]}))
    assert main(["reward", "tissue-figure", "--end-frames", text, "--out", "f.png"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("sonographer: error:") and message in err
    assert not (tmp_path / "f.png").exists()
