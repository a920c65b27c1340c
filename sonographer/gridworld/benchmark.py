"""The grid-world benchmark of the paper's Table 1: Q-learning success on each inferred reward map.

For each target kind (point, line) and each of ``repetitions`` random targets:

1. the sub-optimal demonstrator makes 5 (point) or 10 (line) demonstrations (:mod:`.demos`);
2. every method turns them into a reward map over the cells: ``ground_truth`` (1 on the target, 0
   elsewhere), ``me_irl`` (:mod:`.maxent`), ``ptr`` (published constants), ``ptr_score`` (PTR with
   the improved GPSR's loss fix), ``gpsr`` and ``improved`` (:mod:`.learners`);
3. each map becomes a Q-learning task by ONE protocol, the same for every method
   (:func:`.criteria.target_goal_mask`): the map is scaled to [0, 1]; its goal is the set of its
   ``|target|`` best cells (1 for a point, 5 for a line; widened by ``goal_tolerance``); arriving in a
   goal cell pays 1 and ends the episode, every other move pays 0.  For the ground-truth map the goal
   is exactly the target, so the ground-truth row is the plain sparse task;
4. Q-learning trains on it for 500 episodes of at most 100 moves from random starts off the goal;
5. its greedy policy runs from ``starts`` random cells off the true target (the same cells for every
   method); a trial succeeds when the agent stops (its episode ends) on a TRUE target cell within 100
   moves.

Success rate = successful trials / (repetitions x starts), in percent.  For line targets the run
also repeats steps 3-5 with the point-style goal (the map's maximum alone, :func:`.criteria.goal_mask`),
after the main trials and from the same random stream, so it changes none of the main figures.
Every random draw comes from one seed through ``numpy.random.SeedSequence``, so equal seeds give
equal tables.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field

import numpy as np

from sonographer.errors import SonographerError
from sonographer.gridworld.criteria import (argmax_on_target, goal_mask, target_goal_mask,
                                            target_recovered)
from sonographer.gridworld.demos import DemonstratorConfig, make_demonstrations
from sonographer.gridworld.learners import LEARNERS, RankingConfig, encode_cells, fit_ranking_rewards
from sonographer.gridworld.maxent import MaxEntConfig, maxent_irl
from sonographer.gridworld.qlearning import QLearningConfig, q_learning, rollout
from sonographer.gridworld.world import TARGET_KINDS, GridWorld, make_target, random_starts

METHODS: tuple[str, ...] = ("ground_truth", "me_irl", "ptr", "ptr_score", "gpsr", "improved")
"""Methods of the table, in row order."""

ABLATIONS: tuple[str, ...] = ("nearest_end_only", "score_only", "ptr_unit_k")
"""Optional rows (``sonographer gridworld --ablation``): each of the improvement's two changes alone,
and PTR's eq. 4 read literally (``k_re = 1`` on the [0, 1] reward, a loss no pair can meet)."""

ALL_METHODS: tuple[str, ...] = METHODS + ABLATIONS

METHOD_LABELS = {"ground_truth": "Ground truth", "me_irl": "ME-IRL", "ptr": "PTR (published constants)",
                 "ptr_score": "PTR (same fix as improved GPSR)", "gpsr": "GPSR",
                 "improved": "Improved GPSR (ours)", "nearest_end_only": "  ablation: pairing only",
                 "score_only": "  ablation: score loss only",
                 "ptr_unit_k": "  ablation: PTR k_re=1 on [0,1]"}

PAPER_SUCCESS_RATE: dict[str, dict[str, float]] = {
    "ground_truth": {"point": 99.3, "line": 100.0},
    "me_irl": {"point": 9.3, "line": 3.2},
    "ptr": {"point": 47.0, "line": 33.2},
    "gpsr": {"point": 72.0, "line": 84.5},
}
"""The paper's Table 1, percent of 400 trials (its PTR row sits beside ours with published constants)."""

DEMOS_PER_TARGET = {"point": 5, "line": 10}
"""Demonstrations per target, as in the paper."""


