"""scripts/reward_contact_loss.py: last frames scored with a black band at one edge (partial contact loss)."""

import json

import numpy as np
import pytest
from conftest import load_script, record_quick_demos

from sonographer.models.augment import blacken_edge_band
from sonographer.models.datasets import load_demonstrations
from sonographer.models.scoring import RewardScorer, default_checkpoint


def test_blacken_edge_band_sets_exactly_that_many_edge_columns_to_zero():
    image = np.full((4, 10), 7, np.uint8)
    left, right = blacken_edge_band(image, 3, True), blacken_edge_band(image, 3, False)
    assert (left[:, :3] == 0).all() and (left[:, 3:] == 7).all()
    assert (right[:, 7:] == 0).all() and (right[:, :7] == 7).all()
    np.testing.assert_array_equal(blacken_edge_band(image, 0, True), image)
    assert (image == 7).all()  # the input is not modified


def test_width_zero_is_the_last_frame_reward_and_a_band_is_the_mean_of_both_edges(tmp_path, capsys):
    record_quick_demos(tmp_path / "demos", "vessel_seen", 3)
    report = tmp_path / "bands.json"
    model = default_checkpoint("vessel")
    assert load_script("reward_contact_loss").main(["--model", str(model), "--demos", str(tmp_path / "demos"),
                                                    "--widths", "0", "0.5", "--report", str(report)]) == 0
    folder = json.loads(report.read_text())["folders"][0]
    scorer = RewardScorer.from_checkpoint(model)
    demos = load_demonstrations([tmp_path / "demos"])
    last = scorer.score(np.stack([d.frames[-1] for d in demos]))
    np.testing.assert_allclose([r["rewards"][0] for r in folder["demonstrations"]], last, atol=1e-9)
    half = np.stack([blacken_edge_band(d.frames[-1], 64, left) for d in demos for left in (True, False)])
    expected = scorer.score(half).reshape(-1, 2).mean(axis=1)
    np.testing.assert_allclose([r["rewards"][1] for r in folder["demonstrations"]], expected, atol=1e-9)
    assert folder["mean"] == pytest.approx([last.mean(), expected.mean()])
    assert "black band of [0.0, 0.5]" in capsys.readouterr().out


def test_a_band_as_wide_as_the_image_is_a_one_line_error(tmp_path, capsys):
    assert load_script("reward_contact_loss").main(["--model", str(default_checkpoint("vessel")), "--demos",
                                                    str(tmp_path), "--widths", "1.0"]) == 2
    assert "fractions of the columns in [0, 1)" in capsys.readouterr().err
