"""sonographer reward row-shifts / contact-loss (sonographer.models.last_frame_probes): last frames scored
shifted by whole rows and with a black band at one edge."""

import json

import numpy as np
import pytest
from conftest import record_quick_demos

from sonographer.cli import main
from sonographer.models.augment import blacken_edge_band
from sonographer.models.datasets import load_demonstrations
from sonographer.models.last_frame_probes import edge_band_scores, row_shift_scores, shifted_rows
from sonographer.models.scoring import RewardScorer, default_checkpoint


def test_blacken_edge_band_sets_exactly_that_many_edge_columns_to_zero():
    image = np.full((4, 10), 7, np.uint8)
    left, right = blacken_edge_band(image, 3, True), blacken_edge_band(image, 3, False)
    assert (left[:, :3] == 0).all() and (left[:, 3:] == 7).all()
    assert (right[:, 7:] == 0).all() and (right[:, :7] == 7).all()
    np.testing.assert_array_equal(blacken_edge_band(image, 0, True), image)
    assert (image == 7).all()  # the input is not modified


def test_a_shifted_image_repeats_its_edge_row():
    image = np.arange(12, dtype=np.uint8).reshape(4, 3)
    up = shifted_rows(image, 1)
    np.testing.assert_array_equal(up[:3], image[1:])
    np.testing.assert_array_equal(up[3], image[3])


def test_probes_with_a_fake_scorer_hand_computed(tmp_path):
    """A score that is the image's mean brightness: a band of half the columns halves it (either edge), and
    shift 0 is the last frame itself."""
    record_quick_demos(tmp_path / "demos", "vessel_seen", 3)
    demos = load_demonstrations([tmp_path / "demos"])

    def score(images):
        return images.reshape(len(images), -1).mean(axis=1)

    (bands,) = edge_band_scores(score, [tmp_path / "demos"], [0.0, 0.5])
    for demo, row in zip(demos, bands["demonstrations"]):
        last = demo.frames[-1].astype(float)
        half = last.shape[1] // 2
        # a left band leaves the right half, a right band the left half
        assert row["left_right"][1] == pytest.approx([last[:, half:].sum() / last.size,
                                                      last[:, :half].sum() / last.size])
        assert row["rewards"] == pytest.approx([last.mean(), last.mean() / 2])  # the two halves: the whole / 2
    (shifts,) = row_shift_scores(score, [tmp_path / "demos"], [0, 2], image_rows=128)
    assert [r["rewards"][0] for r in shifts["demonstrations"]] == pytest.approx([d.frames[-1].mean() for d in demos])
    assert shifts["mean"][0] == pytest.approx(np.mean([d.frames[-1].mean() for d in demos]))


def test_row_shift_zero_is_the_last_frame_reward_and_other_shifts_differ(tmp_path, capsys):
    record_quick_demos(tmp_path / "demos", "kidney_seen", 3)
    report = tmp_path / "shifts.json"
    model = default_checkpoint("kidney")
    assert main(["reward", "row-shifts", "--model", str(model), "--demos", str(tmp_path / "demos"),
                 "--shifts", "-3", "0", "3", "--report", str(report)]) == 0
    folder = json.loads(report.read_text())["folders"][0]
    last = RewardScorer.from_checkpoint(model).score(
        np.stack([d.frames[-1] for d in load_demonstrations([tmp_path / "demos"])]))
    np.testing.assert_allclose([r["rewards"][1] for r in folder["demonstrations"]], last, atol=1e-9)
    assert folder["mean"][1] == pytest.approx(last.mean())
    assert any(abs(r["rewards"][0] - r["rewards"][1]) > 1e-4 for r in folder["demonstrations"])
    assert "shifted up by [-3, 0, 3] rows" in capsys.readouterr().out


def test_band_width_zero_is_the_last_frame_reward_and_a_band_is_the_mean_of_both_edges(tmp_path, capsys):
    record_quick_demos(tmp_path / "demos", "vessel_seen", 3)
    report = tmp_path / "bands.json"
    model = default_checkpoint("vessel")
    assert main(["reward", "contact-loss", "--model", str(model), "--demos", str(tmp_path / "demos"),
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


@pytest.mark.parametrize("command, flags, message", [
    ("row-shifts", ["--shifts", "128"], "smaller than the 128 image rows"),
    ("contact-loss", ["--widths", "1.0"], "fractions of the columns in [0, 1)")])
def test_out_of_range_probes_are_one_line_errors(tmp_path, capsys, command, flags, message):
    model = default_checkpoint("kidney")
    assert main(["reward", command, "--model", str(model), "--demos", str(tmp_path), *flags]) == 2
    err = capsys.readouterr().err
    assert err.startswith("sonographer: error:") and message in err
