"""MINE: the mutual information neural estimator (Belghazi et al. 2018), as used by MI-GPSR.

The Donsker-Varadhan lower bound of I(X; Y) with a statistics network T:

    I_hat = mean_i T(x_i, y_i) - log mean_i exp(T(x_i, y~_i))

where (x_i, y_i) are joint samples and (x_i, y~_i) samples of the product of the marginals (y shuffled
within the batch).  The marginal term is computed with ``logsumexp`` (no overflow).  T ends in a LINEAR
layer: an output non-linearity (the public MI-GPSR code ends in a leaky ReLU) biases the estimate low.

Training T maximizes the bound with the bias-corrected gradient of the paper by Belghazi et al.: the
gradient of log E[e^T] is E[grad e^T] / E[e^T]; the mini-batch denominator is replaced by an exponential
moving average ``ma`` of E[e^T], i.e. T is trained on the surrogate
``-(mean T_joint - mean(e^T_marginal) / ma)`` whose gradient is the corrected one.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import torch
from torch import nn


class MineStatistics(nn.Module):
    """The statistics network T(x, y): an MLP on [x, y] with ELU hidden layers and a linear output."""

    def __init__(self, x_dim: int, y_dim: int, hidden: tuple[int, ...] = (256, 256)):
        super().__init__()
        layers: list[nn.Module] = []
        d = x_dim + y_dim
        for h in hidden:
            layers += [nn.Linear(d, h), nn.ELU()]
            d = h
        layers.append(nn.Linear(d, 1))  # linear output layer
        self.net = nn.Sequential(*layers)

    def forward(self, x: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
        """T for each pair, (B,)."""
        return self.net(torch.cat([x, y], dim=1)).squeeze(-1)


def donsker_varadhan(t_joint: torch.Tensor, t_marginal: torch.Tensor) -> torch.Tensor:
    """The DV bound ``mean(t_joint) - (logsumexp(t_marginal) - log n)`` (nats)."""
    n = t_marginal.shape[0]
    return t_joint.mean() - (torch.logsumexp(t_marginal, dim=0) - math.log(n))


class Mine(nn.Module):
    """A MINE estimator of I(X; Y) with a moving-average bias-corrected training loss.

    Args:
        x_dim, y_dim: sizes of the two variables.
        hidden: hidden widths of T.
        ma_rate: rate of the exponential moving average of E[e^T] (0.01 as in Belghazi et al.).
    """

    def __init__(self, x_dim: int, y_dim: int, hidden: tuple[int, ...] = (256, 256), ma_rate: float = 0.01):
        super().__init__()
        self.statistics = MineStatistics(x_dim, y_dim, hidden)
        self.ma_rate = ma_rate
        self.register_buffer("ma_et", torch.tensor(float("nan")))

    @staticmethod
    def shuffled(y: torch.Tensor, generator: torch.Generator | None = None) -> torch.Tensor:
        """y with its rows permuted: samples of the product of the marginals when paired with x."""
        perm = torch.randperm(y.shape[0], generator=generator).to(y.device)
        return y[perm]

    def lower_bound(self, x: torch.Tensor, y: torch.Tensor, generator: torch.Generator | None = None
                    ) -> torch.Tensor:
        """The DV estimate of I(X; Y) on a batch (differentiable in x, y and T), nats."""
        return donsker_varadhan(self.statistics(x, y), self.statistics(x, self.shuffled(y, generator)))

    def training_loss(self, x: torch.Tensor, y: torch.Tensor, generator: torch.Generator | None = None
                      ) -> tuple[torch.Tensor, float]:
        """The bias-corrected surrogate loss for T (minimize it) and the batch's DV estimate (float).

        Pass detached x and y when only T should learn.  Updates the moving average of E[e^T].
        """
        t_joint = self.statistics(x, y)
        t_marg = self.statistics(x, self.shuffled(y, generator))
        n = t_marg.shape[0]
        log_mean_et = torch.logsumexp(t_marg, dim=0) - math.log(n)
        mean_et = log_mean_et.detach().exp()
        with torch.no_grad():
            if torch.isnan(self.ma_et) or not torch.isfinite(self.ma_et):
                self.ma_et.copy_(mean_et)
            else:
                self.ma_et.mul_(1.0 - self.ma_rate).add_(self.ma_rate * mean_et)
        # grad of exp(log_mean_et) / ma = grad E[e^T] / ma: the corrected gradient of log E[e^T].
        surrogate = t_joint.mean() - torch.exp(log_mean_et - torch.log(self.ma_et.clamp_min(1e-30)))
        estimate = float(t_joint.mean().detach() - log_mean_et.detach())
        return -surrogate, estimate


def gaussian_mi(d: int, rho: float) -> float:
    """Closed-form MI of d independent pairs of correlated unit Gaussians: -(d/2) log(1 - rho^2), nats."""
    return -0.5 * d * math.log(1.0 - rho**2)


def correlated_gaussians(n: int, d: int, rho: float, generator: torch.Generator) -> tuple[torch.Tensor, torch.Tensor]:
    """n samples of (x, y), each (n, d): x ~ N(0, I), y = rho x + sqrt(1 - rho^2) e, e ~ N(0, I)."""
    x = torch.randn(n, d, generator=generator)
    e = torch.randn(n, d, generator=generator)
    return x, rho * x + math.sqrt(1.0 - rho**2) * e


@dataclass
class MineBenchConfig:
    """Settings of the Gaussian MINE benchmark.

    Attributes:
        steps: optimizer steps; batch: samples per step; lr: Adam learning rate;
        eval_samples: fresh samples on which the final estimate is computed (in chunks of ``batch`` x 8).
    """

    steps: int = 3000
    batch: int = 256
    lr: float = 1e-3
    hidden: tuple[int, ...] = (256, 256)
    eval_samples: int = 65536

    def __post_init__(self) -> None:
        from sonographer.errors import ConfigError

        for name, low in (("steps", 1), ("batch", 2), ("eval_samples", 2)):
            if int(getattr(self, name)) < low:
                raise ConfigError(f"MINE bench {name} must be at least {low}, got {getattr(self, name)}")
        if not (math.isfinite(self.lr) and self.lr > 0.0):
            raise ConfigError(f"MINE bench lr must be a finite number > 0, got {self.lr}")
        if not self.hidden or any(int(h) < 1 for h in self.hidden):
            raise ConfigError(f"MINE bench hidden widths must be positive, got {self.hidden}")


def estimate_gaussian_mi(d: int, rho: float, config: MineBenchConfig = MineBenchConfig(), seed: int = 0,
                         progress=None) -> dict:
    """Trains MINE on correlated Gaussians and returns ``{d, rho, true_mi, estimate, steps, seconds}``.

    The estimate is the DV bound of the trained T on ``eval_samples`` fresh samples (marginal samples
    drawn by an independent permutation), nats.
    """
    torch.manual_seed(seed)
    generator = torch.Generator().manual_seed(seed)
    mine = Mine(d, d, config.hidden)
    optimizer = torch.optim.Adam(mine.parameters(), lr=config.lr)
    start = time.perf_counter()
    for _ in range(config.steps):
        x, y = correlated_gaussians(config.batch, d, rho, generator)
        loss, _ = mine.training_loss(x, y, generator)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        if progress is not None:
            progress.update(1)
    with torch.no_grad():
        x, y = correlated_gaussians(config.eval_samples, d, rho, generator)
        estimate = float(mine.lower_bound(x, y, generator))
    seconds = time.perf_counter() - start
    return {"d": d, "rho": rho, "true_mi": gaussian_mi(d, rho), "estimate": estimate, "steps": config.steps,
            "seconds": seconds}


def run_mine_bench(dims=(1, 20), rhos=(0.0, 0.5, 0.9), config: MineBenchConfig = MineBenchConfig(),
                   seed: int = 0, show_progress: bool = True) -> list[dict]:
    """All Gaussian cases of ``sonographer bench mine``; one dict per (d, rho).  ConfigError for a dimension
    below 1 or a correlation outside (-1, 1) (the closed-form MI is infinite at |rho| = 1)."""
    from tqdm import tqdm

    from sonographer.errors import ConfigError

    config.__post_init__()  # the caller may have changed fields (e.g. steps) after construction
    bad_d = [d for d in dims if int(d) < 1]
    bad_rho = [r for r in rhos if not (math.isfinite(r) and -1.0 < r < 1.0)]
    if bad_d or bad_rho:
        raise ConfigError(f"MINE bench needs dimensions >= 1 and correlations in (-1, 1); got dims {list(dims)}, "
                          f"rhos {list(rhos)}")

    cases = []
    with tqdm(total=len(dims) * len(rhos) * config.steps, desc="MINE bench", disable=not show_progress,
              unit="step") as bar:
        for d in dims:
            for rho in rhos:
                cases.append(estimate_gaussian_mi(d, rho, config, seed, bar))
    return cases


__all__ = ["MineStatistics", "Mine", "donsker_varadhan", "gaussian_mi", "correlated_gaussians",
           "MineBenchConfig", "estimate_gaussian_mi", "run_mine_bench"]
