"""Demonstrations as training data: loading PLUS sequences, pooling frames, sampling labelled image pairs.

A demonstration folder holds PLUS sequence files (``*.igs.mha``, ``*.igs.nrrd``, ``*.seq.nrrd``), one per
demonstration, as written by ``sonographer demos record`` (or recorded on a real robot).  The pose of each
frame is the probe's imaging frame ``X_RefProbe`` when the file has it, else the pixel grid's pose
``X_RefImage`` with its scale removed (then translations refer to the image corner, which shifts pose
differences by a constant lever arm; rotations are unaffected).

:class:`PairSampler` draws batches of (image 1, image 2, label g) from :class:`~sonographer.models.ranking.
RankingData`, augments the training images (``models/augment.py``) and converts them to network tensors.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import numpy as np
import torch

from sonographer.errors import DataError
from sonographer.models.augment import AugmentConfig, augment_batch
from sonographer.models.networks import NetworkConfig, preprocess_images
from sonographer.models.ranking import RankingData, build_ranking_data

SEQUENCE_SUFFIXES = (".igs.mha", ".igs.nrrd", ".seq.nrrd", ".seq.mha", ".mha", ".nrrd")


@dataclass
class Demonstration:
    """One demonstration in memory.

    Attributes:
        name: file stem; path: the file it came from.
        frames: uint8 (N, rows, cols).  X_RefI: (N, 4, 4) probe poses (metres).
        timestamps_s: (N,).  contact_force_N: (N,) or None.
        phantom: phantom name from the file's metadata ("" when unknown).
        metadata: the sequence metadata.
    """

    name: str
    path: Path | None
    frames: np.ndarray
    X_RefI: np.ndarray
    timestamps_s: np.ndarray
    contact_force_N: np.ndarray | None = None
    phantom: str = ""
    metadata: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        validate_demonstration(self.frames, self.X_RefI, self.name)

    def __len__(self) -> int:
        return int(len(self.frames))


def validate_demonstration(frames: np.ndarray, X_RefI: np.ndarray, name: str) -> None:
    """Raises :class:`DataError` for missing frames, frame/pose count mismatches or NaN poses."""
    frames = np.asarray(frames)
    X = np.asarray(X_RefI)
    if frames.ndim != 3 or frames.shape[0] == 0:
        raise DataError(f"demonstration {name}: no frames (shape {frames.shape}); record it again")
    if frames.shape[0] < 2:
        raise DataError(f"demonstration {name}: only {frames.shape[0]} frame; a demonstration needs at least 2")
    if X.ndim != 3 or X.shape[1:] != (4, 4):
        raise DataError(f"demonstration {name}: poses must be (N, 4, 4), got {X.shape}")
    if X.shape[0] != frames.shape[0]:
        raise DataError(f"demonstration {name}: {frames.shape[0]} frames but {X.shape[0]} poses; "
                        "every frame needs exactly one probe pose")
    bad = np.flatnonzero(~np.isfinite(X.reshape(len(X), -1)).all(axis=1))
    if len(bad):
        raise DataError(f"demonstration {name}: pose of frame {int(bad[0])} is NaN or infinite")


def _rigid_from_image_pose(X_RefImage: np.ndarray) -> np.ndarray:
    X = np.array(X_RefImage, dtype=float, copy=True)
    for axis in range(3):
        norms = np.linalg.norm(X[:, :3, axis], axis=1, keepdims=True)
        X[:, :3, axis] /= np.where(norms > 0, norms, 1.0)
    return X


def sequence_files(paths: Sequence[str | os.PathLike]) -> list[Path]:
    """Sequence files named by ``paths`` (files, or folders searched non-recursively), sorted per folder."""
    files: list[Path] = []
    for raw in paths:
        path = Path(raw)
        if path.is_dir():
            found = sorted(p for p in path.iterdir() if p.is_file() and p.name.endswith(SEQUENCE_SUFFIXES))
            if not found:
                raise DataError(f"{path}: no sequence files (*.igs.mha, *.igs.nrrd, *.seq.nrrd) in this folder")
            files += found
        elif path.is_file():
            files.append(path)
        else:
            raise DataError(f"{path}: no such demonstration file or folder")
    return files


def load_demonstration(path: str | os.PathLike) -> Demonstration:
    """Reads one PLUS sequence file as a :class:`Demonstration` (checks counts and poses)."""
    from sonographer.tracked.sequence import read_sequence

    path = Path(path)
    seq = read_sequence(path)
    if len(seq) == 0:
        raise DataError(f"demonstration {path}: the file holds no frames")
    X = seq.X_RefProbe if seq.X_RefProbe is not None else _rigid_from_image_pose(seq.X_RefImage)
    name = path.name.split(".")[0]
    metadata = dict(seq.metadata)
    return Demonstration(name=name, path=path, frames=seq.frames, X_RefI=X, timestamps_s=seq.timestamps_s,
                         contact_force_N=seq.contact_force_N, phantom=str(metadata.get("phantom", "")),
                         metadata=metadata)


def load_demonstrations(paths: Sequence[str | os.PathLike]) -> list[Demonstration]:
    """Loads every demonstration under ``paths``; all must have the same image size."""
    demos = [load_demonstration(p) for p in sequence_files(paths)]
    shapes = {d.frames.shape[1:] for d in demos}
    if len(shapes) > 1:
        raise DataError(f"demonstrations have different image sizes {sorted(shapes)}; use one image size")
    return demos


def check_image_shape(images: np.ndarray, expected: tuple[int, int], what: str = "images") -> None:
    """Raises :class:`DataError` unless ``images`` is (N, rows, cols) with (rows, cols) == ``expected``."""
    shape = tuple(np.shape(images))
    if len(shape) != 3 or shape[1:] != tuple(expected):
        raise DataError(f"{what} have shape {shape}; this model expects (N, {expected[0]}, {expected[1]}) "
                        "images (the size it was trained on)")


@dataclass
class PooledFrames:
    """Downsampled frames of several demonstrations with their ranking data."""

    images: np.ndarray  # uint8 (M, rows, cols)
    ranking: RankingData


def pool_demonstrations(demos: Sequence[Demonstration], frames_per_demo: int = 100, mode: str = "spatial",
                        distance=None) -> PooledFrames:
    """Ranking data (spatial or temporal pairs) and the matching pooled frames of ``demos``."""
    if not demos:
        raise DataError("no demonstrations given")
    ranking = build_ranking_data([d.X_RefI for d in demos], frames_per_demo, mode, distance=distance)
    images = np.concatenate([demos[k].frames[ranking.frame_index[ranking.demo_index == k]]
                             for k in range(len(demos))])
    return PooledFrames(images=images, ranking=ranking)


def focus_pair_indices(ranking: RankingData, focus_demos: Sequence[int]) -> np.ndarray:
    """Indices (int64, (P_f,)) of the pairs of ``ranking`` whose two frames both come from demonstrations
    ``focus_demos`` (indices into the pooled demonstrations); empty when none is given."""
    if not len(focus_demos):
        return np.zeros(0, dtype=np.int64)
    in_focus = np.isin(ranking.demo_index, np.asarray(focus_demos, dtype=np.int64))
    both = in_focus[ranking.pairs[:, 0]] & in_focus[ranking.pairs[:, 1]]
    return np.flatnonzero(both).astype(np.int64)


def resize_frames(frames: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """uint8 frames (N, rows, cols) resized to ``shape`` (rows, cols) with area averaging (no-op if equal)."""
    import cv2

    if tuple(frames.shape[1:]) == tuple(shape):
        return frames
    return np.stack([cv2.resize(f, (shape[1], shape[0]), interpolation=cv2.INTER_AREA) for f in frames])


class PairSampler:
    """Random batches of labelled pairs from pooled frames (seeded; augmentation optional).

    The pooled frames are kept at ``augment_scale`` times the network input size (area-averaged once);
    augmentation runs at that resolution (its pixel magnitudes refer to it), then the network input is
    made from it.  ``augment_scale = 0`` keeps the recorded resolution.
    """

    def __init__(self, pooled: PooledFrames, network: NetworkConfig, seed: int = 0,
                 augment: AugmentConfig | None = None, augment_scale: int = 2,
                 focus_demos: Sequence[int] = (), focus_fraction: float = 0.0):
        self.pooled = pooled
        self.network = network
        self.augment = augment
        self.rng = np.random.default_rng(seed)
        self.focus_pairs = focus_pair_indices(pooled.ranking, focus_demos)
        if focus_fraction and not len(self.focus_pairs):
            raise DataError("focus_fraction > 0 but no pair lies within the focus demonstrations")
        self.focus_fraction = float(focus_fraction)
        if augment_scale:
            H, W = network.image_size
            shape = (min(H * augment_scale, pooled.images.shape[1]), min(W * augment_scale, pooled.images.shape[2]))
            self.frames = resize_frames(pooled.images, shape)
        else:
            self.frames = pooled.images

    def images(self, indices: np.ndarray) -> torch.Tensor:
        """Network tensors (B, 1, H, W) of pooled frames ``indices``, augmented when configured."""
        frames = self.frames[indices]
        if self.augment is not None:
            frames = augment_batch(frames, self.rng, self.augment)
        return preprocess_images(frames, self.network)

    def batch(self, size: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """(x1 (B,1,H,W), x2 (B,1,H,W), g (B,)) for ``size`` pairs drawn with replacement.

        ``round(focus_fraction * size)`` of them are drawn uniformly from the pairs within the focus
        demonstrations, the rest uniformly from all pairs (all of them when there is no focus)."""
        n_focus = int(round(self.focus_fraction * size))
        idx = self.rng.integers(0, len(self.pooled.ranking.pairs), size - n_focus)
        if n_focus:
            idx = np.concatenate([self.focus_pairs[self.rng.integers(0, len(self.focus_pairs), n_focus)], idx])
        chosen = self.pooled.ranking.pairs[idx]
        g = torch.from_numpy(self.pooled.ranking.labels[idx])
        return self.images(chosen[:, 0]), self.images(chosen[:, 1]), g
