"""Ranking reward learners on grid states: PTR, GPSR and the improved nearest-end GPSR on scores.

These reuse the image learners' ranking code (:mod:`sonographer.models.ranking`: the generalized
global distance, the spatial and temporal pair labels, the ranking logits and BCE) and their reward
FCN (:class:`sonographer.models.networks.RewardHead`); only the encoder differs: a cell is encoded as
a one-hot vector over the grid (default) or as its ``(row, col)`` scaled to [-1, 1]
(:func:`encode_cells`), the grid-world counterpart of an image's latent code.  The spatial cue of
the labels (the "probe pose") is the cell's ``(row, col)``.

Every learner has the same network and the same training; they differ only in the pairs and the loss
(:data:`LEARNERS`):

- **PTR** (Burke et al., paper section III-A): pairs of frames within each demonstration, the later
  frame labelled better.  Two variants, neither handicapped against GPSR:

  * ``ptr`` (published constants): BCE on ``sigmoid(k_re (r2 - r1))`` on the [0, 1] reward with the
    paper's one published ``k_re = 10`` (eq. 10), i.e. exactly GPSR's loss; only the pairs differ.
    Eq. 4 writes PTR's Bernoulli without a coefficient, but on a [0, 1] reward ``k_re = 1`` cannot
    satisfy any pair (``sigmoid(1) = 0.73`` at best, a loss floor of 0.31 per pair, see
    :func:`pair_loss_floor`); that literal reading is the ablation ``ptr_unit_k``;
  * ``ptr_score`` (the same fix as improved GPSR): BCE on ``sigmoid(s2 - s1)`` on the FCN's
    pre-sigmoid score.
- **GPSR** (paper section III-B): the generalized global distance of every frame to *its own*
  demonstration's end (eqs. 1-3 on 2-D coordinates: one translational group), all pairs over all
  demonstrations labelled by distance, ``P(g = 1) = sigmoid(10 (r2 - r1))`` (eq. 10, ``k_re = 10``).
- **improved** (ours, see ``docs/gridworld.md``), two changes to GPSR:

  1. pairing: the distance of every frame to the *nearest* end of any demonstration.  Every
     demonstration ends on a standard view, so the nearest end is the best evidence of where one is;
     for a point target this equals GPSR's distance, for a line it no longer ranks a frame lying on
     the line far from its own demonstration's end as bad;
  2. loss: the BCE acts on the FCN's pre-sigmoid score ``s`` (``r = sigmoid(s)``),
     ``P(g = 1) = sigmoid(s2 - s1)`` (Bradley-Terry).  On the bounded reward the sigmoid saturates
     near 1, the gradient that should order the best cells vanishes, and the maximum of the map
     lands on a neighbour of the target for some initializations; on the score it never saturates.
     The map is the score (a monotone function of the reward).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from sonographer.errors import SonographerError

PAIRINGS = ("temporal", "own_end", "nearest_end")
"""How pairs are labelled: by time within a demonstration (PTR), by the generalized distance to the
frame's own demonstration end (GPSR), or by the distance to the nearest end of any demonstration."""


@dataclass(frozen=True)
class LearnerSpec:
    """What distinguishes the ranking learners.

    Attributes:
        pairing: one of :data:`PAIRINGS`.
        on_score: the BCE acts on the FCN's pre-sigmoid score instead of the [0, 1] reward.
        k_re: the ranking-loss coefficient, ``P(g = 1) = sigmoid(k_re (x2 - x1))``.
    """

    pairing: str
    on_score: bool
    k_re: float


