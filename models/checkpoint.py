"""Reward-model checkpoints: one torch file holding the weights, the architecture, the training config,
the ranking distance and provenance, written atomically.

Layout (a dict saved with ``torch.save``; loaded with ``weights_only=True``, so a checkpoint can hold no
code)::

    format: "sonographer-reward-checkpoint"   format_version: 1
    sonographer_version: "0.1.0"              method: "ptr" | "gpsr" | "mi-gpsr"
    network: NetworkConfig as a dict          image_shape: [rows, cols] of the images it was trained on
    train: TrainConfig as a dict              distance: GlobalDistance as a dict (or None)
    model_state: weights used for scoring (the best validation weights)
    info: {demonstrations, phantoms, history, validation, seconds, ...}
    calibration: optional {"low", "high", ...}: raw rewards mapped to 0 and 1 (``sonographer reward calibrate``)
    training_state: optional, only while training runs (current weights, optimizers, step, RNG states),
                    so that an interrupted ``sonographer train`` resumes; dropped from the final file.

:func:`load_checkpoint` turns every problem into a one-line :class:`~sonographer.errors.DataError`: a
missing, truncated or corrupt file, a file that is not a reward checkpoint, a newer format, or weights that
do not fit the recorded architecture (e.g. another image size or width).
"""

from __future__ import annotations

import io
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch

from sonographer import __version__
from sonographer.errors import DataError
from sonographer.models.networks import METHODS, NetworkConfig, build_model
from sonographer.reporting import atomic_write_bytes

FORMAT = "sonographer-reward-checkpoint"
FORMAT_VERSION = 1


@dataclass
class Checkpoint:
    """A loaded checkpoint (see the module docstring for the fields)."""

    method: str
    network: NetworkConfig
    image_shape: tuple[int, int]
    model_state: dict[str, torch.Tensor]
    train: dict[str, Any] = field(default_factory=dict)
    distance: dict | None = None
    info: dict[str, Any] = field(default_factory=dict)
    training_state: dict[str, Any] | None = None
    calibration: dict | None = None
    sonographer_version: str = __version__
    path: Path | None = None

    def build_model(self, device: str | torch.device = "cpu") -> torch.nn.Module:
        """The model with its weights loaded, in eval mode; DataError when the weights do not fit."""
        model = build_model(self.method, self.network)
        load_state(model, self.model_state, self.path)
        return model.to(device).eval()


def load_state(model: torch.nn.Module, state: dict[str, torch.Tensor], path: Path | None = None) -> None:
    """Loads ``state`` into ``model`` strictly; a shape or key mismatch is a one-line DataError."""
    where = f"checkpoint {path}" if path else "checkpoint"
    try:
        missing, unexpected = model.load_state_dict(state, strict=False)
    except RuntimeError as error:
        first = str(error).split("\n")[1].strip() if "\n" in str(error) else str(error)
        raise DataError(f"{where}: its weights do not fit the recorded architecture ({first}); "
                        "it was made by another version or edited") from None
    if missing or unexpected:
        raise DataError(f"{where}: its weights do not fit the recorded architecture "
                        f"(missing {list(missing)[:3]}, unexpected {list(unexpected)[:3]})")


def save_checkpoint(path: str | os.PathLike, checkpoint: Checkpoint) -> Path:
    """Writes ``checkpoint`` atomically (temporary file + rename); returns the path."""
    payload = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "sonographer_version": __version__,
        "method": checkpoint.method,
        "network": checkpoint.network.to_dict(),
        "image_shape": [int(v) for v in checkpoint.image_shape],
        "train": dict(checkpoint.train),
        "distance": checkpoint.distance,
        "model_state": {k: v.detach().cpu() for k, v in checkpoint.model_state.items()},
        "info": dict(checkpoint.info),
    }
    if checkpoint.training_state is not None:
        payload["training_state"] = checkpoint.training_state
    if checkpoint.calibration is not None:
        payload["calibration"] = dict(checkpoint.calibration)
    buffer = io.BytesIO()
    torch.save(payload, buffer)
    return atomic_write_bytes(path, buffer.getvalue())


def load_checkpoint(path: str | os.PathLike) -> Checkpoint:
    """Reads a checkpoint written by :func:`save_checkpoint` (see the module docstring for the errors)."""
    path = Path(path)
    if not path.is_file():
        raise DataError(f"checkpoint {path} not found")
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as error:  # torch raises many types for truncated or foreign files
        reason = str(error).strip().split("\n")[0][:120]
        raise DataError(f"checkpoint {path} is corrupt or not a torch file ({reason})") from None
    if not isinstance(payload, dict) or payload.get("format") != FORMAT:
        raise DataError(f"{path} is not a sonographer reward checkpoint")
    if int(payload.get("format_version", 0)) > FORMAT_VERSION:
        raise DataError(f"checkpoint {path} has format version {payload['format_version']}; this sonographer "
                        f"({__version__}) reads up to {FORMAT_VERSION}: upgrade sonographer")
    method = payload.get("method")
    if method not in METHODS:
        raise DataError(f"checkpoint {path}: unknown method {method!r}")
    try:
        network = NetworkConfig.from_dict(dict(payload["network"]))
        image_shape = tuple(int(v) for v in payload["image_shape"])
    except Exception as error:
        raise DataError(f"checkpoint {path}: bad architecture record ({error})") from None
    checkpoint = Checkpoint(method=method, network=network, image_shape=image_shape,
                            model_state=payload["model_state"], train=payload.get("train", {}),
                            distance=payload.get("distance"), info=payload.get("info", {}),
                            training_state=payload.get("training_state"), calibration=payload.get("calibration"),
                            sonographer_version=str(payload.get("sonographer_version", "")), path=path)
    # Check the weights against the architecture now, so that a mismatch fails at load time.
    checkpoint.build_model()
    return checkpoint


def check_compatible(checkpoint: Checkpoint, method: str, network: NetworkConfig,
                     image_shape: tuple[int, int]) -> None:
    """Refuses to resume ``checkpoint`` with another method, architecture or image size (DataError)."""
    where = f"checkpoint {checkpoint.path}"
    if checkpoint.method != method:
        raise DataError(f"{where} was trained with --method {checkpoint.method}, not {method}; "
                        "choose another --out or the same method")
    if checkpoint.network.to_dict() != network.to_dict():
        raise DataError(f"{where} has architecture {checkpoint.network.to_dict()}, which differs from the "
                        f"requested {network.to_dict()}; choose another --out")
    if tuple(checkpoint.image_shape) != tuple(image_shape):
        raise DataError(f"{where} was trained on {checkpoint.image_shape[0]} x {checkpoint.image_shape[1]} images, "
                        f"these demonstrations are {image_shape[0]} x {image_shape[1]}")
