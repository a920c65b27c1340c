"""Batched reward scoring of B-mode images with a trained checkpoint (for planners and the reward system).

.. code-block:: python

    scorer = RewardScorer.from_checkpoint(default_checkpoint("vessel"))
    scorer.image_shape        # (rows, cols) the model expects, e.g. (256, 256)
    rewards = scorer.score(images)   # uint8 (N, rows, cols) -> float64 (N,) in [0, 1]

Scoring runs without gradients in batches of ``batch_size`` on the GPU when one is present.  An ensemble
with ``member_shift_rows`` (``sonographer reward ensemble --shift-rows``) has each network score the image
shifted up by its own number of rows before the mean.

Calibration: a checkpoint may carry a calibration (``sonographer reward calibrate``) fitted on its
training demonstrations: the network's raw reward ``r`` is mapped to ``clip((r - low) / (high - low), 0, 1)``
where ``high`` is the median raw reward of the frames nearest the demonstrations' end poses and ``low`` that
of the farthest.  The map is monotonic, so rankings (Spearman, the planners' argmax) do not change; it
puts "as good as the experts' final frames" at 1.  ``score`` applies it when present (``calibrated=False``
or :meth:`RewardScorer.raw_score` give the network's output).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import torch

from sonographer.errors import DataError, SonographerError
from sonographer.models.checkpoint import Checkpoint, load_checkpoint, shift_rows
from sonographer.models.datasets import check_image_shape
from sonographer.models.networks import preprocess_images

CHECKPOINT_DIR = Path(__file__).resolve().parent / "checkpoints"
DEFAULT_CHECKPOINTS = {"vessel": "mi_gpsr_vessel.pt", "heart": "mi_gpsr_heart.pt", "kidney": "mi_gpsr_kidney.pt"}
"""The loop's default reward models: MI-GPSR trained on the seen phantom of each anatomy (one phantom)."""

MULTI_PHANTOM_CHECKPOINTS = {"vessel": "mi_gpsr_vessel_multi.pt", "heart": "mi_gpsr_heart_multi.pt",
                             "kidney": "mi_gpsr_kidney_multi.pt"}
"""MI-GPSR trained on the seen phantom and twelve randomized phantoms of each anatomy (the kidney's
eighteen, with soft pair labels) with the display-gain augmentation, five-seed ensembles (the heart's and
kidney's shift-jittered: each network scores the image shifted by -2..2 rows), calibrated; better on
unseen phantoms.  Their recipes are ``models/recipes/<stem>.yaml`` (docs/recipes.md)."""


def default_checkpoint(anatomy: str = "vessel", multi_phantom: bool = False) -> Path:
    """Path of the shipped MI-GPSR checkpoint for ``anatomy`` ("vessel", "heart", "kidney").

    ``multi_phantom`` picks the model trained on the seen and randomized phantoms
    (:data:`MULTI_PHANTOM_CHECKPOINTS`) instead of the one-phantom default (:data:`DEFAULT_CHECKPOINTS`)."""
    table = MULTI_PHANTOM_CHECKPOINTS if multi_phantom else DEFAULT_CHECKPOINTS
    if anatomy not in table:
        raise SonographerError(f"no default reward checkpoint for {anatomy!r}; shipped: {', '.join(table)}")
    path = CHECKPOINT_DIR / table[anatomy]
    if not path.is_file():
        recipe = f"models/recipes/{Path(table[anatomy]).stem}.yaml"
        raise SonographerError(f"the default {anatomy} checkpoint {path} is missing; make it with "
                               f"python scripts/make_checkpoint.py {recipe}")
    return path


