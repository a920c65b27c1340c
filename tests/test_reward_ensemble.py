"""Seed ensembles of reward checkpoints: the mean of the members' rewards, saved and loaded as one
checkpoint (format version 2; 3 with per-network row shifts), refused when the members do not match;
``sonographer reward ensemble``."""

import numpy as np
import pytest
import torch

from sonographer.cli import main
from sonographer.errors import DataError
from sonographer.models.checkpoint import Checkpoint, load_checkpoint, make_ensemble, save_checkpoint
from sonographer.models.networks import NetworkConfig, build_model
from sonographer.models.scoring import RewardScorer

NET = NetworkConfig(image_size=(16, 16), channels=(4, 8), latent_dim=4, reward_hidden=(8,))


def _member(tmp_path, seed, net=NET, method="mi-gpsr", demos=("a", "b")):
    torch.manual_seed(seed)
    path = tmp_path / f"m{seed}_{method}_{net.channels[-1]}.pt"
    info = {"train_demonstrations": list(demos), "best_validation_spearman": 0.5 + seed / 10}
    save_checkpoint(path, Checkpoint(method, net, (32, 32), build_model(method, net).state_dict(),
                                     train={"seed": seed}, info=info, calibration={"low": 0.1, "high": 0.9}))
    return path


def test_ensemble_scores_the_mean_of_its_members_and_round_trips(tmp_path):
    paths = [_member(tmp_path, s, demos=("a", "b") if s == 0 else ("b", "c")) for s in (0, 1, 2)]
    images = np.random.default_rng(0).integers(0, 256, (10, 32, 32), dtype=np.uint8)
    members = [RewardScorer.from_checkpoint(p, device="cpu").raw_score(images) for p in paths]
    assert np.ptp(np.array(members), axis=0).max() > 1e-3  # the members differ, so the mean is a real test
    out = tmp_path / "ens.pt"
    save_checkpoint(out, make_ensemble([load_checkpoint(p) for p in paths]))
    assert torch.load(out, weights_only=True)["format_version"] == 2
    assert torch.load(paths[0], weights_only=True)["format_version"] == 1  # single models stay version 1
    loaded = load_checkpoint(out)
    assert loaded.n_members == 3 and loaded.calibration is None
    assert loaded.info["train_demonstrations"] == ["a", "b", "c"]
    assert [m["seed"] for m in loaded.info["members"]] == [0, 1, 2]
    scorer = RewardScorer(loaded, device="cpu", batch_size=4)
    np.testing.assert_allclose(scorer.score(images), np.mean(members, axis=0), atol=1e-6)
    # A calibration (what `sonographer reward calibrate` adds) is stored with the members and maps their mean.
    loaded.calibration = {"low": 0.2, "high": 0.7}
    save_checkpoint(tmp_path / "ens.cal.pt", loaded)
    calibrated = RewardScorer.from_checkpoint(tmp_path / "ens.cal.pt", device="cpu")
    assert calibrated.checkpoint.n_members == 3
    np.testing.assert_allclose(calibrated.score(images), np.clip((np.mean(members, axis=0) - 0.2) / 0.5, 0, 1),
                               atol=1e-6)


def test_ensemble_refuses_members_that_do_not_match(tmp_path):
    a = load_checkpoint(_member(tmp_path, 0))
    with pytest.raises(DataError, match="at least two networks"):
        make_ensemble([a])
    other_net = NetworkConfig(image_size=(16, 16), channels=(4, 4), latent_dim=4, reward_hidden=(8,))
    with pytest.raises(DataError, match="another architecture"):
        make_ensemble([a, load_checkpoint(_member(tmp_path, 1, net=other_net))])
    with pytest.raises(DataError, match="ensemble one method"):
        make_ensemble([a, load_checkpoint(_member(tmp_path, 1, method="ptr"))])


def test_an_ensemble_member_contributes_each_of_its_networks(tmp_path):
    a, b, c = (load_checkpoint(_member(tmp_path, s)) for s in (0, 1, 2))
    grown = make_ensemble([make_ensemble([a, b]), c])
    flat = make_ensemble([a, b, c])
    assert grown.n_members == 3 and [m["seed"] for m in grown.info["members"]] == [0, 1, 2]
    assert grown.info["members"] == flat.info["members"]
    images = np.random.default_rng(0).integers(0, 255, (5, 32, 32), dtype=np.uint8)
    np.testing.assert_allclose(RewardScorer(grown).score(images), RewardScorer(flat).score(images), rtol=0, atol=1e-7)


def test_ensemble_command_writes_a_calibratable_checkpoint_and_refuses_to_overwrite_a_member(tmp_path, capsys):
    paths = [str(_member(tmp_path, s)) for s in (0, 1)]
    out, report = tmp_path / "ens.pt", tmp_path / "ens.json"
    assert main(["reward", "ensemble", "--models", *paths, "--out", str(out), "--report", str(report)]) == 0
    assert load_checkpoint(out).n_members == 2 and report.stat().st_size > 0
    before = (tmp_path / "m0_mi-gpsr_8.pt").read_bytes()
    capsys.readouterr()
    assert main(["reward", "ensemble", "--models", *paths, "--out", paths[0]]) == 2
    assert "also an input" in capsys.readouterr().err
    assert (tmp_path / "m0_mi-gpsr_8.pt").read_bytes() == before


