"""scripts/loop_candidate_replay.py: the candidate check's decision replayed on recorded trials."""

import json

import pytest
from conftest import load_script as load_conftest_script


def load_script():
    return load_conftest_script("loop_candidate_replay")


def candidate(rx_deg, live, penalty):
    return {"pose_vector": {"rx_deg": rx_deg}, "live_reward": live, "tilt_penalty": penalty}


def write_experiment(path):
    trials = [  # a kidney trial whose coarse best is tilted 30 deg and an upright one 0.1 lower (margin 0.2)
        {"anatomy": "kidney_unseen", "phantom_yaw_deg": 0.0, "trial": 0, "chosen_candidate": 0,
         "coarse_candidates": [candidate(30.0, 0.818, 0.05), candidate(20.0, 0.913, 0.05),
                               candidate(0.0, 0.918, 0.0), candidate(5.0, 0.926, 0.02)]},
        # a vessel trial (no margin): the best live reward wins under either rule
        {"anatomy": "vessel_seen", "phantom_yaw_deg": 90.0, "trial": 1, "chosen_candidate": 3,
         "coarse_candidates": [candidate(-30.0, 0.80, 0.05), candidate(-20.0, 0.97, 0.05),
                               candidate(0.0, 0.35, 0.0), candidate(-10.0, 0.98, 0.04)]},
        {"anatomy": "heart_seen", "phantom_yaw_deg": 0.0, "trial": 0, "chosen_candidate": 0,
         "coarse_candidates": []}]  # a failed trial without candidates is skipped
    path.write_text(json.dumps({"trials": trials, "settings": {"scenario": "default", "models": {}}}))


def test_the_old_rule_reproduces_the_record_and_the_new_one_moves_the_tilted_incumbent(tmp_path, capsys):
    write_experiment(tmp_path / "exp.json")
    report = tmp_path / "replay.json"
    assert load_script().main([str(tmp_path / "exp.json"), "--sigmas", "0", "3", "--report", str(report)]) == 0
    old, new = json.loads(report.read_text())["results"]
    assert (old["trials"], old["changed"]) == (2, 0)
    assert new["changed"] == 1
    kidney, vessel = new["rows"]
    assert (kidney["incumbent"], kidney["replayed"], kidney["chosen_rx_deg"]) == (2, 2, 0.0)  # 20 and 30 deg: outside +-15
    assert (vessel["incumbent"], vessel["replayed"]) == (2, 3)   # from 0 deg, the best score wins: 0.98 - 0.04
    assert "kidney_unseen 0 deg trial 0: recorded candidate 0, replayed 2" in capsys.readouterr().out


@pytest.mark.parametrize("args, message", [(["missing.json"], "missing.json"), (["plain.json"], "no trials list"),
                                           (["other.json"], "unknown scenario")])
def test_bad_input_gives_one_line_errors(tmp_path, capsys, monkeypatch, args, message):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "plain.json").write_text("{}")
    (tmp_path / "other.json").write_text(json.dumps({"trials": [], "settings": {"scenario": "nosuch"}}))
    assert load_script().main(args) == 2
    err = capsys.readouterr().err
    assert err.startswith("loop_candidate_replay: error:") and message in err
