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
    tilt_prior: optional {"rx_mean_deg", "rx_std_deg", ...}: the training demonstrations' final probe tilt
                    (:func:`sonographer.planning.tilt_prior.fit_tilt_prior`; written by ``sonographer train``
                    and ``sonographer reward calibrate``), which the acquisition loop uses as a prior
    training_state: optional, only while training runs (current weights, optimizers, step, RNG states),
                    so that an interrupted ``sonographer train`` resumes; dropped from the final file.
    ensemble_states: optional (format version 2), the weights of further members of a seed ensemble
                    (``sonographer reward ensemble``): same method and architecture; the reward is the
                    mean of the members' rewards (``model_state`` is the first member).
    member_shift_rows: optional (format version 3), one whole number of rows per member: member k scores the
                    image shifted up by ``member_shift_rows[k]`` rows (``sonographer reward ensemble
                    --shift-rows``), a test-time average over small depth shifts at the plain ensemble's cost
                    (:func:`shift_rows`).
    weights_sha256: sha256 (hex) over the scoring weights (:func:`weights_checksum`: ``model_state`` and
                    every ``ensemble_states`` member, tensors by sorted name), written by
                    :func:`save_checkpoint` and required and verified by :func:`load_checkpoint`, so that an
                    edited or damaged weight is found (older files get one with
                    ``scripts/add_checkpoint_checksum.py``, which changes nothing else).