def test_shift_rows_moves_content_up_or_down_and_repeats_the_edge_row():
    from sonographer.models.checkpoint import shift_rows

    images = np.arange(2 * 4 * 3, dtype=np.uint8).reshape(2, 4, 3)
    up = shift_rows(images, 1)
    np.testing.assert_array_equal(up[:, :3], images[:, 1:])
    np.testing.assert_array_equal(up[:, 3], images[:, 3])
    down = shift_rows(images, -2)
    np.testing.assert_array_equal(down[:, 2:], images[:, :2])
    np.testing.assert_array_equal(down[:, 0], images[:, 0])
    np.testing.assert_array_equal(down[:, 1], images[:, 0])
    assert shift_rows(images, 0) is images


def test_member_shifts_score_each_network_on_its_own_shifted_image_and_round_trip(tmp_path):
    from sonographer.models.checkpoint import shift_rows

    paths = [_member(tmp_path, s) for s in (0, 1, 2)]
    images = np.random.default_rng(1).integers(0, 256, (6, 32, 32), dtype=np.uint8)
    shifts = [-2, 0, 3]
    expected = np.mean([RewardScorer.from_checkpoint(p, calibrated=False).raw_score(shift_rows(images, s))
                        for p, s in zip(paths, shifts)], axis=0)
    out = tmp_path / "shifted.pt"
    save_checkpoint(out, make_ensemble([load_checkpoint(p) for p in paths], shifts))
    assert torch.load(out, weights_only=True)["format_version"] == 3
    loaded = load_checkpoint(out)
    assert loaded.member_shift_rows == shifts
    np.testing.assert_allclose(RewardScorer(loaded, batch_size=4).raw_score(images), expected, atol=1e-6)
    plain = RewardScorer(make_ensemble([load_checkpoint(p) for p in paths])).raw_score(images)
    assert np.abs(plain - expected).max() > 1e-4  # the shifts change the scores: the test can fail
    # An ensemble alone is re-made with new shifts; without new shifts its own are refused, not dropped.
    again = make_ensemble([loaded], [0, 0, 0])
    np.testing.assert_allclose(RewardScorer(again).raw_score(images), plain, atol=1e-6)
    with pytest.raises(DataError, match="do not carry over"):
        make_ensemble([loaded, load_checkpoint(paths[0])])


@pytest.mark.parametrize("shifts, message", [([0, 1], "2 row shifts for 3"), ([0, 1, 5], "exceed"),
                                             ([0, 1.5, 2], "whole numbers")])
def test_bad_member_shifts_are_refused(tmp_path, shifts, message):
    members = [load_checkpoint(_member(tmp_path, s)) for s in (0, 1, 2)]
    with pytest.raises(DataError, match=message):
        make_ensemble(members, shifts)


def test_a_checkpoint_with_bad_stored_shifts_is_refused_at_load(tmp_path):
    out = tmp_path / "ens.pt"
    save_checkpoint(out, make_ensemble([load_checkpoint(_member(tmp_path, s)) for s in (0, 1)], [0, 1]))
    payload = torch.load(out, weights_only=True)
    payload["member_shift_rows"] = [0]
    torch.save(payload, out)
    with pytest.raises(DataError, match="1 row shifts for 2"):
        load_checkpoint(out)


def test_ensemble_command_with_shift_rows(tmp_path, capsys):
    paths = [str(_member(tmp_path, s)) for s in (0, 1)]
    out = tmp_path / "ens.pt"
    assert main(["reward", "ensemble", "--models", *paths, "--out", str(out), "--shift-rows", "-1", "1"]) == 0
    assert load_checkpoint(out).member_shift_rows == [-1, 1]
    assert "rows shifted by [-1, 1]" in capsys.readouterr().out
    assert main(["reward", "ensemble", "--models", *paths, "--out", str(tmp_path / "x.pt"), "--shift-rows", "1"]) == 2
    assert "1 row shifts for 2" in capsys.readouterr().err


def test_bench_reward_reports_the_networks_and_shifts_it_timed(tmp_path):
    import json

    paths = [str(_member(tmp_path, s)) for s in (0, 1)]
    out, report = tmp_path / "ens.pt", tmp_path / "bench.json"
    assert main(["reward", "ensemble", "--models", *paths, "--out", str(out), "--shift-rows", "-1", "1"]) == 0
    assert main(["bench", "reward", "--model", str(out), "--batch", "16", "--report", str(report)]) == 0
    bench = json.loads(report.read_text())
    assert bench["networks"] == 2 and bench["member_shift_rows"] == [-1, 1]
    assert bench["per_image_ms"] > 0 and bench["image_shape"] == [32, 32]
