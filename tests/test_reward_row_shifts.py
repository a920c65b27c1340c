"""scripts/reward_row_shifts.py: last frames scored with the image shifted by whole rows."""

import json

import numpy as np
import pytest
from conftest import load_script, record_quick_demos

from sonographer.models.datasets import load_demonstrations
from sonographer.models.scoring import RewardScorer, default_checkpoint


def test_shift_zero_is_the_last_frame_reward_and_other_shifts_differ(tmp_path, capsys):
    record_quick_demos(tmp_path / "demos", "kidney_seen", 3)
    report = tmp_path / "shifts.json"
    model = default_checkpoint("kidney")
    assert load_script("reward_row_shifts").main(["--model", str(model), "--demos", str(tmp_path / "demos"),
                                                  "--shifts", "-3", "0", "3", "--report", str(report)]) == 0
    folder = json.loads(report.read_text())["folders"][0]
    last = RewardScorer.from_checkpoint(model).score(
        np.stack([d.frames[-1] for d in load_demonstrations([tmp_path / "demos"])]))
    np.testing.assert_allclose([r["rewards"][1] for r in folder["demonstrations"]], last, atol=1e-9)
    assert folder["mean"][1] == pytest.approx(last.mean())
    assert any(abs(r["rewards"][0] - r["rewards"][1]) > 1e-4 for r in folder["demonstrations"])
    assert "shifted up by [-3, 0, 3] rows" in capsys.readouterr().out


def test_a_shift_as_large_as_the_image_is_a_one_line_error(tmp_path, capsys):
    assert load_script("reward_row_shifts").main(["--model", str(default_checkpoint("kidney")), "--demos",
                                                  str(tmp_path), "--shifts", "128"]) == 2
    assert "smaller than the 128 image rows" in capsys.readouterr().err