LEARNERS: dict[str, LearnerSpec] = {
    # PTR with the paper's published loss constant (k_re = 10 on the [0, 1] reward, as GPSR).
    "ptr": LearnerSpec("temporal", on_score=False, k_re=10.0),
    # PTR with the same loss fix as the improved GPSR (Bradley-Terry on the pre-sigmoid score).
    "ptr_score": LearnerSpec("temporal", on_score=True, k_re=1.0),
    "gpsr": LearnerSpec("own_end", on_score=False, k_re=10.0),
    "improved": LearnerSpec("nearest_end", on_score=True, k_re=1.0),
    # Ablations of the improvement: each of its two changes alone.
    "nearest_end_only": LearnerSpec("nearest_end", on_score=False, k_re=10.0),
    "score_only": LearnerSpec("own_end", on_score=True, k_re=1.0),
    # PTR's eq. 4 read literally: k_re = 1 on the [0, 1] reward, a loss no pair can meet.
    "ptr_unit_k": LearnerSpec("temporal", on_score=False, k_re=1.0),
}
"""The ranking learners by name."""


def pair_loss_floor(spec: LearnerSpec) -> float:
    """The smallest BCE a learner can reach on one strictly ordered pair (label 1), in nats.

    On the [0, 1] reward the logit ``k_re (r2 - r1)`` is at most ``k_re``, so the loss is at least
    ``log(1 + exp(-k_re))`` (0.313 for ``k_re = 1``, 4.5e-5 for ``k_re = 10``); on the unbounded score
    the infimum is 0.
    """
    if spec.on_score:
        return 0.0
    return float(np.log1p(np.exp(-spec.k_re)))


@dataclass(frozen=True)
class RankingConfig:
    """Training of a ranking reward learner on grid states.

    Attributes:
        encoder: the state encoder (:data:`ENCODERS`).
        hidden: hidden layer sizes of the :class:`RewardHead`.
        steps: Adam steps, each over all labelled pairs.
        learning_rate: Adam learning rate.
    """

    encoder: str = "onehot"
    hidden: tuple[int, ...] = (64, 32)
    steps: int = 300
    learning_rate: float = 1e-2


ENCODERS = ("onehot", "coordinates")
"""State encoders: a one-hot vector per cell, or the cell's (row, col) scaled to [-1, 1]."""


def encode_cells(coordinates: np.ndarray, size: int, encoder: str = "coordinates") -> np.ndarray:
    """Encodes ``(row, col)`` coordinates (N, 2) of a ``size`` x ``size`` grid.

    ``"coordinates"``: (N, 2) floats in [-1, 1]; ``"onehot"``: (N, size * size) indicator of the cell.
    """
    coordinates = np.asarray(coordinates)
    if encoder == "coordinates":
        return coordinates.astype(np.float32) / (size - 1) * 2.0 - 1.0
    if encoder == "onehot":
        out = np.zeros((len(coordinates), size * size), dtype=np.float32)
        out[np.arange(len(coordinates)), coordinates[:, 0] * size + coordinates[:, 1]] = 1.0
        return out
    raise SonographerError(f"unknown grid-world encoder {encoder!r}; choose one of {', '.join(ENCODERS)}")


def nearest_end_distances(demonstrations: Sequence[np.ndarray]) -> list[np.ndarray]:
    """Euclidean distance (N_k,) of every state of every demonstration (N_k, d) to the nearest end state.

    The generalized distance of :mod:`sonographer.models.ranking` with a single translational group
    is this distance divided by a constant, so the pair labels are the same.
    """
    ends = np.stack([np.asarray(d, dtype=float)[-1] for d in demonstrations])
    return [np.linalg.norm(np.asarray(d, dtype=float)[:, None, :] - ends[None], axis=2).min(axis=1)
            for d in demonstrations]