:func:`load_checkpoint` turns every problem into a one-line :class:`~sonographer.errors.DataError`: a
missing, truncated or corrupt file, a file that is not a reward checkpoint, a newer format, or weights that
do not fit the recorded architecture (e.g. another image size or width), a missing or wrong weights
checksum, and weights that hold NaN or infinite values (which :func:`save_checkpoint` also refuses to write).
"""

from __future__ import annotations

import hashlib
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
FORMAT_VERSION = 3          # 2 added ``ensemble_states``, 3 ``member_shift_rows``; files need only the version they use
MAX_SHIFT_FRACTION = 0.125  # a member's shift is at most this fraction of the image rows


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
    ensemble_states: list[dict[str, torch.Tensor]] = field(default_factory=list)
    tilt_prior: dict | None = None
    member_shift_rows: list[int] | None = None

    @property
    def n_members(self) -> int:
        """How many weight sets the reward averages (1 for a single model)."""
        return 1 + len(self.ensemble_states)

    def build_model(self, device: str | torch.device = "cpu") -> torch.nn.Module:
        """The (first member's) model with its weights loaded, in eval mode; DataError when the weights
        do not fit."""
        return self.build_models(device)[0]

    def build_models(self, device: str | torch.device = "cpu") -> list[torch.nn.Module]:
        """Every member's model (one for a single checkpoint), in eval mode; DataError when weights do
        not fit the recorded architecture."""
        models = []
        for state in [self.model_state, *self.ensemble_states]:
            model = build_model(self.method, self.network)
            load_state(model, state, self.path)
            models.append(model.to(device).eval())
        return models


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


def weights_checksum(states: list[dict[str, torch.Tensor]]) -> str:
    """sha256 (hex) over weight sets ``states`` (the scoring model's, then each ensemble member's): per set
    its member index, then per tensor in sorted name order its name, dtype, shape and raw bytes (CPU,
    contiguous), so that any changed value, name or shape changes the sum."""
    digest = hashlib.sha256()
    for index, state in enumerate(states):
        digest.update(f"member {index}\n".encode())
        for name in sorted(state):
            tensor = state[name]
            if not isinstance(tensor, torch.Tensor):
                digest.update(f"{name} {tensor!r}\n".encode())
                continue
            tensor = tensor.detach().cpu().contiguous()
            digest.update(f"{name} {tensor.dtype} {list(tensor.shape)}\n".encode())
            digest.update(tensor.reshape(-1).view(torch.uint8).numpy().tobytes() if tensor.numel() else b"")
    return digest.hexdigest()


def non_finite_weights(states: list[dict[str, torch.Tensor]]) -> list[str]:
    """Names (``member k: name``) of floating-point tensors of ``states`` that hold NaN or infinite values."""
    return [f"member {k}: {name}" if k else name for k, state in enumerate(states) for name, v in state.items()
            if isinstance(v, torch.Tensor) and v.is_floating_point() and not bool(torch.isfinite(v).all())]


def save_checkpoint(path: str | os.PathLike, checkpoint: Checkpoint) -> Path:
    """Writes ``checkpoint`` atomically (temporary file + rename) with its weights checksum; returns the path.
    Weights with NaN or infinite values are refused (DataError): such a model scores nothing."""
    states = [checkpoint.model_state, *checkpoint.ensemble_states]
    bad = non_finite_weights(states)
    if bad:
        raise DataError(f"refusing to write checkpoint {path}: weights {', '.join(bad[:3])} hold NaN or infinite "
                        "values (training diverged)")
    payload = {
        "format": FORMAT,
        "format_version": 3 if checkpoint.member_shift_rows else 2 if checkpoint.ensemble_states else 1,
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
    if checkpoint.tilt_prior is not None:
        payload["tilt_prior"] = dict(checkpoint.tilt_prior)
    if checkpoint.ensemble_states:
        payload["ensemble_states"] = [{k: v.detach().cpu() for k, v in state.items()}
                                      for state in checkpoint.ensemble_states]
    if checkpoint.member_shift_rows:
        check_member_shifts(checkpoint.member_shift_rows, checkpoint.n_members, checkpoint.image_shape)
        payload["member_shift_rows"] = [int(v) for v in checkpoint.member_shift_rows]
    payload["weights_sha256"] = weights_checksum([payload["model_state"], *payload.get("ensemble_states", [])])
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
                            sonographer_version=str(payload.get("sonographer_version", "")), path=path,
                            ensemble_states=list(payload.get("ensemble_states", [])),
                            tilt_prior=payload.get("tilt_prior"), member_shift_rows=payload.get("member_shift_rows"))
    if checkpoint.member_shift_rows is not None:
        try:
            check_member_shifts(checkpoint.member_shift_rows, checkpoint.n_members, image_shape)
        except DataError as error:
            raise DataError(f"checkpoint {path}: {error}") from None
        checkpoint.member_shift_rows = [int(v) for v in checkpoint.member_shift_rows]
    check_weights(payload, path)
    # Check the weights against the architecture now, so that a mismatch fails at load time.
    checkpoint.build_models()
    return checkpoint


def check_weights(payload: dict, path: Path) -> None:
    """DataError unless the payload's weights are all tensors, hold no NaN or infinite values and match
    its ``weights_sha256``."""
    states = [payload.get("model_state"), *payload.get("ensemble_states", [])]
    if not all(isinstance(state, dict) and all(isinstance(v, torch.Tensor) for v in state.values())
               for state in states):
        raise DataError(f"checkpoint {path}: its weights are not a set of tensors; it was edited or damaged")
    recorded = payload.get("weights_sha256")
    if recorded is None:
        raise DataError(f"checkpoint {path} has no weights checksum (written by an older sonographer); if you "
                        f"trust it, add one with: python scripts/add_checkpoint_checksum.py {path}")
    if recorded != weights_checksum(states):
        raise DataError(f"checkpoint {path}: its weights do not match their checksum; the file was edited or "
                        "damaged, use the original or train again")
    bad = non_finite_weights(states)
    if bad:
        raise DataError(f"checkpoint {path}: weights {', '.join(bad[:3])} hold NaN or infinite values "
                        "(a diverged training run); train again with a smaller --lr")


def check_member_shifts(shifts, n_members: int, image_shape: tuple[int, int]) -> None:
    """DataError unless ``shifts`` holds one whole number per member, each at most
    :data:`MAX_SHIFT_FRACTION` of the image rows in magnitude."""
    if not isinstance(shifts, (list, tuple)) or not all(isinstance(v, int) and not isinstance(v, bool)
                                                        for v in shifts):
        raise DataError(f"member shifts must be a list of whole numbers of rows, got {shifts!r}")
    if len(shifts) != n_members:
        raise DataError(f"{len(shifts)} row shifts for {n_members} ensemble networks: give one per network")
    limit = int(MAX_SHIFT_FRACTION * image_shape[0])
    if any(abs(v) > limit for v in shifts):
        raise DataError(f"row shifts {list(shifts)} exceed +-{limit} rows ({MAX_SHIFT_FRACTION:g} of the "
                        f"{image_shape[0]}-row images)")


def shift_rows(images, rows: int):
    """uint8 images (N, H, W) with their content moved up by ``rows`` (down when negative): rows leaving
    the image are dropped and the edge row is repeated into the rows that open up (no new dark band)."""
    import numpy as np

    if rows == 0:
        return images
    if rows > 0:
        return np.concatenate([images[:, rows:], np.repeat(images[:, -1:], rows, axis=1)], axis=1)
    return np.concatenate([np.repeat(images[:, :1], -rows, axis=1), images[:, :rows]], axis=1)


def make_ensemble(members: list[Checkpoint], member_shift_rows: list[int] | None = None) -> Checkpoint:
    """One checkpoint whose reward is the mean of ``members``' rewards (a seed ensemble).

    The members must be finished models of one method, architecture and image size (DataError
    otherwise).  A member that is itself an ensemble contributes each of its networks, so that an
    ensemble can be grown by more seeds (``[ens_of_3, s3, s4]`` is the ensemble of five).  The ensemble
    keeps the first member's training config and distance, records every member's path, training
    demonstrations and validation figure in ``info["members"]``, takes the union
    of their training demonstrations (what ``sonographer reward calibrate`` fits on), and has no
    calibration and no tilt prior: the members' calibrations do not apply to the mean; calibrate the ensemble
    itself (which also fits the tilt prior on the union of training demonstrations).

    ``member_shift_rows`` (one whole number per network) makes network k score images shifted up by that
    many rows (:func:`shift_rows`); an ensemble checkpoint given alone is re-made with these shifts."""
    if sum(m.n_members for m in members) < 2:
        raise DataError(f"an ensemble needs at least two networks, got {sum(m.n_members for m in members)}")
    first = members[0]
    for m in members:
        where = f"checkpoint {m.path}"
        if m.training_state is not None:
            raise DataError(f"{where} is an unfinished training run; finish it before ensembling")
        if m.method != first.method:
            raise DataError(f"{where} is {m.method}, {first.path} is {first.method}: ensemble one method")
        if m.network.to_dict() != first.network.to_dict() or tuple(m.image_shape) != tuple(first.image_shape):
            raise DataError(f"{where} has another architecture or image size than {first.path} "
                            f"({m.network.to_dict()}, {list(m.image_shape)} vs {first.network.to_dict()}, "
                            f"{list(first.image_shape)})")
        if m.member_shift_rows and member_shift_rows is None:
            raise DataError(f"{where} scores with row shifts {m.member_shift_rows}, which do not carry over to a "
                            "new ensemble: give the new ensemble's shifts (--shift-rows)")
    train_demos = sorted({name for m in members for name in m.info.get("train_demonstrations", [])})
    records, states = [], []
    for m in members:
        states += [m.model_state, *m.ensemble_states]
        records += m.info["members"] if m.ensemble_states else [
            {"path": str(m.path) if m.path else None,
             "train_demonstrations": m.info.get("train_demonstrations", []),
             "validation_demonstrations": m.info.get("validation_demonstrations", []),
             "best_validation_spearman": m.info.get("best_validation_spearman"),
             "seed": m.train.get("seed")}]
    info = {"ensemble": True, "train_demonstrations": train_demos, "members": records}
    if member_shift_rows is not None:
        check_member_shifts(list(member_shift_rows), len(states), tuple(first.image_shape))
    return Checkpoint(method=first.method, network=first.network, image_shape=tuple(first.image_shape),
                      model_state=states[0], train=dict(first.train), distance=first.distance,
                      info=info, ensemble_states=states[1:],
                      member_shift_rows=[int(v) for v in member_shift_rows] if member_shift_rows else None)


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
