"""sonographer experiment-compare (sonographer.planning.paired_trials): trials of two runs paired by seed."""

import json

import pytest

from sonographer.cli import main


def trial(anatomy, yaw, k, e_d, e_r, seed=None, status="done"):
    return {"anatomy": anatomy, "phantom_yaw_deg": yaw, "trial": k, "seed": 100 + k if seed is None else seed,
            "status": status, "e_d_mm": e_d, "e_r_deg": e_r}


def test_paired_differences_hand_computed(tmp_path, capsys):
    first = [trial("heart_seen", 0.0, 0, 1.0, 2.0), trial("heart_seen", 0.0, 1, 2.0, 1.0),
             trial("vessel_seen", 0.0, 0, 0.5, 0.1), trial("vessel_seen", 90.0, 0, 0.7, 0.1),
             trial("vessel_seen", 90.0, 1, 0.7, 0.1, status="failed")]
    second = [trial("heart_seen", 0.0, 0, 1.5, 2.0), trial("heart_seen", 0.0, 1, 1.0, 3.0),
              trial("vessel_seen", 0.0, 0, 0.5, 0.1), trial("vessel_seen", 90.0, 0, 0.7, 0.1, seed=7)]
    (tmp_path / "a.json").write_text(json.dumps({"trials": first}))
    (tmp_path / "b.partial.jsonl").write_text("\n".join(json.dumps(t) for t in second) + "\n")
    report = tmp_path / "paired.json"
    assert main(["experiment-compare", str(tmp_path / "a.json"), str(tmp_path / "b.partial.jsonl"),
                 "--report", str(report)]) == 0
    result = json.loads(report.read_text())
    heart = result["anatomies"]["heart_seen"]
    # differences +0.5 and -1.0 mm: mean -0.25, s.e. sqrt(((0.75)^2 + (0.75)^2) / 1 / 2) = 0.75
    assert heart["e_d_mm_difference"]["mean"] == pytest.approx(-0.25)
    assert heart["e_d_mm_difference"]["sem"] == pytest.approx(0.75)
    assert heart["e_r_deg_difference"]["mean"] == pytest.approx(1.0) and heart["identical"] == 0
    vessel = result["anatomies"]["vessel_seen"]
    assert vessel["paired"] == 1 and vessel["identical"] == 1  # the 90 deg trial has another seed: unpaired
    assert result["overall"]["paired"] == 3
    # the failed trial is neither paired nor listed; the 90 deg trial with another seed is on both lists
    assert [t["seed"] for t in result["only_in_first"]] == [100] and result["only_in_second"][0]["seed"] == 7
    out = capsys.readouterr().out
    assert "only in first: 1 trials" in out and out.count("paired") == 3


def test_unmatched_runs_and_bad_files_give_one_line_errors(tmp_path, capsys):
    (tmp_path / "a.json").write_text(json.dumps({"trials": [trial("heart_seen", 0.0, 0, 1.0, 2.0)]}))
    (tmp_path / "b.json").write_text(json.dumps({"trials": [trial("heart_seen", 0.0, 0, 1.0, 2.0, seed=5)]}))
    (tmp_path / "c.json").write_text(json.dumps({"trials": [{"anatomy": "heart_seen"}]}))
    (tmp_path / "d.json").write_text("{}")
    for other, message in (("b.json", "share no trial"), ("c.json", "lacks"), ("d.json", "no trials list"),
                           ("missing.json", "cannot read")):
        assert main(["experiment-compare", str(tmp_path / "a.json"), str(tmp_path / other)]) == 2
        err = capsys.readouterr().err
        assert err.startswith("sonographer: error:") and message in err
    assert main(["experiment-compare", str(tmp_path / "a.json"), str(tmp_path / "a.json"),
                 "--report", str(tmp_path / "a.json")]) == 2
    assert "also an input" in capsys.readouterr().err