@dataclass(frozen=True)
class BenchmarkConfig:
    """Settings of the grid-world benchmark (defaults reproduce the paper's protocol).

    Attributes:
        size: grid side in cells.
        repetitions: random targets per target kind (the paper: 20).
        starts: random evaluation starts per target (the paper: 20).
        demonstrator: how the sub-optimal demonstrations are made.
        evaluation: Q-learning on each inferred reward (the paper: 500 episodes of at most 100 steps).
        maxent: ME-IRL settings.
        ranking: PTR / GPSR / improved training.
        goal_tolerance: widens the target-sized goal by this fraction of the map's range.
        methods: methods to run (ground_truth is always run).
        targets: target kinds to run.
    """

    size: int = 20
    repetitions: int = 20
    starts: int = 20
    demonstrator: DemonstratorConfig = field(default_factory=DemonstratorConfig)
    evaluation: QLearningConfig = field(default_factory=QLearningConfig)
    maxent: MaxEntConfig = field(default_factory=MaxEntConfig)
    ranking: RankingConfig = field(default_factory=RankingConfig)
    goal_tolerance: float = 0.0
    methods: tuple[str, ...] = METHODS
    targets: tuple[str, ...] = TARGET_KINDS

    def __post_init__(self) -> None:
        unknown = [m for m in self.methods if m not in ALL_METHODS]
        if unknown:
            raise SonographerError(
                f"unknown grid-world method {unknown[0]!r}; choose from {', '.join(ALL_METHODS)}")
        unknown = [t for t in self.targets if t not in TARGET_KINDS]
        if unknown:
            raise SonographerError(f"unknown target kind {unknown[0]!r}; choose from {', '.join(TARGET_KINDS)}")
        if self.repetitions < 1 or self.starts < 1:
            raise SonographerError("the benchmark needs at least one repetition and one start")
        if not 0.0 <= self.goal_tolerance < 1.0:
            raise SonographerError(f"goal_tolerance must be in [0, 1); got {self.goal_tolerance}")


def pair_accuracy(reward_map: np.ndarray, target: np.ndarray, cells: np.ndarray, coordinates: np.ndarray) -> float:
    """Fraction of pairs of ``cells`` that ``reward_map`` (S,) orders as the true distance to the target.

    The true order: the cell nearer (Manhattan) to the nearest ``target`` cell is better; pairs at equal
    distance are skipped, a pair with equal rewards counts half.  Used on the cells the
    demonstrations visited (elsewhere a learner has no evidence).
    """
    cells = np.unique(np.asarray(cells, dtype=np.int64))
    goal = coordinates[np.flatnonzero(target)]
    distance = np.abs(coordinates[cells][:, None, :] - goal[None]).sum(axis=2).min(axis=1)
    i, j = np.triu_indices(len(cells), k=1)
    keep = distance[i] != distance[j]
    i, j = i[keep], j[keep]
    if len(i) == 0:
        return float("nan")
    truth = np.sign(distance[j] - distance[i])  # +1: i is nearer, so i should have the larger reward
    predicted = np.sign(reward_map[cells[i]] - reward_map[cells[j]])
    return float(np.mean(np.where(predicted == 0, 0.5, predicted == truth)))


@dataclass
class KindResult:
    """Everything measured for one target kind.

    Attributes:
        targets: (R, S) bool true target masks.
        demos: per repetition, the demonstrations (arrays of cells).
        demonstrator_success: (R,) fraction of the demonstrator's rollouts that reached the target.
        maps: method -> (R, S) raw reward maps.
        ranking_loss: ranking learner -> (R,) final mean pair loss of its networks (nats).
        successes: method -> (R, starts) bool trial outcomes (target-sized goal).
        successes_max_goal: method -> (R, starts) bool trial outcomes with the point-style goal (the
            map's maximum alone); only for targets of more than one cell (lines).
    """

    targets: np.ndarray
    demos: list[list[np.ndarray]]
    demonstrator_success: np.ndarray
    maps: dict[str, np.ndarray]
    ranking_loss: dict[str, np.ndarray] = field(default_factory=dict)
    successes: dict[str, np.ndarray] = field(default_factory=dict)
    successes_max_goal: dict[str, np.ndarray] = field(default_factory=dict)


