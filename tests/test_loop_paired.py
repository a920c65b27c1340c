"""scripts/loop_paired.py: trials of two experiment runs paired by their seeds."""

import json

import pytest
from conftest import load_script as load_conftest_script


def load_script():
    return load_conftest_script("loop_paired")


def trial(anatomy, yaw, k, e_d, e_r, seed=None, status="done"):
    return {"anatomy": anatomy, "phantom_yaw_deg": yaw, "trial": k, "seed": 100 + k if seed is None else seed,
            "status": status, "e_d_mm": e_d, "e_r_deg": e_r}


def test_paired_differences_hand_computed(tmp_path, capsys):
    first = [trial("heart_seen", 0.0, 0, 1.0, 2.0), trial("heart_seen", 0.0, 1, 2.0, 1.0),
             trial("vessel_seen", 0.0, 0, 0.5, 0.1), trial("vessel_seen", 90.0, 0, 0.7, 0.1)]
    second = [trial("heart_seen", 0.0, 0, 1.5, 2.0), trial("heart_seen", 0.0, 1, 1.0, 3.0),
              trial("vessel_seen", 0.0, 0, 0.5, 0.1), trial("vessel_seen", 90.0, 0, 0.7, 0.1, seed=7)]
    (tmp_path / "a.json").write_text(json.dumps({"trials": first}))
    (tmp_path / "b.partial.jsonl").write_text("\n".join(json.dumps(t) for t in second) + "\n")
    report = tmp_path / "paired.json"
    assert load_script().main([str(tmp_path / "a.json"), str(tmp_path / "b.partial.jsonl"),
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
    assert [t["seed"] for t in result["only_in_first"]] == [100] and result["only_in_second"][0]["seed"] == 7
    out = capsys.readouterr().out
    assert "only in first: 1 trials" in out and out.count("paired") == 3


def test_unmatched_runs_and_bad_files_give_one_line_errors(tmp_path, capsys):
    (tmp_path / "a.json").write_text(json.dumps({"trials": [trial("heart_seen", 0.0, 0, 1.0, 2.0)]}))
    (tmp_path / "b.json").write_text(json.dumps({"trials": [trial("heart_seen", 0.0, 0, 1.0, 2.0, seed=5)]}))
    (tmp_path / "c.json").write_text(json.dumps({"trials": [{"anatomy": "heart_seen"}]}))
    module = load_script()
    assert module.main([str(tmp_path / "a.json"), str(tmp_path / "b.json")]) == 2
    assert "share no trial" in capsys.readouterr().err
    assert module.main([str(tmp_path / "a.json"), str(tmp_path / "c.json")]) == 2
    assert "lacks" in capsys.readouterr().err
    assert module.main([str(tmp_path / "a.json"), str(tmp_path / "missing.json")]) == 2
    assert capsys.readouterr().err.startswith("loop_paired: error:")
