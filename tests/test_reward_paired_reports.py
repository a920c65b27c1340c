"""scripts/reward_paired_reports.py: per-set and pooled paired differences of two models' reports."""

import json
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))
import reward_paired_reports  # noqa: E402


def _report(path, rows):
    path.write_text(json.dumps({"demonstrations": [
        {"name": n, "phantom": "p", "spearman": s, "last_frame_reward": r} for n, s, r in rows]}))
    return str(path)


def test_sets_are_paired_on_their_own_and_pooled_with_prefixed_names(tmp_path, capsys):
    # the same names in both sets: pooling must not merge kidney_00 of set a with kidney_00 of set b
    a1 = _report(tmp_path / "a1.json", [("k_00", 0.9, 0.80), ("k_01", 0.8, 0.90)])
    a2 = _report(tmp_path / "a2.json", [("k_00", 0.7, 0.85), ("k_01", 0.6, 0.95)])
    b1 = _report(tmp_path / "b1.json", [("k_00", 0.7, 0.90)])
    b2 = _report(tmp_path / "b2.json", [("k_00", 0.7, 0.80)])
    report = tmp_path / "paired.json"
    assert reward_paired_reports.main(["--set", f"a={a1},{a2}", "--set", f"b={b1},{b2}", "--names", "old", "new",
                                       "--report", str(report)]) == 0
    out = json.loads(report.read_text())
    assert out["sets"]["a"]["spearman"]["mean_difference"] == pytest.approx(-0.2)
    assert out["sets"]["a"]["last_frame_reward"]["mean_difference"] == pytest.approx(0.05)
    assert out["sets"]["b"]["last_frame_reward"]["mean_difference"] == pytest.approx(-0.1)
    pooled = out["pooled"]["last_frame_reward"]
    assert pooled["count"] == 3 and pooled["second_higher"] == 2
    assert pooled["mean_difference"] == pytest.approx((0.05 + 0.05 - 0.1) / 3)
    assert {r["name"] for r in out["demonstrations"]} == {"a/k_00", "a/k_01", "b/k_00"}
    assert "new minus old" in capsys.readouterr().out
    # never overwritten; a malformed set or mismatched demonstrations are clear errors
    assert reward_paired_reports.main(["--set", f"a={a1},{a2}", "--report", str(report)]) == 2
    assert "exists" in capsys.readouterr().err
    assert reward_paired_reports.main(["--set", f"a={a1}"]) == 2
    assert "LABEL=FIRST,SECOND" in capsys.readouterr().err
    assert reward_paired_reports.main(["--set", f"a={a1},{b1}"]) == 2
    assert "not on the same demonstrations" in capsys.readouterr().err