@dataclass
class BenchmarkResult:
    """The benchmark's outcome: ``success_rate[method][kind]`` in percent, plus the raw material."""

    config: BenchmarkConfig
    seed: int
    kinds: dict[str, KindResult]
    seconds: dict[str, float]

    @property
    def success_rate(self) -> dict[str, dict[str, float]]:
        """Percent of successful trials per method and target kind."""
        return {m: {k: 100.0 * float(r.successes[m].mean()) for k, r in self.kinds.items()}
                for m in self.config_methods}

    @property
    def config_methods(self) -> tuple[str, ...]:
        return tuple(m for m in ALL_METHODS if m in self.config.methods or m == "ground_truth")

    def report(self) -> dict:
        """The JSON report (see docs/gridworld.md for the keys)."""
        per_rep = {m: {k: (100.0 * r.successes[m].mean(axis=1)).tolist() for k, r in self.kinds.items()}
                   for m in self.config_methods}
        argmax = {m: {k: float(np.mean(argmax_on_target(r.maps[m], r.targets))) for k, r in self.kinds.items()}
                  for m in self.config_methods}
        recovered = {m: {k: float(np.mean(target_recovered(r.maps[m], r.targets))) for k, r in self.kinds.items()}
                     for m in self.config_methods}
        visited = {k: _visited_mask(r.demos, r.targets.shape[1]) for k, r in self.kinds.items()}
        recovered_visited = {
            m: {k: float(np.mean(target_recovered(r.maps[m], r.targets, visited[k]))) for k, r in self.kinds.items()}
            for m in self.config_methods}
        demonstrated = {k: float(np.mean((r.targets & visited[k]).sum(axis=1) / r.targets.sum(axis=1)))
                        for k, r in self.kinds.items()}
        max_goal = {m: {k: 100.0 * float(r.successes_max_goal[m].mean()) for k, r in self.kinds.items()
                        if r.successes_max_goal} for m in self.config_methods}
        losses = {m: {k: float(np.mean(r.ranking_loss[m])) for k, r in self.kinds.items()}
                  for m in self.config_methods if m in LEARNERS}
        coordinates = GridWorld(self.config.size).cell_coordinates()
        accuracy = {m: {k: float(np.nanmean([pair_accuracy(r.maps[m][b], r.targets[b], np.concatenate(r.demos[b]),
                                                          coordinates) for b in range(len(r.targets))]))
                        for k, r in self.kinds.items()} for m in self.config_methods}
        return {
            "seed": self.seed,
            "success_rate": self.success_rate,
            "paper_success_rate": PAPER_SUCCESS_RATE,
            "success_rate_per_target": per_rep,
            "map_target_recovered": recovered,
            "map_target_recovered_on_demonstrated_cells": recovered_visited,
            "target_cells_demonstrated": demonstrated,
            "map_argmax_on_target": argmax,
            "success_rate_max_goal": max_goal,
            "ranking_final_loss": losses,
            "map_pair_accuracy": accuracy,
            "trials_per_kind": self.config.repetitions * self.config.starts,
            "demonstrator_success_rate": {k: r.demonstrator_success.tolist() for k, r in self.kinds.items()},
            "demonstration_lengths": {k: [[len(d) - 1 for d in demos] for demos in r.demos]
                                      for k, r in self.kinds.items()},
            "seconds": self.seconds,
            "config": asdict(self.config),
        }


def _visited_mask(demos: list[list[np.ndarray]], n_states: int) -> np.ndarray:
    """(R, S) bool: the cells some demonstration of each repetition visited."""
    mask = np.zeros((len(demos), n_states), dtype=bool)
    for b, task in enumerate(demos):
        mask[b, np.concatenate(task)] = True
    return mask


