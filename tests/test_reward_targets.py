"""scripts/reward_targets.py: issue 5's targets counted from evaluation reports."""

import json

import pytest
from conftest import load_script as load_conftest_script
from test_reward_validation_decision import write_report


def load_script():
    return load_conftest_script("reward_targets")


def test_seen_and_unseen_sets_are_held_to_their_own_targets(tmp_path, capsys):
    write_report(tmp_path / "seen.json", 0.899, 0.95)      # Spearman just short of 0.9
    write_report(tmp_path / "unseen.json", 0.81, 0.9, count=10)  # 0.81 meets the unseen 0.8; 0.9 is met
    report = tmp_path / "targets.json"
    code = load_script().main(["--set", f"kidney:seen={tmp_path}/seen.json",
                               "--set", f"kidney:unseen={tmp_path}/unseen.json", "--report", str(report)])
    assert code == 0
    result = json.loads(report.read_text())
    assert (result["targets_met"], result["targets_checked"]) == (3, 4)
    seen, unseen = result["sets"]
    assert seen["met"] == {"spearman": False, "last_frame_reward": True}
    assert unseen["met"] == {"spearman": True, "last_frame_reward": True} and unseen["count"] == 10
    out = capsys.readouterr().out
    assert "| kidney | seen | 3 | **0.899** | 0.950 |" in out and "3 of 4 targets met" in out


def test_reports_joined_by_commas_are_pooled_by_demonstration_count(tmp_path):
    write_report(tmp_path / "a.json", 0.95, 0.80, count=10)
    write_report(tmp_path / "b.json", 0.85, 0.95, count=30)
    result = load_script().check_targets([load_script().parse_set(f"heart:seen={tmp_path}/a.json,{tmp_path}/b.json")])
    (row,) = result["sets"]
    assert row["count"] == 40
    assert row["spearman"] == pytest.approx((10 * 0.95 + 30 * 0.85) / 40)          # 0.875: short of 0.9
    assert row["last_frame_reward"] == pytest.approx((10 * 0.80 + 30 * 0.95) / 40)  # 0.9125: met
    assert row["met"] == {"spearman": False, "last_frame_reward": True}


@pytest.mark.parametrize("text, message", [
    ("vessel=r.json", "ANATOMY:KIND=REPORT"),
    ("vessel:seen=a.json,", "ANATOMY:KIND=REPORT"),
    ("vessel:test=r.json", "KIND must be one of seen, unseen"),
    ("vessel:seen=missing.json", "missing.json"),
])
def test_bad_sets_give_one_line_errors(tmp_path, capsys, monkeypatch, text, message):
    monkeypatch.chdir(tmp_path)
    assert load_script().main(["--set", text]) == 2
    err = capsys.readouterr().err
    assert err.startswith("reward_targets: error:") and message in err


def test_an_uncalibrated_report_and_an_existing_output_are_refused(tmp_path, capsys):
    write_report(tmp_path / "raw.json", 0.95, 0.95, calibrated=False)
    write_report(tmp_path / "ok.json", 0.95, 0.95)
    (tmp_path / "taken.json").write_text("{}")
    assert load_script().main(["--set", f"vessel:seen={tmp_path}/raw.json"]) == 2
    assert "not calibrated" in capsys.readouterr().err
    assert load_script().main(["--set", f"vessel:seen={tmp_path}/ok.json", "--report", str(tmp_path / "taken.json")]) == 2
    assert "exists" in capsys.readouterr().err and (tmp_path / "taken.json").read_text() == "{}"
