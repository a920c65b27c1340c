"""Tabular Q-learning, vectorized over a batch of independent grid-world MDPs.

Every function here works on a batch of ``B`` MDPs that share the grid (the move table
``next_state`` of :meth:`GridWorld.next_state_table`) but have their own rewards, so that one numpy
step advances the Q-learning of every target and every reward learner at once.

An MDP of the batch is given by arrays over cells (``S = n_states``):

- ``move_reward (B, S)``: reward for arriving in a cell with a move;
- ``terminal (B, S)`` bool: arriving in such a cell ends the episode (the demonstrator's target);
- ``start_mask (B, S)`` bool: the cells that training episodes start from (uniformly at random).

Q-learning (Watkins): ``Q(s, a) += alpha (r + gamma max_a' Q(s', a') - Q(s, a))`` with the bootstrap
dropped on episode ends (terminal arrival) and kept when an episode is cut at ``max_steps``
(a time limit, not a terminal state).  The behaviour policy is epsilon-greedy; ties between greedy
actions are broken uniformly at random (so an unexplored cell acts like a random walk).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sonographer.errors import SonographerError
from sonographer.gridworld.world import N_MOVES


@dataclass(frozen=True)
class QLearningConfig:
    """Q-learning settings.

    Attributes:
        alpha: learning rate.
        gamma: discount per step.
        epsilon: probability of a uniformly random action (over all actions) in the behaviour policy.
        q_init: initial value of every Q(s, a).
        episodes: number of training episodes.
        max_steps: an episode is cut after this many actions.
    """

    alpha: float = 0.1
    gamma: float = 0.9
    epsilon: float = 0.2
    q_init: float = 0.0
    episodes: int = 500
    max_steps: int = 100

    def __post_init__(self) -> None:
        if not 0.0 < self.alpha <= 1.0:
            raise SonographerError(f"Q-learning alpha must be in (0, 1]; got {self.alpha}")
        if not 0.0 <= self.gamma < 1.0:
            raise SonographerError(f"Q-learning gamma must be in [0, 1); got {self.gamma}")
        if not 0.0 <= self.epsilon <= 1.0:
            raise SonographerError(f"Q-learning epsilon must be in [0, 1]; got {self.epsilon}")
        if self.episodes < 1 or self.max_steps < 1:
            raise SonographerError("Q-learning needs at least one episode of at least one step")


def greedy_actions(q: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Greedy action per row of ``q`` (N, A), ties broken uniformly at random; returns (N,) int."""
    best = q.max(axis=1, keepdims=True)
    ties = q >= best
    return np.argmax(ties * (rng.random(q.shape) + 1e-3), axis=1)


def _sample_cells(mask: np.ndarray, rows: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """One uniformly random cell per entry of ``rows`` among ``mask[row]`` (B, S) bool."""
    weights = mask[rows] * (rng.random((len(rows), mask.shape[1])) + 1e-3)
    return np.argmax(weights, axis=1)


def q_learning(next_state: np.ndarray, move_reward: np.ndarray, terminal: np.ndarray,
               start_mask: np.ndarray, config: QLearningConfig, rng: np.random.Generator) -> np.ndarray:
    """Trains one Q-table per MDP of the batch; returns ``Q`` (B, S, 4).

    Each MDP runs ``config.episodes`` episodes of at most ``config.max_steps`` actions; episodes of
    different MDPs end at different times and restart independently, so the loop runs as many
    vectorized steps as the longest-running MDP needs.
    """
    move_reward = np.asarray(move_reward, dtype=float)
    B, S = move_reward.shape
    terminal = np.broadcast_to(np.asarray(terminal, dtype=bool), (B, S))
    start_mask = np.broadcast_to(np.asarray(start_mask, dtype=bool), (B, S))
    if not start_mask.any(axis=1).all():
        raise SonographerError("every MDP needs at least one start cell")
    Q = np.full((B, S, N_MOVES), float(config.q_init))
    rows = np.arange(B)
    s = _sample_cells(start_mask, rows, rng)
    t = np.zeros(B, dtype=np.int64)
    episode = np.zeros(B, dtype=np.int64)
    active = np.ones(B, dtype=bool)
    while active.any():
        q_s = Q[rows, s]
        a = greedy_actions(q_s, rng)
        explore = rng.random(B) < config.epsilon
        a = np.where(explore, rng.integers(N_MOVES, size=B), a)
        s2 = next_state[s, a]
        r = move_reward[rows, s2]
        done = terminal[rows, s2]
        target = r + config.gamma * np.where(done, 0.0, Q[rows, s2].max(axis=1))
        idx = rows[active]
        Q[idx, s[idx], a[idx]] += config.alpha * (target[idx] - Q[idx, s[idx], a[idx]])
        t += 1
        reset = done | (t >= config.max_steps)
        episode += reset & active
        active = episode < config.episodes
        if reset.any():
            restart = rows[reset]
            s2 = s2.copy()
            s2[restart] = _sample_cells(start_mask, restart, rng)
            t[restart] = 0
        s = s2
    return Q


@dataclass
class Rollouts:
    """Rollouts of K episodes in each of B MDPs.

    Attributes:
        states: (B, K, max_steps + 1) visited cells, start first, padded with -1 after the end.
        lengths: (B, K) number of moves taken.
        reached: (B, K) bool: the episode ended by arriving in a terminal cell.
        final: (B, K) the cell the episode ended in.
    """

    states: np.ndarray
    lengths: np.ndarray
    reached: np.ndarray
    final: np.ndarray

    def trajectory(self, b: int, k: int) -> np.ndarray:
        """The visited cells of episode ``k`` of MDP ``b``, (lengths[b, k] + 1,) int."""
        return self.states[b, k, : self.lengths[b, k] + 1].copy()


def rollout(Q: np.ndarray, next_state: np.ndarray, starts: np.ndarray, terminal: np.ndarray,
            max_steps: int, rng: np.random.Generator, epsilon: float = 0.0) -> Rollouts:
    """Runs the epsilon-greedy policy of ``Q`` (B, S, 4) from ``starts`` (B, K) cells.

    An episode ends on arriving in a ``terminal`` (B, S) cell or after ``max_steps`` moves.
    ``epsilon = 0`` runs the greedy policy (ties broken at random).
    """
    B, S, n_actions = Q.shape
    starts = np.asarray(starts, dtype=np.int64)
    K = starts.shape[1]
    term = np.asarray(terminal, dtype=bool)
    flat_b = np.repeat(np.arange(B), K)
    s = starts.reshape(-1).copy()
    states = np.full((B * K, max_steps + 1), -1, dtype=np.int64)
    states[:, 0] = s
    lengths = np.zeros(B * K, dtype=np.int64)
    reached = term[flat_b, s].copy()
    running = ~reached
    for step in range(max_steps):
        if not running.any():
            break
        a = greedy_actions(Q[flat_b, s], rng)
        if epsilon > 0:
            a = np.where(rng.random(B * K) < epsilon, rng.integers(n_actions, size=B * K), a)
        s = np.where(running, next_state[s, a], s)
        states[running, step + 1] = s[running]
        lengths += running
        arrived = running & term[flat_b, s]
        reached |= arrived
        running &= ~arrived
    shape = (B, K)
    return Rollouts(states.reshape(B, K, -1), lengths.reshape(shape), reached.reshape(shape), s.reshape(shape))