def run_benchmark(config: BenchmarkConfig = BenchmarkConfig(), seed: int = 0, progress: bool = True) -> BenchmarkResult:
    """Runs the benchmark; deterministic for a seed.  ``progress`` shows tqdm bars on stderr."""
    from tqdm import tqdm

    world = GridWorld(config.size)
    next_state = world.next_state_table()
    coordinates = world.cell_coordinates()
    cells = encode_cells(coordinates, world.size, config.ranking.encoder)
    methods = tuple(m for m in ALL_METHODS if m in config.methods or m == "ground_truth")
    learned = [m for m in methods if m in LEARNERS]
    root = np.random.SeedSequence(seed)
    kind_seeds = dict(zip(TARGET_KINDS, root.spawn(len(TARGET_KINDS))))
    seconds: dict[str, float] = {}
    kinds: dict[str, KindResult] = {}
    eval_rngs: dict[str, tuple[np.random.Generator, np.random.Generator]] = {}
    bar = tqdm(total=len(config.targets) * config.repetitions * (len(learned) + 1) + 1, desc="gridworld",
               disable=not progress, leave=False)
    for kind in config.targets:
        s_target, s_demo, s_rank, s_eval, s_start = (np.random.default_rng(s) for s in kind_seeds[kind].spawn(5))
        start = time.perf_counter()
        targets = np.stack([make_target(world, kind, s_target) for _ in range(config.repetitions)])
        demos, stats = make_demonstrations(world, targets, DEMOS_PER_TARGET[kind], config.demonstrator, s_demo)
        maps = {"ground_truth": targets.astype(float)}
        losses: dict[str, np.ndarray] = {}
        seconds[f"{kind}_demonstrations"] = time.perf_counter() - start
        if "me_irl" in methods:
            start = time.perf_counter()
            maps["me_irl"] = maxent_irl(demos, next_state, config.maxent)
            seconds[f"{kind}_me_irl"] = time.perf_counter() - start
        bar.update(config.repetitions)
        rank_seeds = s_rank.integers(2**31, size=(len(learned), config.repetitions))
        for j, method in enumerate(learned):
            start = time.perf_counter()
            fit = fit_ranking_rewards(method, demos, coordinates, cells, config.ranking, rank_seeds[j])
            maps[method], losses[method] = fit.maps, fit.final_loss
            seconds[f"{kind}_{method}"] = time.perf_counter() - start
            bar.update(config.repetitions)
        kinds[kind] = KindResult(targets, demos, stats["success_rate"], maps, losses)
        eval_rngs[kind] = (s_eval, s_start)

    # Q-learning on every map of every kind at once, then the greedy trials.
    start = time.perf_counter()
    for kind, result in kinds.items():
        s_eval, s_start = eval_rngs[kind]
        stacked = np.concatenate([result.maps[m] for m in methods])
        all_targets = np.tile(result.targets, (len(methods), 1))
        trial_starts = np.stack([random_starts(t, config.starts, s_start) for t in result.targets])
        trial_starts = np.tile(trial_starts, (len(methods), 1))
        goal = target_goal_mask(stacked, all_targets.sum(axis=1), config.goal_tolerance)
        result.successes = _trials(next_state, goal, all_targets, trial_starts, methods, config, s_eval)
        if all_targets.sum(axis=1).max() > 1:  # the point-style goal differs only for lines
            goal = goal_mask(stacked, config.goal_tolerance)
            result.successes_max_goal = _trials(next_state, goal, all_targets, trial_starts, methods, config,
                                                s_eval)
    seconds["q_learning_and_trials"] = time.perf_counter() - start
    bar.update(1)
    bar.close()
    return BenchmarkResult(config, seed, kinds, seconds)


def _trials(next_state: np.ndarray, goal: np.ndarray, targets: np.ndarray, trial_starts: np.ndarray,
            methods: tuple[str, ...], config: BenchmarkConfig, rng: np.random.Generator) -> dict[str, np.ndarray]:
    """Q-learning on the goals (M*R, S), then the greedy trials; method -> (R, starts) bool successes.

    A trial succeeds when the agent's episode ends (it enters a goal cell) on a cell of ``targets``
    (M*R, S) within the step limit.
    """
    start_mask = ~goal | goal.all(axis=1, keepdims=True)
    Q = q_learning(next_state, goal.astype(float), goal, start_mask, config.evaluation, rng)
    runs = rollout(Q, next_state, trial_starts, goal, config.evaluation.max_steps, rng)
    on_target = targets[np.arange(len(goal))[:, None], runs.final]
    success = (runs.reached & on_target).reshape(len(methods), config.repetitions, config.starts)
    return {m: success[i] for i, m in enumerate(methods)}


def format_table(result: BenchmarkResult) -> str:
    """The success-rate table with the paper's figures beside ours, as plain text."""
    rates = result.success_rate
    kinds = list(result.kinds)
    header = f"{'method':<34}" + "".join(f"{k + ' ours':>12}{k + ' paper':>13}" for k in kinds)
    lines = [header, "-" * len(header)]
    for method in result.config_methods:
        row = f"{METHOD_LABELS[method]:<34}"
        for k in kinds:
            paper = PAPER_SUCCESS_RATE.get(method, {}).get(k)
            row += f"{rates[method][k]:>11.1f}%" + (f"{paper:>12.1f}%" if paper is not None else f"{'-':>13}")
        lines.append(row)
    trials = result.config.repetitions * result.config.starts
    lines.append(f"({trials} trials per target kind: {result.config.repetitions} random targets x "
                 f"{result.config.starts} random starts; seed {result.seed})")
    return "\n".join(lines)
