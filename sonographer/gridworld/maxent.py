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
The log-likelihood gradient is ``sum_k (counts_k - mu_k)`` (empirical minus expected visitation
counts), followed by plain gradient ascent on the mean over demonstrations.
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
        iterations: gradient-ascent steps.
        learning_rate: step size on the per-demonstration mean log-likelihood gradient.
    """

    iterations: int = 100
    learning_rate: float = 0.5


def _transition_matrix(next_state: np.ndarray) -> scipy.sparse.csr_matrix:
    """Sparse (S * A, S) matrix with a 1 at ((s, a), next(s, a))."""
    S, A = next_state.shape
    return scipy.sparse.csr_matrix((np.ones(S * A), (np.arange(S * A), next_state.reshape(-1))), shape=(S * A, S))


def local_action_probabilities(theta: np.ndarray, next_state: np.ndarray, horizon: int) -> np.ndarray:
    """Backward pass: ``pi[h, b, s, a]`` for ``h = 0 .. horizon`` moves left, shape (H + 1, B, S, A).

    ``theta`` (B, S) are per-cell rewards.  ``pi[0]`` is unused (no move is left) and set uniform.
    """
    theta = np.atleast_2d(np.asarray(theta, dtype=float))
    B, S = theta.shape
    A = next_state.shape[1]
    pi = np.empty((horizon + 1, B, S, A))
    pi[0] = 1.0 / A
    V = theta.copy()
    for h in range(1, horizon + 1):
        after = V[:, next_state]  # V_{h-1}(next(s, a)), (B, S, A); Q_h = r(s) + after
        peak = after.max(axis=2, keepdims=True)
        np.exp(after - peak, out=pi[h])
        total = pi[h].sum(axis=2, keepdims=True)
        pi[h] /= total  # r(s) is common to all actions of s and cancels
        V = theta + (peak + np.log(total))[..., 0]
    return pi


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

    The propagation is linear and the policy depends only on the moves left, so the demonstrations
    of a task are propagated together, aligned on their ends: a start enters the running
    distribution when ``T_k`` moves are left.
    """
    theta = np.atleast_2d(np.asarray(theta, dtype=float))
    B = theta.shape[0]
    S, A = next_state.shape
    starts = np.asarray(starts, dtype=np.int64)
    horizons = np.asarray(horizons, dtype=np.int64)
    owners = np.asarray(owners, dtype=np.int64)
    H = int(horizons.max()) if len(starts) else 0
    pi = local_action_probabilities(theta, next_state, H)
    P_T = _transition_matrix(next_state).T.tocsr()
    D = np.zeros((B, S))
    mu = np.zeros((B, S))
    for left in range(H, -1, -1):
        entering = horizons == left
        np.add.at(D, (owners[entering], starts[entering]), 1.0)
        mu += D
        if left > 0:
            flow = (D[:, :, None] * pi[left]).reshape(B, S * A)
            D = (P_T @ flow.T).T
    return mu


def visitation_counts(demos: Sequence[np.ndarray], n_states: int) -> np.ndarray:
    """Empirical visitation counts (K, S) of demonstrations given as arrays of visited cells."""
    counts = np.zeros((len(demos), n_states))
    for k, demo in enumerate(demos):
        np.add.at(counts[k], np.asarray(demo, dtype=np.int64), 1.0)
    return counts


def maxent_irl(demos_per_task: Sequence[Sequence[np.ndarray]], next_state: np.ndarray,
               config: MaxEntConfig = MaxEntConfig()) -> np.ndarray:
    """Per-cell ME-IRL rewards ``theta`` (B, S), one task per entry of ``demos_per_task``.

    Each task's demonstrations are arrays of visited cells (start first).  Rewards start at 0; a
    constant added to ``theta`` does not change the path distribution, so the result is centred
    (mean 0 per task).
    """
    S = next_state.shape[0]
    demos = [np.asarray(d, dtype=np.int64) for task in demos_per_task for d in task]
    owners = np.array([b for b, task in enumerate(demos_per_task) for _ in task], dtype=np.int64)
    if not demos:
        raise SonographerError("ME-IRL needs at least one demonstration")
    B = len(demos_per_task)
    starts = np.array([d[0] for d in demos])
    horizons = np.array([len(d) - 1 for d in demos])
    empirical = visitation_counts(demos, S)
    per_task = np.bincount(owners, minlength=B).astype(float)[:, None]
    theta = np.zeros((B, S))
    empirical_per_task = np.zeros((B, S))
    np.add.at(empirical_per_task, owners, empirical)
    for _ in range(config.iterations):
        mu = expected_visitation_counts(theta, next_state, starts, horizons, owners)
        theta += config.learning_rate * (empirical_per_task - mu) / per_task
    return theta - theta.mean(axis=1, keepdims=True)
