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


def test_augmentation_probabilities_reach_the_sampler_and_are_validated(demos, tmp_path, monkeypatch):
    import sonographer.models.datasets as datasets
    from sonographer.errors import ConfigError

    seen = []
    original = datasets.augment_batch

    def spy(frames, rng, config):
        seen.append((config.gain_p, config.contact_loss_p))
        return original(frames, rng, config)

    monkeypatch.setattr(datasets, "augment_batch", spy)
    config = TrainConfig(method="mi-gpsr", steps=2, batch_pairs=4, val_every=2, checkpoint_every=50,
                         augment_gain_p=0.25, augment_contact_loss_p=0.75)
    result = train_reward(demos[:2], demos[2:3], tmp_path / "m.pt", NET, config, show_progress=False)
    assert seen and set(seen) == {(0.25, 0.75)}
    assert result.checkpoint.train["augment_contact_loss_p"] == 0.75
    for bad in ({"augment_contact_loss_p": 1.5}, {"augment_gain_p": -0.1}):
        with pytest.raises(ConfigError, match=next(iter(bad))):
            TrainConfig(method="mi-gpsr", **bad)


def test_focus_fraction_draws_that_share_of_every_batch_within_the_focus_phantom(demos):
    from sonographer.errors import ConfigError, DataError
    from sonographer.models.datasets import PairSampler, focus_pair_indices, pool_demonstrations

    pooled = pool_demonstrations(demos[:4], frames_per_demo=10)
    focus = focus_pair_indices(pooled.ranking, [1, 2])
    assert len(focus) == 20 * 19 // 2  # C(20, 2): the pairs of 2 x 10 pooled frames, no others
    owner = pooled.ranking.demo_index[pooled.ranking.pairs[focus]]
    assert np.isin(owner, [1, 2]).all()

    drawn = []
    sampler = PairSampler(pooled, NET, seed=3, focus_demos=[1, 2], focus_fraction=0.25)
    sampler.images = lambda idx: torch.as_tensor(idx)  # record which frames were drawn, skip the images
    for _ in range(50):
        x1, x2, _ = sampler.batch(16)
        drawn.append(np.isin(pooled.ranking.demo_index[np.stack([x1, x2], 1)], [1, 2]).all(1))
    within = np.stack(drawn)
    assert within[:, :4].all()  # round(0.25 * 16) focus pairs lead every batch
    assert 0.05 < within[:, 4:].mean() < 0.4  # the rest are uniform: about C(20,2)/C(40,2) = 24 % inside

    uniform = PairSampler(pooled, NET, seed=3)  # no focus: the draws of before (shipped models reproduce)
    rng = np.random.default_rng(3)
    uniform.images = lambda idx: torch.as_tensor(idx)
    x1, _, _ = uniform.batch(16)
    np.testing.assert_array_equal(x1.numpy(), pooled.ranking.pairs[rng.integers(0, len(pooled.ranking.pairs), 16), 0])

    with pytest.raises(DataError, match="no pair"):
        PairSampler(pooled, NET, focus_demos=[], focus_fraction=0.5)
    for bad in ({"focus_phantom": "x"}, {"focus_fraction": 0.5}, {"focus_phantom": "x", "focus_fraction": 1.5}):
        with pytest.raises(ConfigError, match="focus"):
            TrainConfig(method="mi-gpsr", **bad)


def test_an_unknown_focus_phantom_is_refused_before_training(demos, tmp_path):
    config = _config("mi-gpsr", steps=4, focus_phantom="kidney_seen", focus_fraction=0.5)
    with pytest.raises(SonographerError, match="focus phantom 'kidney_seen' has no training demonstrations"):
        train_reward(demos[:3], [], tmp_path / "m.pt", NET, config, show_progress=False)
    assert not (tmp_path / "m.pt").exists()


def test_soft_labels_from_the_end_pose_scatter_reach_the_sampler_and_the_checkpoint(demos, tmp_path, monkeypatch):
    from sonographer.errors import ConfigError
    from sonographer.models.datasets import pool_demonstrations
    from sonographer.models.ranking import end_pose_scatter
    import sonographer.models.train as train_module

    seen = []
    original = train_module.PairSampler

    def spy(pooled, *args, **kwargs):
        seen.append(pooled.ranking.labels.copy())
        return original(pooled, *args, **kwargs)

    monkeypatch.setattr(train_module, "PairSampler", spy)
    config = TrainConfig(method="mi-gpsr", steps=2, batch_pairs=4, val_every=2, checkpoint_every=50,
                         label_scale_scatter=2.0)
    result = train_reward(demos[:3], demos[3:4], tmp_path / "m.pt", NET, config, show_progress=False)
    pooled = pool_demonstrations(demos[:3])
    scatter = end_pose_scatter([d.X_RefI for d in demos[:3]], [d.phantom for d in demos[:3]],
                               pooled.ranking.distance)
    assert scatter > 0
    assert result.checkpoint.info["label_scale"] == pytest.approx(2.0 * scatter)
    d = pooled.ranking.distances[pooled.ranking.pairs]
    np.testing.assert_allclose(seen[0], 1.0 / (1.0 + np.exp(-(d[:, 0] - d[:, 1]) / (2.0 * scatter))), rtol=1e-5)
    assert 0.0 < seen[0].min() and seen[0].max() < 1.0 and not np.all(np.isin(seen[0], (0.0, 0.5, 1.0)))
    for bad, match in (({"label_scale": -1.0}, "label_scale"), ({"label_scale": 0.1, "label_scale_scatter": 1.0},
                       "not both"), ({"method": "ptr", "label_scale": 0.1}, "ptr")):
        with pytest.raises(ConfigError, match=match):
            TrainConfig(**{"method": "mi-gpsr", **bad})
