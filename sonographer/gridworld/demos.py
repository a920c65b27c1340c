"""Sub-optimal demonstrations: a briefly trained Q-learning demonstrator, as in the paper.

The demonstrator learns the sparse ground-truth task (reward 1 on arriving in a target cell, 0
elsewhere, the episode ends on the target) with tabular Q-learning for only 50 episodes of at most
100 steps, so its policy is poor away from the paths it happened to explore.  Demonstrations are its
epsilon-greedy rollouts (the same behaviour policy it learned with, ties at random) from uniformly
random start cells off the target; only rollouts that end on the target within 100 steps are kept (a
demonstrator this weak reaches the target from only about a quarter to a third of the starts), until
5 demonstrations (point target) or 10 (line target) are collected.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from sonographer.errors import SonographerError
from sonographer.gridworld.qlearning import QLearningConfig, q_learning, rollout
from sonographer.gridworld.world import GridWorld


@dataclass(frozen=True)
class DemonstratorConfig:
    """How the sub-optimal demonstrations are made.

    Attributes:
        q_learning: the demonstrator's Q-learning (the paper: 50 episodes of at most 100 steps).
        epsilon: exploration of the demonstrator while it demonstrates.
        max_steps: a demonstration that has not reached the target after this many moves is dropped.
        batch: rollouts tried per MDP per round.
        max_rounds: give up (error) after this many rounds without enough successful rollouts.
    """

    q_learning: QLearningConfig = field(
        default_factory=lambda: QLearningConfig(alpha=0.1, gamma=0.9, epsilon=0.1, episodes=50, max_steps=100))
    epsilon: float = 0.1
    max_steps: int = 100
    batch: int = 64
    max_rounds: int = 100


def make_demonstrations(world: GridWorld, targets: np.ndarray, counts: np.ndarray | int,
                        config: DemonstratorConfig, rng: np.random.Generator) -> tuple[list[list[np.ndarray]], dict]:
    """Sub-optimal demonstrations for a batch of targets.

    Args:
        world: the grid.
        targets: (B, S) bool target masks.
        counts: demonstrations wanted per target, (B,) or one int.
        config: demonstrator settings.
        rng: random generator (training, starts and rollouts).

    Returns:
        (demos, stats): ``demos[b]`` is a list of ``counts[b]`` int arrays of visited cells, start first,
        each ending on a cell of ``targets[b]``; ``stats`` holds ``success_rate`` (B,), the fraction of
        the demonstrator's rollouts that reached the target.
    """
    targets = np.asarray(targets, dtype=bool)
    B = targets.shape[0]
    counts = np.broadcast_to(np.asarray(counts, dtype=np.int64), (B,))
    next_state = world.next_state_table()
    Q = q_learning(next_state, targets.astype(float), targets, ~targets, config.q_learning, rng)
    demos: list[list[np.ndarray]] = [[] for _ in range(B)]
    tried = np.zeros(B, dtype=np.int64)
    succeeded = np.zeros(B, dtype=np.int64)
    free = ~targets
    for _ in range(config.max_rounds):
        need = np.array([len(d) < c for d, c in zip(demos, counts)])
        if not need.any():
            break
        starts = np.stack([np.flatnonzero(free[b])[rng.integers(free[b].sum(), size=config.batch)]
                           for b in range(B)])
        runs = rollout(Q, next_state, starts, targets, config.max_steps, rng, epsilon=config.epsilon)
        for b in np.flatnonzero(need):
            tried[b] += config.batch
            succeeded[b] += int(runs.reached[b].sum())
            for k in np.flatnonzero(runs.reached[b]):
                if len(demos[b]) < counts[b]:
                    demos[b].append(runs.trajectory(b, k))
    short = [b for b in range(B) if len(demos[b]) < counts[b]]
    if short:
        raise SonographerError(
            f"the demonstrator reached the target too rarely for target {short[0]} "
            f"({len(demos[short[0]])} of {counts[short[0]]} demonstrations after "
            f"{config.max_rounds * config.batch} tries); raise max_rounds or the demonstrator's episodes")
    return demos, {"success_rate": succeeded / np.maximum(tried, 1)}
