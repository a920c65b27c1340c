"""MINE: the DV bound, the bias-corrected moving average, and a Gaussian closed form."""


import pytest
import torch

from sonographer.models.mine import Mine, MineBenchConfig, donsker_varadhan, estimate_gaussian_mi, gaussian_mi


def test_donsker_varadhan_uses_logsumexp_and_does_not_overflow():
    t_joint = torch.tensor([1.0, 2.0, 3.0])
    t_marg = torch.tensor([1000.0, 1000.0])
    value = donsker_varadhan(t_joint, t_marg)
    assert value.item() == pytest.approx(2.0 - 1000.0)
    assert donsker_varadhan(torch.zeros(4), torch.zeros(4)).item() == pytest.approx(0.0)


def test_statistics_network_output_is_unbounded():
    # The DV bound needs T(x, y) free to take any real value: a squashing output layer would cap the
    # estimate.  Pushing the output bias moves T by exactly that amount, far outside [-1, 1].
    mine = Mine(2, 2, hidden=(8,))
    x, y = torch.randn(16, 2), torch.randn(16, 2)
    with torch.no_grad():
        before = mine.statistics(x, y)
        mine.statistics.net[-1].bias += 50.0
        after = mine.statistics(x, y)
    assert torch.allclose(after - before, torch.full_like(before, 50.0), atol=1e-4)


def test_moving_average_and_corrected_gradient():
    torch.manual_seed(0)
    mine = Mine(1, 1, hidden=(4,), ma_rate=0.25)
    x, y = torch.randn(64, 1), torch.randn(64, 1)
    loss, _ = mine.training_loss(x, y, torch.Generator().manual_seed(1))
    first = mine.ma_et.item()
    with torch.no_grad():
        perm = torch.randperm(64, generator=torch.Generator().manual_seed(1))
        expected_first = torch.exp(mine.statistics(x, y[perm])).mean().item()
    assert first == pytest.approx(expected_first, rel=1e-5)
    loss.backward()
    # The surrogate's gradient w.r.t. the output bias: -(1 - mean(e^T_m) / ma) = 0 on the first step
    # (ma is initialized with the batch mean), since dT/db = 1 for every sample.
    assert mine.statistics.net[-1].bias.grad.item() == pytest.approx(0.0, abs=1e-6)
    # The second batch blends in at rate 0.25.
    x2, y2 = torch.randn(64, 1) * 2, torch.randn(64, 1)
    with torch.no_grad():
        perm = torch.randperm(64, generator=torch.Generator().manual_seed(2))
        batch_mean = torch.exp(mine.statistics(x2, y2[perm])).mean().item()
    mine.zero_grad()
    loss, _ = mine.training_loss(x2, y2, torch.Generator().manual_seed(2))
    assert mine.ma_et.item() == pytest.approx(0.75 * first + 0.25 * batch_mean, rel=1e-5)
    loss.backward()
    # Now the bias gradient is -(1 - batch_mean / ma): the moving average, not the batch, normalizes it.
    ma = mine.ma_et.item()
    assert mine.statistics.net[-1].bias.grad.item() == pytest.approx(-(1 - batch_mean / ma), rel=1e-4, abs=1e-6)


def test_closed_form_gaussian_mi():
    assert gaussian_mi(1, 0.5) == pytest.approx(0.143841, abs=1e-6)
    assert gaussian_mi(20, 0.9) == pytest.approx(16.6073, abs=1e-3)
    assert gaussian_mi(3, 0.0) == 0.0


def test_mine_recovers_one_dimensional_gaussian_mi():
    result = estimate_gaussian_mi(1, 0.5, MineBenchConfig(steps=800, batch=256, hidden=(64, 64), eval_samples=16384))
    assert result["estimate"] == pytest.approx(result["true_mi"], abs=0.03)
    assert set(result) == {"d", "rho", "true_mi", "estimate", "steps", "seconds"}
