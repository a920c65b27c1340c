"""Tabular maximum-entropy IRL (Ziebart et al., AAAI 2008), batched over several grid-world tasks.

Variant: Ziebart's Algorithm 1 for deterministic dynamics with

- one-hot state features, so the reward is a free parameter per cell, ``r(s) = theta[s]``;
- a path's reward the sum of ``r`` over every cell it visits, start included;
- a finite horizon equal to each demonstration's own number of moves ``T_k`` and no terminal states
  (giving the learner the target as a terminal state would hand it the answer);
- the start distribution of demonstration k its own start cell.

Backward pass (log space, ``h`` = moves left):
``V_0(s) = r(s)``, ``Q_h(s, a) = r(s) + V_{h-1}(next(s, a))``, ``V_h(s) = logsumexp_a Q_h(s, a)``,
local action probabilities ``pi_h(a | s) = exp(Q_h(s, a) - V_h(s))``.
Forward pass: ``D_0 = onehot(start_k)``, ``D_{t+1}(s') = sum_{s, a: next(s, a) = s'} D_t(s) pi_{T_k - t}(a | s)``;
expected visitation counts ``mu_k = sum_{t=0}^{T_k} D_t``.
The log-likelihood of demonstration k is ``sum_t r(s_t) - V_{T_k}(start_k)`` and its gradient
``counts_k - mu_k`` (empirical minus expected visitation counts).  The reward maximizes the mean
log-likelihood over each task's demonstrations minus a small L2 penalty ``l2 / 2 |theta|^2`` (a
Gaussian prior; without it the reward of never-visited cells would run to minus infinity), solved
with L-BFGS (concave objective, all tasks in one separable problem) to its gradient tolerance.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np
import scipy.sparse

from sonographer.errors import SonographerError


@dataclass(frozen=True)
class MaxEntConfig:
    """ME-IRL settings.

    Attributes:
        iterations: the most L-BFGS iterations.
        l2: weight of the L2 penalty on the per-cell rewards.
        tolerance: stop when every gradient component is below this (visits per demonstration).
    """

    iterations: int = 100
    l2: float = 0.01
    tolerance: float = 1e-4


def _transition_matrix(next_state: np.ndarray) -> scipy.sparse.csr_matrix:
    """Sparse (S * A, S) matrix with a 1 at ((s, a), next(s, a))."""
    S, A = next_state.shape
    return scipy.sparse.csr_matrix((np.ones(S * A), (np.arange(S * A), next_state.reshape(-1))), shape=(S * A, S))


def _backward(theta: np.ndarray, next_state: np.ndarray, horizon: int) -> tuple[np.ndarray, np.ndarray]:
    """Backward pass: local action probabilities (H + 1, B, S, A) and soft values V_h (H + 1, B, S)."""
    theta = np.atleast_2d(np.asarray(theta, dtype=float))
    B, S = theta.shape
    A = next_state.shape[1]
    pi = np.empty((horizon + 1, B, S, A))
    values = np.empty((horizon + 1, B, S))
    pi[0] = 1.0 / A
    values[0] = theta
    for h in range(1, horizon + 1):
        after = values[h - 1][:, next_state]  # V_{h-1}(next(s, a)), (B, S, A); Q_h = r(s) + after
        peak = after.max(axis=2, keepdims=True)
        np.exp(after - peak, out=pi[h])
        total = pi[h].sum(axis=2, keepdims=True)
        pi[h] /= total  # r(s) is common to all actions of s and cancels
        values[h] = theta + (peak + np.log(total))[..., 0]
    return pi, values


def _forward(pi: np.ndarray, next_state: np.ndarray, starts: np.ndarray, horizons: np.ndarray,
             owners: np.ndarray) -> np.ndarray:
    """Forward pass: expected visitation counts (B, S) summed over each task's demonstrations.

    The propagation is linear and the policy depends only on the moves left, so the demonstrations
    of a task are propagated together, aligned on their ends: a start enters the running
    distribution when ``T_k`` moves are left.
    """
    B, S, A = pi.shape[1:]
    P_T = _transition_matrix(next_state).T.tocsr()
    D = np.zeros((B, S))
    mu = np.zeros((B, S))
    H = int(horizons.max()) if len(starts) else 0
    for left in range(H, -1, -1):
        entering = horizons == left
        np.add.at(D, (owners[entering], starts[entering]), 1.0)
        mu += D
        if left > 0:
            flow = (D[:, :, None] * pi[left]).reshape(B, S * A)
            D = (P_T @ flow.T).T
    return mu


def local_action_probabilities(theta: np.ndarray, next_state: np.ndarray, horizon: int) -> np.ndarray:
    """Backward pass: ``pi[h, b, s, a]`` for ``h = 0 .. horizon`` moves left, shape (H + 1, B, S, A).

    ``theta`` (B, S) are per-cell rewards.  ``pi[0]`` is unused (no move is left) and set uniform.
    """
    return _backward(theta, next_state, horizon)[0]


def expected_visitation_counts(theta: np.ndarray, next_state: np.ndarray, starts: np.ndarray,
                               horizons: np.ndarray, owners: np.ndarray) -> np.ndarray:
    """Forward pass: expected visitation counts (B, S) of each task's demonstrations.

    Args:
        theta: (B, S) per-cell rewards of B tasks.
        next_state: (S, A) move table.
        starts: (K,) start cell of each demonstration.
        horizons: (K,) number of moves ``T_k`` of each demonstration.
        owners: (K,) the task b of each demonstration.

    Returns:
        (B, S): for task b, the sum over its demonstrations k of the expected number of visits of each
        cell by a path of ``T_k`` moves from ``starts[k]`` under the maximum-entropy path distribution
        of ``theta[b]`` (row b sums to ``sum_k (T_k + 1)``).
    """
    starts = np.asarray(starts, dtype=np.int64)
    horizons = np.asarray(horizons, dtype=np.int64)
    owners = np.asarray(owners, dtype=np.int64)
    H = int(horizons.max()) if len(starts) else 0
    return _forward(_backward(theta, next_state, H)[0], next_state, starts, horizons, owners)


def maxent_objective(theta: np.ndarray, next_state: np.ndarray, demos: Sequence[np.ndarray],
                     owners: np.ndarray, l2: float = 0.0) -> tuple[float, np.ndarray]:
    """Negative penalized mean log-likelihood and its gradient with respect to ``theta`` (B, S).

    The objective is ``sum_b [ -(1 / K_b) sum_{k in b} log P(demo_k) + l2 / 2 |theta_b|^2 ]``.
    """
    theta = np.atleast_2d(np.asarray(theta, dtype=float))
    B, S = theta.shape
    owners = np.asarray(owners, dtype=np.int64)
    starts = np.array([d[0] for d in demos], dtype=np.int64)
    horizons = np.array([len(d) - 1 for d in demos], dtype=np.int64)
    per_task = np.bincount(owners, minlength=B).astype(float)
    empirical = np.zeros((B, S))
    np.add.at(empirical, owners, visitation_counts(demos, S))
    pi, values = _backward(theta, next_state, int(horizons.max()))
    mu = _forward(pi, next_state, starts, horizons, owners)
    log_z = np.bincount(owners, weights=values[horizons, owners, starts], minlength=B)
    log_likelihood = (empirical * theta).sum(axis=1) - log_z
    value = float(np.sum(-log_likelihood / per_task + 0.5 * l2 * (theta**2).sum(axis=1)))
    gradient = -(empirical - mu) / per_task[:, None] + l2 * theta
    return value, gradient


def visitation_counts(demos: Sequence[np.ndarray], n_states: int) -> np.ndarray:
    """Empirical visitation counts (K, S) of demonstrations given as arrays of visited cells."""
    counts = np.zeros((len(demos), n_states))
    for k, demo in enumerate(demos):
        np.add.at(counts[k], np.asarray(demo, dtype=np.int64), 1.0)
    return counts


def maxent_irl(demos_per_task: Sequence[Sequence[np.ndarray]], next_state: np.ndarray,
               config: MaxEntConfig = MaxEntConfig()) -> np.ndarray:
    """Per-cell ME-IRL rewards ``theta`` (B, S), one task per entry of ``demos_per_task``.

    Each task's demonstrations are arrays of visited cells (start first).  Rewards start at 0 and are
    fitted by L-BFGS on :func:`maxent_objective`; a constant added to ``theta`` does not change the
    path distribution, so the result is centred (mean 0 per task).
    """
    from scipy.optimize import minimize

    S = next_state.shape[0]
    demos = [np.asarray(d, dtype=np.int64) for task in demos_per_task for d in task]
    owners = np.array([b for b, task in enumerate(demos_per_task) for _ in task], dtype=np.int64)
    if not demos:
        raise SonographerError("ME-IRL needs at least one demonstration")
    B = len(demos_per_task)

    def objective(flat: np.ndarray) -> tuple[float, np.ndarray]:
        value, gradient = maxent_objective(flat.reshape(B, S), next_state, demos, owners, config.l2)
        return value, gradient.reshape(-1)

    solution = minimize(objective, np.zeros(B * S), jac=True, method="L-BFGS-B",
                        options={"maxiter": config.iterations, "gtol": config.tolerance})
    theta = solution.x.reshape(B, S)
    return theta - theta.mean(axis=1, keepdims=True)
