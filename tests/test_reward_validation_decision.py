"""scripts/reward_validation_decision.py: the pre-registered shipping rule computed from evaluation reports."""

import json
from pathlib import Path

import pytest
from conftest import load_script as load_conftest_script


def load_script():
    return load_conftest_script("reward_validation_decision")


def write_report(path: Path, spearman: float, last: float, count: int = 3, calibrated: bool = True) -> None:
    path.write_text(json.dumps({"calibrated": calibrated, "spearman": spearman, "last_frame_reward": last,
                                "demonstrations": [{}] * count}))


def test_the_rule_is_the_mean_over_sets_of_spearman_plus_last_frame(tmp_path, capsys):
    # candidate: (0.9 + 0.8 + 0.7 + 1.0) / 2 = 1.70; baseline: (0.95 + 0.9 + 0.8 + 0.8) / 2 = 1.725
    for name, (cs, cl, bs, bl) in {"a": (0.9, 0.8, 0.95, 0.9), "b": (0.7, 1.0, 0.8, 0.8)}.items():
        write_report(tmp_path / f"new.{name}.json", cs, cl)
        write_report(tmp_path / f"old.{name}.json", bs, bl)
    report = tmp_path / "decision.json"
    code = load_script().main(["--sets", "a", "b", "--candidate", f"new={tmp_path}/new.{{set}}.json",
                               "--baseline", f"old={tmp_path}/old.{{set}}.json", "--report", str(report)])
    assert code == 0
    decision = json.loads(report.read_text())
    assert decision["candidate"]["score"] == pytest.approx(1.70)
    assert decision["baseline"]["score"] == pytest.approx(1.725)
    assert decision["ship_candidate"] is False
    assert decision["candidate"]["sets"]["b"]["count"] == 3
    assert capsys.readouterr().out.strip().endswith("ship old")


def test_a_missing_or_uncalibrated_report_and_an_existing_output_are_refused(tmp_path, capsys):
    module = load_script()
    write_report(tmp_path / "new.a.json", 0.9, 0.9)
    write_report(tmp_path / "old.a.json", 0.9, 0.9, calibrated=False)
    args = ["--candidate", f"new={tmp_path}/new.{{set}}.json", "--baseline", f"old={tmp_path}/old.{{set}}.json"]
    assert module.main(["--sets", "a", "b", *args]) == 2
    assert "no evaluation report" in capsys.readouterr().err
    assert module.main(["--sets", "a", *args]) == 2
    assert "not calibrated" in capsys.readouterr().err
    write_report(tmp_path / "old.a.json", 0.9, 0.9)
    existing = tmp_path / "decision.json"
    existing.write_text("keep me")
    assert module.main(["--sets", "a", *args, "--report", str(existing)]) == 2
    assert existing.read_text() == "keep me"
    assert module.main(["--sets", "a", "--candidate", "new.json", "--baseline", args[3]]) == 2
    assert "NAME=PATTERN" in capsys.readouterr().err
