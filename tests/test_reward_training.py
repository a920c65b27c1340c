"""Training PTR, GPSR, MI-GPSR on small synthetic demonstrations: learning, seeding, resuming."""

import numpy as np
import pytest
import torch

from reward_synthetic import make_demos
from sonographer.errors import SonographerError
from sonographer.models.evaluation import evaluate_demonstrations
from sonographer.models.networks import NetworkConfig
from sonographer.models.ranking import GlobalDistance
from sonographer.models.scoring import RewardScorer
from sonographer.models.train import TrainConfig, train_reward

NET = NetworkConfig(image_size=(32, 32), channels=(8, 16, 32), latent_dim=8, reward_hidden=(16,))


@pytest.fixture(scope="module")
def demos():
    return make_demos(8, seed=0)


def _config(method, steps=200, **kw):
    return TrainConfig(method=method, steps=steps, batch_pairs=16, val_every=100, checkpoint_every=50,
                       pretrain_steps=150, **kw)


@pytest.mark.slow
@pytest.mark.parametrize("method", ["mi-gpsr", "gpsr", "ptr"])
def test_learns_a_reward_that_ranks_unseen_demonstrations(method, demos, tmp_path):
    result = train_reward(demos[:5], demos[5:6], tmp_path / "m.pt", NET, _config(method), show_progress=False)
    assert result.checkpoint.training_state is None  # a finished checkpoint holds no training state
    scorer = RewardScorer.from_checkpoint(result.path)
    distance = GlobalDistance.from_dict(result.checkpoint.distance)
    ev = evaluate_demonstrations(scorer.score, demos[6:], distance)
    assert ev["spearman"] > 0.75, ev["spearman"]
    assert result.checkpoint.info["steps_done"] == 200
    assert [h["step"] for h in result.history] == [100, 200]


@pytest.mark.slow
def test_equal_seeds_equal_weights_and_resume_equals_uninterrupted(demos, tmp_path):
    config = _config("mi-gpsr", steps=60)
    a = train_reward(demos[:3], [], tmp_path / "a.pt", NET, config, show_progress=False)
    b = train_reward(demos[:3], [], tmp_path / "b.pt", NET, config, show_progress=False)
    partial = train_reward(demos[:3], [], tmp_path / "c.pt", NET, config, show_progress=False, stop_after=30)
    assert partial.checkpoint.training_state is not None
    c = train_reward(demos[:3], [], tmp_path / "c.pt", NET, config, show_progress=False)
    for key, value in a.checkpoint.model_state.items():
        torch.testing.assert_close(value, b.checkpoint.model_state[key], rtol=0, atol=0)
        torch.testing.assert_close(value, c.checkpoint.model_state[key], rtol=0, atol=0)
    with pytest.raises(SonographerError, match="finished checkpoint"):
        train_reward(demos[:3], [], tmp_path / "a.pt", NET, config, show_progress=False)


def test_resuming_with_another_architecture_is_refused(demos, tmp_path):
    config = _config("mi-gpsr", steps=40)
    train_reward(demos[:3], [], tmp_path / "m.pt", NET, config, show_progress=False, stop_after=10)
    # Every checkpoint records its training demonstrations' final probe tilt (the loop's tilt prior).
    from sonographer.models.checkpoint import load_checkpoint
    from sonographer.planning.tilt_prior import fit_tilt_prior

    assert load_checkpoint(tmp_path / "m.pt").tilt_prior == fit_tilt_prior(demos[:3])
    other = NetworkConfig(image_size=(32, 32), channels=(8, 16, 16), latent_dim=8, reward_hidden=(16,))
    with pytest.raises(SonographerError, match="architecture"):
        train_reward(demos[:3], [], tmp_path / "m.pt", other, config, show_progress=False)


def test_mine_extra_images_join_every_mine_batch_and_the_log(demos, tmp_path, monkeypatch):
    from sonographer.errors import ConfigError
    from sonographer.models.mine import Mine

    sizes = []
    original = Mine.training_loss

    def spy(self, x, y, generator=None):
        sizes.append((x.shape[0], y.shape[0]))
        return original(self, x, y, generator)

    monkeypatch.setattr(Mine, "training_loss", spy)
    config = TrainConfig(method="mi-gpsr", steps=4, batch_pairs=6, val_every=2, checkpoint_every=50,
                         mine_extra=10, mine_steps=3)
    result = train_reward(demos[:3], demos[3:4], tmp_path / "m.pt", NET, config, show_progress=False)
    assert sizes == [(2 * 6 + 10, 2 * 6 + 10)] * (4 * 3)  # 3 MINE updates per step on 2 B + 10 codes
    assert [h["step"] for h in result.history] == [2, 4]
    assert all(np.isfinite(h["train_mi"]) and h["train_rank"] > 0 for h in result.history)
    for bad in ({"mine_steps": 0}, {"mine_extra": -1}):
        with pytest.raises(ConfigError, match=next(iter(bad))):
            TrainConfig(method="mi-gpsr", **bad)
