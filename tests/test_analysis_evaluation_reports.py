"""sonographer reward targets / paired / table (sonographer.models.evaluation_reports): summaries of saved
evaluation reports."""

import json
from pathlib import Path

import pytest

from sonographer.cli import main
from sonographer.errors import SonographerError
from sonographer.models.evaluation_reports import check_targets, parse_target_set, table_markdown, table_row


def write_report(path: Path, spearman: float, last: float, count: int = 3, calibrated: bool = True,
                 rows=None) -> str:
    demos = rows if rows is not None else [{"name": f"d{k}", "phantom": "p", "spearman": spearman,
                                            "last_frame_reward": last} for k in range(count)]
    path.write_text(json.dumps({"model": "m.pt", "calibrated": calibrated, "spearman": spearman,
                                "last_frame_reward": last, "demonstrations": demos}))
    return str(path)


# ---------------------------------------------------------------------------------------------- targets


def test_seen_and_unseen_sets_are_held_to_their_own_targets(tmp_path, capsys):
    write_report(tmp_path / "seen.json", 0.899, 0.95)      # Spearman just short of 0.9
    write_report(tmp_path / "unseen.json", 0.81, 0.9, count=10)  # 0.81 meets the unseen 0.8; 0.9 is met
    report = tmp_path / "targets.json"
    assert main(["reward", "targets", "--set", f"kidney:seen={tmp_path}/seen.json",
                 "--set", f"kidney:unseen={tmp_path}/unseen.json", "--report", str(report)]) == 0
    result = json.loads(report.read_text())
    assert (result["targets_met"], result["targets_checked"]) == (3, 4)
    seen, unseen = result["sets"]
    assert seen["met"] == {"spearman": False, "last_frame_reward": True}
    assert unseen["met"] == {"spearman": True, "last_frame_reward": True} and unseen["count"] == 10
    out = capsys.readouterr().out
    assert "| kidney | seen | 3 | **0.899** | 0.950 |" in out and "3 of 4 targets met" in out
    # other targets: a seen Spearman target of 0.85 is met by 0.899
    assert main(["reward", "targets", "--set", f"kidney:seen={tmp_path}/seen.json", "--seen-targets", "0.85", "0.96",
                 "--report", str(report)]) == 0
    (row,) = json.loads(report.read_text())["sets"]
    assert row["met"] == {"spearman": True, "last_frame_reward": False}


def test_reports_joined_by_commas_are_pooled_by_demonstration_count(tmp_path):
    write_report(tmp_path / "a.json", 0.95, 0.80, count=10)
    write_report(tmp_path / "b.json", 0.85, 0.95, count=30)
    (row,) = check_targets([parse_target_set(f"heart:seen={tmp_path}/a.json,{tmp_path}/b.json")])["sets"]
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
    assert main(["reward", "targets", "--set", text]) == 2
    err = capsys.readouterr().err
    assert err.startswith("sonographer: error:") and message in err


def test_an_uncalibrated_report_and_an_input_as_output_are_refused(tmp_path, capsys):
    write_report(tmp_path / "raw.json", 0.95, 0.95, calibrated=False)
    ok = write_report(tmp_path / "ok.json", 0.95, 0.95)
    assert main(["reward", "targets", "--set", f"vessel:seen={tmp_path}/raw.json"]) == 2
    assert "not calibrated" in capsys.readouterr().err
    before = Path(ok).read_text()
    assert main(["reward", "targets", "--set", f"vessel:seen={ok}", "--report", ok]) == 2
    assert "also an input" in capsys.readouterr().err and Path(ok).read_text() == before


# ----------------------------------------------------------------------------------------------- paired


def _rows(*rows):
    return [{"name": n, "phantom": "p", "spearman": s, "last_frame_reward": r} for n, s, r in rows]


def test_sets_are_paired_on_their_own_and_pooled_with_prefixed_names(tmp_path, capsys):
    # the same names in both sets: pooling must not merge k_00 of set a with k_00 of set b
    a1 = write_report(tmp_path / "a1.json", 0.85, 0.85, rows=_rows(("k_00", 0.9, 0.80), ("k_01", 0.8, 0.90)))
    a2 = write_report(tmp_path / "a2.json", 0.65, 0.90, rows=_rows(("k_00", 0.7, 0.85), ("k_01", 0.6, 0.95)))
    b1 = write_report(tmp_path / "b1.json", 0.7, 0.9, rows=_rows(("k_00", 0.7, 0.90)))
    b2 = write_report(tmp_path / "b2.json", 0.7, 0.8, rows=_rows(("k_00", 0.7, 0.80)))
    report = tmp_path / "paired.json"
    assert main(["reward", "paired", "--set", f"a={a1},{a2}", "--set", f"b={b1},{b2}", "--names", "old", "new",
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
    assert main(["reward", "paired", "--set", f"a={a1}"]) == 2
    assert "LABEL=FIRST,SECOND" in capsys.readouterr().err
    assert main(["reward", "paired", "--set", f"a={a1},{b1}"]) == 2
    assert "not on the same demonstrations" in capsys.readouterr().err
    assert main(["reward", "paired", "--set", f"a={a1},{a2}", "--set", f"a={b1},{b2}"]) == 2
    assert "labels repeat" in capsys.readouterr().err


# ------------------------------------------------------------------------------------------------ table


def test_table_rows_hold_means_minima_and_raw_figures(tmp_path, capsys):
    path = tmp_path / "m.seen_test.json"
    write_report(path, 0.9, 0.85, rows=_rows(("d0", 0.9, 0.8), ("d1", 0.9, 0.9)))
    report = json.loads(path.read_text())
    report["raw"] = {"spearman": 0.9, "last_frame_reward": 0.7, "last_frame_reward_per_demonstration": {"d0": 0.6,
                                                                                                        "d1": 0.8}}
    path.write_text(json.dumps(report))
    row = table_row("seen", report)
    assert (row["count"], row["min_last_frame_reward"], row["raw_min_last_frame_reward"]) == (2, 0.8, 0.6)
    assert "| seen | m.pt | 2 | 0.900 | 0.850 (0.800) | 0.700 (0.600) |" in table_markdown([row])
    other = write_report(tmp_path / "other.json", 0.5, 0.4)
    md, out = tmp_path / "table.md", tmp_path / "table.json"
    assert main(["reward", "table", str(path), f"uncalibrated={other}", "--markdown", str(md),
                 "--report", str(out)]) == 0
    rows = json.loads(out.read_text())["rows"]
    assert [r["label"] for r in rows] == ["m.seen_test", "uncalibrated"]
    assert "raw_last_frame_reward" not in rows[1]
    assert md.read_text() in capsys.readouterr().out
    assert main(["reward", "table", str(tmp_path / "nosuch.json")]) == 2
    assert "cannot read the evaluation report" in capsys.readouterr().err


def test_a_file_that_is_not_an_evaluation_report_is_refused(tmp_path):
    from sonographer.models.evaluation_reports import load_evaluation_report

    (tmp_path / "x.json").write_text("{}")
    with pytest.raises(SonographerError, match="not a 'sonographer reward evaluate' report"):
        load_evaluation_report(tmp_path / "x.json")
