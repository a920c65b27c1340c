"""scripts/reward_tissue_figure.py: last-frame reward against a structure's share of the last frame."""

import json
import math

import pytest
from conftest import load_script as load_conftest_script


def load_script():
    return load_conftest_script("reward_tissue_figure")


def write_end_frames(path, fractions, rewards, across=True):
    report = {"tissue": "sinus", "demonstrations": [{"name": f"d{k}", "tissue_fraction": f, "station_last": r}
                                                    for k, (f, r) in enumerate(zip(fractions, rewards))]}
    if across:
        report["standard_across_plane"] = {"offsets_mm": [-0.5, 0.0, 0.5], "rewards": [1.0, 1.0, 0.85],
                                           "raw_rewards": [0.9, 0.9, 0.8], "tissue_fraction": [0.02, 0.01, 0.0]}
    path.write_text(json.dumps(report))


def test_rank_correlation_hand_computed():
    script = load_script()
    assert script.rank_correlation([0.0, 0.1, 0.2], [0.5, 0.7, 0.9]) == pytest.approx(1.0)
    assert script.rank_correlation([0.0, 0.1, 0.2], [0.9, 0.7, 0.5]) == pytest.approx(-1.0)
    assert math.isnan(script.rank_correlation([0.0, 0.0, 0.0], [0.9, 0.7, 0.5]))  # a constant: undefined


def test_a_figure_is_written_and_an_existing_one_is_kept(tmp_path, capsys):
    write_end_frames(tmp_path / "a.json", [0.0, 0.004, 0.02], [0.8, 0.88, 0.97])
    write_end_frames(tmp_path / "b.json", [0.03, 0.02, 0.025], [1.0, 0.97, 0.99], across=False)
    out = tmp_path / "fig.png"
    args = ["--report", f"unseen={tmp_path}/a.json", "--report", f"seen={tmp_path}/b.json", "--out", str(out)]
    assert load_script().main(args) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and out.stat().st_size > 10_000
    before = out.read_bytes()
    assert load_script().main(args) == 2
    assert "exists" in capsys.readouterr().err and out.read_bytes() == before


@pytest.mark.parametrize("text, message", [("a.json", "LABEL=REPORT"), ("x=missing.json", "missing.json"),
                                           ("x=plain.json", "no tissue_fraction")])
def test_bad_reports_give_one_line_errors(tmp_path, capsys, monkeypatch, text, message):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "plain.json").write_text(json.dumps({"demonstrations": [{"station_last": 0.9}]}))
    assert load_script().main(["--report", text, "--out", "f.png"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("reward_tissue_figure: error:") and message in err
    assert not (tmp_path / "f.png").exists()
