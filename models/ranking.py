"""Ranking supervision from demonstrations: pose differences, the generalized global distance, pair labels.

This module is encoding-agnostic.  A *demonstration* is a sequence of states, either

- probe poses ``X_RefI`` of shape (N, 4, 4) (metres, any fixed reference frame Ref), or
- generic state vectors of shape (N, d) (the grid world uses 2-D cell coordinates).

Per-DoF differences to the demonstration's own end state (paper eq. 1):

- poses: the relative pose ``X_EI = X_RefE^-1 X_RefI`` of each frame I to the end frame E, as
  ``(|x|, |y|, |z|, |rx|, |ry|, |rz|)`` where ``p_EI = (x, y, z)`` is the translation expressed in E
  (metres) and ``(rx, ry, rz)`` is the rotation vector of ``R_EI`` (radians, axis times angle, angle in
  [0, pi]).  Rotations are handled as rotations: +phi and -phi about an axis give the same magnitude, and
  the wrap-around at +-pi cannot produce a spurious large difference.
- vectors: ``|s_i - s_end|`` per component.

The generalized global distance (eqs. 2-3) normalizes each DoF by its global maximum ``d_max`` over all
demonstrations and weights DoF j of group G by ``k_G * d_max(j)^2 / sum_{m in G} d_max(m)^2`` (groups:
translation with ``k_t`` and rotation with ``k_r``; ``k_t = k_r = 0.5``).  A DoF that never varies
(``d_max = 0``) gets weight 0.

Pair labels follow the paper: for a pair (p1, p2), ``g = 1`` when ``D(p1) > D(p2)`` (p2 is closer to the
end, so it should get the larger reward), ``g = 0`` when ``D(p1) < D(p2)`` and ``g = 0.5`` for exact ties
(the paper's ``>=`` would label every tie as 1; a soft label is unbiased).  The model predicts
``P(g = 1) = sigmoid(k_re (r2 - r1))`` and is trained with binary cross-entropy (:func:`ranking_loss`).
Optionally (not the paper's) the labels are soft, ``g = sigmoid((D(p1) - D(p2)) / s)``: every frame's D is
measured to its own demonstration's end pose and those end poses scatter, so a D difference smaller than
that scatter (:func:`end_pose_scatter`) does not say which frame is nearer the plane.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from sonographer.errors import DataError

TRANSLATION_DOFS = (0, 1, 2)
ROTATION_DOFS = (3, 4, 5)


def _is_pose_stack(states: np.ndarray) -> bool:
    return states.ndim == 3 and states.shape[1:] == (4, 4)


def rotation_vectors(R: np.ndarray) -> np.ndarray:
    """Rotation vectors (axis * angle, radians, angle in [0, pi]) of rotation matrices ``R`` (N, 3, 3)."""
    from scipy.spatial.transform import Rotation

    return Rotation.from_matrix(np.asarray(R, dtype=float)).as_rotvec()


def pose_differences(X_RefI: np.ndarray, X_RefE: np.ndarray) -> np.ndarray:
    """Per-DoF absolute pose differences of frames ``X_RefI`` (N, 4, 4) to an end pose ``X_RefE`` (4, 4).

    Returns (N, 6): ``|p_EI|`` components in E (metres) and ``|rotvec(R_EI)|`` components (radians).
    """
    X_RefI = np.asarray(X_RefI, dtype=float)
    X_RefE = np.asarray(X_RefE, dtype=float)
    R_RefE = X_RefE[:3, :3]
    p_EI = (X_RefI[:, :3, 3] - X_RefE[:3, 3]) @ R_RefE  # R_RefE^T (p_RefI - p_RefE), row-wise
    R_EI = np.einsum("ji,njk->nik", R_RefE, X_RefI[:, :3, :3])
    return np.abs(np.concatenate([p_EI, rotation_vectors(R_EI)], axis=1))


def state_differences(states: np.ndarray, end_state: np.ndarray | None = None) -> np.ndarray:
    """Per-DoF absolute differences of a demonstration's states to its end state (paper eq. 1).

    Args:
        states: (N, 4, 4) poses or (N, d) state vectors of one demonstration, in time order.
        end_state: the end state, (4, 4) or (d,); defaults to the last state.

    Returns:
        (N, 6) for poses (see :func:`pose_differences`) or (N, d) for vectors.
    """
    states = np.asarray(states, dtype=float)
    if states.ndim not in (2, 3) or len(states) == 0:
        raise DataError(f"a demonstration needs states of shape (N, d) or (N, 4, 4); got {states.shape}")
    if not np.all(np.isfinite(states)):
        bad = int(np.flatnonzero(~np.isfinite(states.reshape(len(states), -1)).all(axis=1))[0])
        raise DataError(f"demonstration state {bad} is not finite (NaN or inf pose); fix or drop that frame")
    end = states[-1] if end_state is None else np.asarray(end_state, dtype=float)
    if _is_pose_stack(states):
        return pose_differences(states, end)
    if states.ndim != 2:
        raise DataError(f"states must be (N, d) vectors or (N, 4, 4) poses; got {states.shape}")
    return np.abs(states - end[None, :])


def default_dof_groups(dofs: int) -> tuple[tuple[tuple[int, ...], float], ...]:
    """DoF groups and weights: 6-DoF poses -> translation (k_t = 0.5) and rotation (k_r = 0.5); else one group."""
    if dofs == 6:
        return ((TRANSLATION_DOFS, 0.5), (ROTATION_DOFS, 0.5))
    return ((tuple(range(dofs)), 1.0),)


@dataclass
class GlobalDistance:
    """The generalized global distance of eqs. 2-3, fitted on a set of demonstrations.

    Attributes:
        d_max: (d,) global maximum of each DoF's difference over all frames of all demonstrations.
        weights: (d,) the weights k_j of eq. 3 (0 for a DoF with ``d_max = 0``).
    """

    d_max: np.ndarray
    weights: np.ndarray

    def __call__(self, differences: np.ndarray) -> np.ndarray:
        """Distances D (N,) for per-DoF differences (N, d); about [0, 1] on the fitting data."""
        differences = np.asarray(differences, dtype=float)
        if differences.ndim != 2 or differences.shape[1] != len(self.d_max):
            raise DataError(f"differences must be (N, {len(self.d_max)}); got {differences.shape}")
        scale = np.where(self.d_max > 0, self.d_max, 1.0)
        normalized = differences / scale
        return np.sqrt(np.sum(self.weights * normalized**2, axis=1))

    def to_dict(self) -> dict:
        return {"d_max": self.d_max.tolist(), "weights": self.weights.tolist()}

    @classmethod
    def from_dict(cls, data: dict) -> "GlobalDistance":
        return cls(np.asarray(data["d_max"], dtype=float), np.asarray(data["weights"], dtype=float))


def fit_global_distance(differences: Sequence[np.ndarray],
                        dof_groups: Sequence[tuple[Sequence[int], float]] | None = None) -> GlobalDistance:
    """Fits eqs. 2-3 on the per-DoF differences of several demonstrations.

    Args:
        differences: one (N_k, d) array per demonstration (from :func:`state_differences`).
        dof_groups: ``((dof indices, k), ...)``; the k of all groups should sum to 1.  Default:
            :func:`default_dof_groups` (k_t = k_r = 0.5 for 6-DoF poses).
    """
    if len(differences) == 0:
        raise DataError("no demonstrations to fit the global distance on")
    stacked = np.concatenate([np.asarray(d, dtype=float) for d in differences], axis=0)
    dofs = stacked.shape[1]
    groups = default_dof_groups(dofs) if dof_groups is None else dof_groups
    d_max = stacked.max(axis=0)
    weights = np.zeros(dofs)
    for indices, k in groups:
        indices = list(indices)
        total = float(np.sum(d_max[indices] ** 2))
        if total > 0:
            weights[indices] = k * d_max[indices] ** 2 / total
    return GlobalDistance(d_max=d_max, weights=weights)


def generalized_distances(demonstrations: Sequence[np.ndarray],
                          dof_groups: Sequence[tuple[Sequence[int], float]] | None = None,
                          distance: GlobalDistance | None = None) -> tuple[list[np.ndarray], GlobalDistance]:
    """Generalized global distance D of every frame of every demonstration (eqs. 1-3).

    Args:
        demonstrations: per demonstration its states, (N_k, 4, 4) poses or (N_k, d) vectors.
        dof_groups: see :func:`fit_global_distance`.
        distance: an already fitted distance (for held-out demonstrations); fitted here when None.

    Returns:
        (list of D arrays (N_k,), the fitted :class:`GlobalDistance`).
    """
    diffs = [state_differences(states) for states in demonstrations]
    if distance is None:
        distance = fit_global_distance(diffs, dof_groups)
    return [distance(d) for d in diffs], distance


def downsample_indices(count: int, target: int = 100) -> np.ndarray:
    """Indices of ``target`` frames spread evenly over ``count`` frames (always keeping the first and last)."""
    if count <= 0:
        raise DataError("cannot downsample an empty demonstration")
    if count <= target:
        return np.arange(count)
    return np.unique(np.round(np.linspace(0, count - 1, target)).astype(np.int64))


def all_pairs(count: int) -> np.ndarray:
    """All index pairs (i, j) with i < j among ``count`` items, shape (C(count, 2), 2), int64."""
    i, j = np.triu_indices(count, k=1)
    return np.stack([i, j], axis=1).astype(np.int64)


def spatial_pair_labels(distances: np.ndarray, pairs: np.ndarray | None = None, label_scale: float = 0.0
                        ) -> tuple[np.ndarray, np.ndarray]:
    """GPSR labels for pairs of frames pooled across demonstrations.

    Args:
        distances: (M,) generalized distance D of every pooled frame.
        pairs: (P, 2) index pairs; all C(M, 2) pairs when None.
        label_scale: 0 for the paper's hard labels; otherwise soft labels
            ``g = sigmoid((D[p1] - D[p2]) / label_scale)`` (D units), so that pairs whose distances differ by
            less than about ``label_scale`` (e.g. the experts' own end-pose scatter, below which the pose
            label cannot order two frames; :func:`end_pose_scatter`) count as nearly ties.

    Returns:
        (pairs (P, 2), g (P,) float32): hard: 1 where D[p1] > D[p2], 0 where D[p1] < D[p2], 0.5 on ties.
    """
    distances = np.asarray(distances, dtype=float)
    if pairs is None:
        pairs = all_pairs(len(distances))
    if not (np.isfinite(label_scale) and label_scale >= 0.0):
        raise DataError(f"label_scale must be a finite distance >= 0 (0: hard labels), got {label_scale}")
    d1, d2 = distances[pairs[:, 0]], distances[pairs[:, 1]]
    if label_scale > 0.0:
        from scipy.special import expit

        return pairs, expit((d1 - d2) / label_scale).astype(np.float32)
    g = np.where(d1 > d2, 1.0, np.where(d1 < d2, 0.0, 0.5)).astype(np.float32)
    return pairs, g


def end_pose_scatter(demonstrations: Sequence[np.ndarray], groups: Sequence[str], distance: GlobalDistance
                     ) -> float:
    """Median generalized distance D between the end poses of two demonstrations of the same group.

    The experts' end poses scatter around the standard plane, and every frame's D is measured to its own
    demonstration's end pose, so D differences below this scatter do not say which of two frames from
    different demonstrations is nearer the plane.  A natural ``label_scale`` for :func:`spatial_pair_labels`.

    Args:
        demonstrations: per demonstration its (N_k, 4, 4) poses (any fixed reference frame, metres).
        groups: per demonstration a group name (its phantom); only pairs within a group are compared.
        distance: the fitted :class:`GlobalDistance` of the training data.

    Returns:
        The median D (D units) over all same-group pairs of end poses.
    """
    if len(demonstrations) != len(groups):
        raise DataError(f"{len(demonstrations)} demonstrations but {len(groups)} group names")
    ends: dict[str, list[np.ndarray]] = {}
    for states, group in zip(demonstrations, groups):
        states = np.asarray(states, dtype=float)
        if not _is_pose_stack(states):
            raise DataError(f"end_pose_scatter needs (N, 4, 4) poses; got {states.shape}")
        ends.setdefault(group, []).append(states[-1])
    values = [float(distance(pose_differences(a[None], b))[0])
              for poses in ends.values() for i, a in enumerate(poses) for b in poses[i + 1:]]
    if not values:
        raise DataError("end_pose_scatter needs at least two demonstrations of one phantom")
    return float(np.median(values))


def temporal_pairs(lengths: Sequence[int]) -> tuple[np.ndarray, np.ndarray]:
    """PTR pairs: all pairs of frames within each demonstration, labelled by time.

    Frames are pooled in order (demonstration 0's frames first).  For a pair (t1, t2) of the same
    demonstration with t1 < t2, ``g = 1`` (the later frame should get the larger reward).  Pairs are
    emitted in both orders so that the labels are balanced.

    Returns:
        (pairs (P, 2) of pooled indices, g (P,) float32).
    """
    pairs, labels = [], []
    offset = 0
    for n in lengths:
        within = all_pairs(int(n)) + offset
        pairs += [within, within[:, ::-1]]
        labels += [np.ones(len(within), np.float32), np.zeros(len(within), np.float32)]
        offset += int(n)
    if not pairs:
        return np.zeros((0, 2), np.int64), np.zeros(0, np.float32)
    return np.concatenate(pairs), np.concatenate(labels)


def ranking_logits(r1, r2, k_re: float = 10.0):
    """Logits ``k_re (r2 - r1)`` of P(g = 1) for rewards r1, r2 (torch tensors or numpy arrays)."""
    return k_re * (r2 - r1)


def ranking_loss(r1, r2, g, k_re: float = 10.0):
    """Binary cross-entropy of pair labels g under ``P(g = 1) = sigmoid(k_re (r2 - r1))`` (paper eq. 9).

    Computed from logits (numerically stable).  Unlike a sum of sigmoids, its gradient does not vanish on
    badly mis-ranked pairs.  ``r1``, ``r2``, ``g``: torch tensors of the same shape; returns the mean loss.
    """
    import torch.nn.functional as F

    return F.binary_cross_entropy_with_logits(ranking_logits(r1, r2, k_re), g.to(r1.dtype))


@dataclass
class RankingData:
    """Pooled frames of several demonstrations with their distances and pair labels.

    Attributes:
        demo_index: (M,) which demonstration each pooled frame came from.
        frame_index: (M,) the frame's index within its (original, not downsampled) demonstration.
        distances: (M,) generalized global distance D of each pooled frame.
        pairs: (P, 2) pooled index pairs; labels: (P,) g.
        distance: the fitted :class:`GlobalDistance`.
    """

    demo_index: np.ndarray
    frame_index: np.ndarray
    distances: np.ndarray
    pairs: np.ndarray
    labels: np.ndarray
    distance: GlobalDistance = field(repr=False)


def build_ranking_data(demonstrations: Sequence[np.ndarray], frames_per_demo: int = 100,
                       mode: str = "spatial",
                       dof_groups: Sequence[tuple[Sequence[int], float]] | None = None,
                       distance: GlobalDistance | None = None) -> RankingData:
    """Downsamples each demonstration and builds GPSR (``mode="spatial"``) or PTR (``"temporal"``) pairs.

    The distance is fitted on all frames of the given demonstrations (eq. 2 uses every frame), then the
    demonstrations are downsampled to ``frames_per_demo`` frames each so that every demonstration weighs
    the same; five demonstrations give C(500, 2) = 124,750 spatial pairs.
    """
    dists, distance = generalized_distances(demonstrations, dof_groups, distance)
    demo_index, frame_index, pooled = [], [], []
    for k, d in enumerate(dists):
        keep = downsample_indices(len(d), frames_per_demo)
        demo_index.append(np.full(len(keep), k, np.int64))
        frame_index.append(keep)
        pooled.append(d[keep])
    distances = np.concatenate(pooled)
    if mode == "spatial":
        pairs, labels = spatial_pair_labels(distances)
    elif mode == "temporal":
        pairs, labels = temporal_pairs([len(f) for f in frame_index])
    else:
        raise ValueError(f"mode must be 'spatial' or 'temporal', not {mode!r}")
    return RankingData(np.concatenate(demo_index), np.concatenate(frame_index), distances, pairs, labels,
                       distance)