class RewardScorer:
    """Scores images with a trained reward network (PTR, GPSR or MI-GPSR).

    Attributes:
        checkpoint: the loaded :class:`~sonographer.models.checkpoint.Checkpoint`.
        image_shape: (rows, cols) of the images the model was trained on; other sizes are refused.
        method: "ptr", "gpsr" or "mi-gpsr".
        member_shift_rows: per network, the rows the image is shifted up by before that network scores it
            (all 0 unless the checkpoint is a shift-jittered ensemble).
    """

    def __init__(self, checkpoint: Checkpoint, device: str | torch.device | None = None, batch_size: int = 256,
                 calibrated: bool = True):
        self.checkpoint = checkpoint
        self.device = torch.device(device or ("cuda" if torch.cuda.is_available() else "cpu"))
        self.models = checkpoint.build_models(self.device)   # one, or the members of a seed ensemble
        self.batch_size = int(batch_size)
        self.image_shape: tuple[int, int] = tuple(checkpoint.image_shape)
        self.method = checkpoint.method
        self.calibration = checkpoint.calibration if calibrated else None
        self.member_shift_rows: list[int] = list(checkpoint.member_shift_rows or [0] * len(self.models))

    @classmethod
    def from_checkpoint(cls, path: str | os.PathLike, device: str | None = None, batch_size: int = 256,
                        calibrated: bool = True) -> "RewardScorer":
        """Loads the checkpoint at ``path`` (DataError when missing, corrupt or mismatched)."""
        return cls(load_checkpoint(path), device, batch_size, calibrated)

    def score(self, images: np.ndarray) -> np.ndarray:
        """Rewards in [0, 1] of uint8 images (N, rows, cols) (or one image (rows, cols)): float64 (N,).

        Calibrated when the checkpoint has a calibration (see the module docstring)."""
        raw = self.raw_score(images)
        if self.calibration is None:
            return raw
        return apply_calibration(raw, self.calibration)

    def raw_score(self, images: np.ndarray) -> np.ndarray:
        """The network's own rewards in [0, 1], float64 (N,) (no calibration; the members' mean for an
        ensemble)."""
        images = np.asarray(images)
        if images.ndim == 2:
            images = images[None]
        check_image_shape(images, self.image_shape)
        if images.dtype != np.uint8:
            raise DataError(f"images must be uint8 B-mode grey levels, got {images.dtype}")
        out = np.empty(len(images), np.float64)
        with torch.no_grad():
            for start in range(0, len(images), self.batch_size):
                chunk = images[start: start + self.batch_size]
                inputs = {shift: preprocess_images(shift_rows(chunk, shift), self.checkpoint.network).to(self.device)
                          for shift in set(self.member_shift_rows)}
                rewards = [model.reward(inputs[shift]) for model, shift in zip(self.models, self.member_shift_rows)]
                out[start: start + len(chunk)] = torch.stack(rewards).mean(0).double().cpu().numpy()
        return out

    def __call__(self, images: np.ndarray) -> np.ndarray:
        return self.score(images)


def apply_calibration(raw: np.ndarray, calibration: dict) -> np.ndarray:
    """``clip((raw - low) / (high - low), 0, 1)``."""
    low, high = float(calibration["low"]), float(calibration["high"])
    return np.clip((np.asarray(raw, float) - low) / max(high - low, 1e-6), 0.0, 1.0)


def fit_calibration(raw_score, demos, distance, frames_per_demo: int = 100, fraction: float = 0.1) -> dict:
    """Calibration from demonstrations: ``high`` / ``low`` = median raw reward of the ``fraction`` of frames
    with the smallest / largest generalized distance D (eqs. 1-3, normalized by ``distance``)."""
    from sonographer.models.ranking import downsample_indices, state_differences

    rewards, dists = [], []
    for demo in demos:
        keep = downsample_indices(len(demo), frames_per_demo)
        rewards.append(np.asarray(raw_score(demo.frames[keep]), float))
        dists.append(distance(state_differences(demo.X_RefI)[keep]))
    r, d = np.concatenate(rewards), np.concatenate(dists)
    order = np.argsort(d, kind="stable")
    n = max(1, int(round(fraction * len(d))))
    high, low = float(np.median(r[order[:n]])), float(np.median(r[order[-n:]]))
    if high <= low:
        raise DataError(f"cannot calibrate: the raw reward near the end poses ({high:.3f}) is not above the "
                        f"reward far from them ({low:.3f}); the model did not learn a usable reward")
    return {"low": low, "high": high, "fraction": fraction, "demonstrations": [d.name for d in demos]}
