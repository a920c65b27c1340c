"""Checkpoints, the scorer, the reward LeafSystem and bad inputs: clear errors for each."""

import io

import numpy as np
import pytest
import torch

from reward_synthetic import make_demos
from sonographer.errors import DataError, SonographerError
from sonographer.geometry import ImageGeometry
from sonographer.models.checkpoint import Checkpoint, check_compatible, load_checkpoint, save_checkpoint
from sonographer.models.datasets import Demonstration, load_demonstrations
from sonographer.models.networks import NetworkConfig, build_model
from sonographer.models.scoring import RewardScorer
from sonographer.tracked.sequence import TrackedSequence, write_sequence

NET = NetworkConfig(image_size=(16, 16), channels=(4, 8), latent_dim=4, reward_hidden=(8,))


@pytest.fixture
def ckpt_path(tmp_path):
    torch.manual_seed(0)
    model = build_model("mi-gpsr", NET)
    path = tmp_path / "m.pt"
    save_checkpoint(path, Checkpoint("mi-gpsr", NET, (32, 32), model.state_dict(), train={"seed": 0}))
    return path


def test_round_trip_scores_identically_and_in_unit_interval(ckpt_path):
    scorer = RewardScorer.from_checkpoint(ckpt_path, device="cpu", batch_size=7)
    images = np.random.default_rng(0).integers(0, 256, (20, 32, 32), dtype=np.uint8)
    r = scorer.score(images)
    assert r.shape == (20,) and np.all((r >= 0) & (r <= 1))
    # Batched scoring equals one-by-one scoring.
    np.testing.assert_allclose(r, [scorer.score(im)[0] for im in images], atol=1e-6)
    assert scorer.image_shape == (32, 32)
    ckpt = load_checkpoint(ckpt_path)
    assert ckpt.sonographer_version and ckpt.train == {"seed": 0}


def test_wrong_image_size_is_refused(ckpt_path):
    scorer = RewardScorer.from_checkpoint(ckpt_path)
    with pytest.raises(DataError, match=r"expects \(N, 32, 32\)"):
        scorer.score(np.zeros((2, 64, 64), np.uint8))


def test_corrupt_truncated_foreign_and_missing_files(ckpt_path, tmp_path):
    data = ckpt_path.read_bytes()
    truncated = tmp_path / "t.pt"
    truncated.write_bytes(data[: len(data) // 2])
    with pytest.raises(DataError, match="corrupt"):
        load_checkpoint(truncated)
    foreign = tmp_path / "f.pt"
    torch.save({"weights": torch.zeros(3)}, foreign)
    with pytest.raises(DataError, match="not a sonographer reward checkpoint"):
        load_checkpoint(foreign)
    with pytest.raises(DataError, match="not found"):
        load_checkpoint(tmp_path / "none.pt")


def test_mismatched_architecture_is_refused(ckpt_path, tmp_path):
    payload = torch.load(ckpt_path, weights_only=True)
    payload["network"]["image_size"] = [32, 32]  # weights were made for 16 x 16 inputs
    buffer = io.BytesIO()
    torch.save(payload, buffer)
    edited = tmp_path / "e.pt"
    edited.write_bytes(buffer.getvalue())
    with pytest.raises(DataError, match="do not fit the recorded architecture"):
        load_checkpoint(edited)
    ckpt = load_checkpoint(ckpt_path)
    with pytest.raises(DataError, match="architecture"):
        check_compatible(ckpt, "mi-gpsr", NetworkConfig(image_size=(16, 16), channels=(4, 4), latent_dim=4), (32, 32))
    with pytest.raises(DataError, match="trained on 32 x 32"):
        check_compatible(ckpt, "mi-gpsr", NET, (64, 64))
    with pytest.raises(DataError, match="--method"):
        check_compatible(ckpt, "gpsr", NET, (32, 32))


def test_reward_system_matches_scorer(ckpt_path):
    from pydrake.systems.framework import DiagramBuilder

    from sonographer.systems.reward_system import RewardSystem

    system = RewardSystem(ckpt_path)
    context = system.CreateDefaultContext()
    image = np.random.default_rng(1).integers(0, 256, (32, 32), dtype=np.uint8)
    system.get_input_port(0).FixValue(context, image)
    value = system.get_output_port(0).Eval(context)[0]
    assert value == pytest.approx(system.scorer.score(image)[0], abs=1e-9)
    system.get_input_port(0).FixValue(context, np.zeros((8, 8), np.uint8))
    with pytest.raises(DataError):
        system.get_output_port(0).Eval(context)
    # It works inside a diagram too.
    builder = DiagramBuilder()
    builder.AddSystem(system)
    builder.ExportInput(system.get_input_port(0), "bmode_image")
    builder.ExportOutput(system.get_output_port(0), "reward")
    diagram = builder.Build()
    root = diagram.CreateDefaultContext()
    diagram.get_input_port(0).FixValue(root, image)
    assert diagram.get_output_port(0).Eval(root)[0] == pytest.approx(value)


def _write(tmp_path, demo, name="d.igs.mha"):
    geometry = ImageGeometry(depth_m=0.02, rows=demo.frames.shape[1], cols=demo.frames.shape[2])
    seq = TrackedSequence.from_probe_poses(demo.frames, demo.X_RefI, geometry, demo.timestamps_s,
                                           demo.contact_force_N, metadata={"phantom": demo.phantom})
    return write_sequence(seq, tmp_path / name)


def test_demonstration_files_load_and_bad_demonstrations_are_named(tmp_path):
    demo = make_demos(1, seed=3, rows=16, cols=16)[0]
    folder = tmp_path / "demos"
    folder.mkdir()
    _write(folder, demo)
    loaded = load_demonstrations([folder])[0]
    np.testing.assert_array_equal(loaded.frames, demo.frames)
    np.testing.assert_allclose(loaded.X_RefI, demo.X_RefI, atol=1e-9)
    assert loaded.phantom == "synthetic"
    (tmp_path / "empty").mkdir()
    with pytest.raises(DataError, match="no sequence files"):
        load_demonstrations([tmp_path / "empty"])
    with pytest.raises(DataError, match="no such"):
        load_demonstrations([tmp_path / "missing"])
    with pytest.raises(DataError, match="frames but"):
        Demonstration("x", None, demo.frames, demo.X_RefI[:-1], demo.timestamps_s)
    bad = demo.X_RefI.copy()
    bad[5, 1, 3] = np.nan
    with pytest.raises(DataError, match="frame 5 is NaN"):
        Demonstration("x", None, demo.frames, bad, demo.timestamps_s)
    with pytest.raises(DataError, match="no frames"):
        Demonstration("x", None, np.zeros((0, 16, 16), np.uint8), np.zeros((0, 4, 4)), np.zeros(0))
    assert issubclass(DataError, SonographerError)