def ranking_pairs(pairing: str, demonstrations: Sequence[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Labelled pairs ``(pairs (P, 2), g (P,))`` of a ranking learner over the pooled frames.

    Args:
        pairing: one of :data:`PAIRINGS`.
        demonstrations: per demonstration its states as poses, here cell coordinates (N_k, 2), in time
            order; pooled index i is frame i of the demonstrations concatenated in order.
    """
    from sonographer.models import ranking

    if pairing == "temporal":
        pairs, labels = ranking.temporal_pairs([len(d) for d in demonstrations])
    elif pairing == "own_end":
        distances, _ = ranking.generalized_distances(demonstrations)
        pairs, labels = ranking.spatial_pair_labels(np.concatenate(distances))
    elif pairing == "nearest_end":
        pairs, labels = ranking.spatial_pair_labels(np.concatenate(nearest_end_distances(demonstrations)))
    else:
        raise SonographerError(f"unknown pairing {pairing!r}; choose one of {', '.join(PAIRINGS)}")
    return pairs, labels


def cell_pair_weights(cells: np.ndarray, pairs: np.ndarray,
                      labels: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Aggregates frame pairs into pairs of distinct cells with soft labels and counts.

    Frames in the same cell share the network's output, and the BCE is linear in the label, so the
    mean loss over all frame pairs equals the count-weighted loss over distinct cell pairs with the
    mean label.  Pairs of frames in the same cell carry no ranking information and are dropped.

    Args:
        cells: (M,) cell of every pooled frame.
        pairs: (P, 2) pooled frame pairs; labels: (P,) g in {0, 0.5, 1}.

    Returns:
        (unique_cells (U,), cell_pairs (Q, 2) indices into unique_cells with first < second,
        mean labels (Q,), counts (Q,)).
    """
    unique, inverse = np.unique(np.asarray(cells, dtype=np.int64), return_inverse=True)
    a, b = inverse[pairs[:, 0]], inverse[pairs[:, 1]]
    g = np.asarray(labels, dtype=float)
    keep = a != b
    a, b, g = a[keep], b[keep], g[keep]
    swap = a > b
    a, b = np.where(swap, b, a), np.where(swap, a, b)
    g = np.where(swap, 1.0 - g, g)
    keys, index = np.unique(a * len(unique) + b, return_inverse=True)
    counts = np.bincount(index, minlength=len(keys)).astype(float)
    mean_g = np.bincount(index, weights=g, minlength=len(keys)) / counts
    return unique, np.stack(np.divmod(keys, len(unique)), axis=1), mean_g, counts


@dataclass(frozen=True)
class RankingFit:
    """The outcome of :func:`fit_ranking_rewards`.

    Attributes:
        maps: (B, S) float scores (or rewards) of every cell.
        final_loss: (B,) each task's mean pair BCE (nats) at the last training step.
    """

    maps: np.ndarray
    final_loss: np.ndarray


def train_ranking_rewards(method: str, demos_per_task: Sequence[Sequence[np.ndarray]], coordinates: np.ndarray,
                          features: np.ndarray, config: RankingConfig = RankingConfig(),
                          seeds: Sequence[int] | None = None, map_scores: bool = True) -> np.ndarray:
    """The reward maps (B, S) of :func:`fit_ranking_rewards` (same arguments)."""
    return fit_ranking_rewards(method, demos_per_task, coordinates, features, config, seeds, map_scores).maps


def fit_ranking_rewards(method: str, demos_per_task: Sequence[Sequence[np.ndarray]], coordinates: np.ndarray,
                        features: np.ndarray, config: RankingConfig = RankingConfig(),
                        seeds: Sequence[int] | None = None, map_scores: bool = True) -> RankingFit:
    """Trains one :class:`RewardHead` per task with a ranking learner; returns its maps and final loss.

    The B networks are independent (their own initialization, pairs and Adam state) but are trained
    together with ``torch.func.vmap`` so that one step updates all of them.  Each step is a full
    pass over all labelled pairs (aggregated by :func:`cell_pair_weights`, exact, no sampling).

    Args:
        method: a key of :data:`LEARNERS` (``"ptr"``, ``"ptr_score"``, ``"gpsr"``, ``"improved"``,
            ablations).
        demos_per_task: per task, its demonstrations as arrays of visited cells (start first).
        coordinates: (S, 2) ``(row, col)`` of every cell: the spatial cue ("probe pose") of the labels.
        features: (S, F) encoded cells (:func:`encode_cells`): the network input.
        config: training settings.
        seeds: per task, the seed of its network's initialization (default 0, 1, ...).
        map_scores: return the FCN's pre-sigmoid scores (unbounded, same order as the rewards, no
            float32 saturation ties) instead of the rewards in [0, 1].

    Returns:
        the (B, S) maps and the (B,) final mean pair loss of every task.
    """
    import copy

    import torch
    import torch.nn.functional as F
    from torch.func import functional_call, stack_module_state, vmap

    from sonographer.models.networks import RewardHead
    from sonographer.models.ranking import ranking_logits

    if method not in LEARNERS:
        raise SonographerError(f"unknown ranking learner {method!r}; choose one of {', '.join(LEARNERS)}")
    spec = LEARNERS[method]
    B = len(demos_per_task)
    seeds = list(range(B)) if seeds is None else [int(s) for s in seeds]
    tasks = []
    for demos in demos_per_task:
        pairs, labels = ranking_pairs(spec.pairing, [coordinates[np.asarray(d)].astype(float) for d in demos])
        if len(pairs) == 0:
            raise SonographerError(f"{method}: the demonstrations give no pairs (need at least two states)")
        tasks.append(cell_pair_weights(np.concatenate(demos), pairs, labels))
    U = max(len(t[0]) for t in tasks)
    Q = max(len(t[1]) for t in tasks)
    x = np.zeros((B, U, features.shape[1]), dtype=np.float32)
    pair_index = np.zeros((B, Q, 2), dtype=np.int64)
    soft = np.zeros((B, Q), dtype=np.float32)
    weight = np.zeros((B, Q), dtype=np.float32)
    for b, (unique, cell_pairs, mean_g, counts) in enumerate(tasks):
        x[b, : len(unique)] = features[unique]
        pair_index[b, : len(cell_pairs)] = cell_pairs
        soft[b, : len(cell_pairs)] = mean_g
        weight[b, : len(cell_pairs)] = counts / counts.sum()  # each task's own mean loss
    models = []
    with torch.random.fork_rng(devices=[]):  # seeded initializations without touching the global RNG
        for seed in seeds:
            torch.manual_seed(seed)
            models.append(RewardHead(features.shape[1], config.hidden))
    params, buffers = stack_module_state(models)
    base = copy.deepcopy(models[0]).to("meta")

    def rewards_of(p, bufs, inputs):
        return functional_call(base, (p, bufs), (inputs,))

    def scores_of(p, bufs, inputs):  # the FCN's pre-sigmoid output: reward = sigmoid(score)
        inner = {name.removeprefix("net."): value for name, value in p.items()}
        return functional_call(base.net, (inner, bufs), (inputs,)).squeeze(-1)

    on_scores = spec.on_score
    batched = vmap(scores_of if on_scores else rewards_of)
    optimizer = torch.optim.Adam(list(params.values()), lr=config.learning_rate)
    x_t, g_t, w_t = torch.from_numpy(x), torch.from_numpy(soft), torch.from_numpy(weight)
    i1 = torch.from_numpy(pair_index[..., 0])
    i2 = torch.from_numpy(pair_index[..., 1])
    k_re = spec.k_re

    def task_losses() -> "torch.Tensor":  # (B,) each task's weighted mean BCE
        r = batched(params, buffers, x_t)
        logits = ranking_logits(torch.gather(r, 1, i1), torch.gather(r, 1, i2), k_re)
        return F.binary_cross_entropy_with_logits(logits, g_t, weight=w_t, reduction="none").sum(dim=1)

    for _ in range(config.steps):
        loss = task_losses().sum()
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    query = torch.from_numpy(np.asarray(features, dtype=np.float32))
    with torch.no_grad():
        final_loss = task_losses().numpy().astype(float)
        maps = vmap(scores_of if map_scores else rewards_of, in_dims=(0, 0, None))(params, buffers, query)
    return RankingFit(maps.numpy().astype(float), final_loss)
