"""Adds the weights checksum (``weights_sha256``) to reward checkpoints written before checksums existed.

Nothing but that one key changes: the script reads each file, computes
:func:`sonographer.models.checkpoint.weights_checksum` over its scoring weights, writes the same payload
with the key added (atomically), reads the result back and checks that every other entry is equal to the
original's.  A file that already has a checksum is verified and left as it is (a WRONG checksum is reported
and never replaced: such a file was edited or damaged); a file whose weights hold NaN or infinite values is
refused.  Only run it on checkpoints you trust.

Usage::

    python scripts/add_checkpoint_checksum.py models/checkpoints/*.pt
"""

from __future__ import annotations

import argparse
import io
import sys
from pathlib import Path

import torch

from sonographer.errors import DataError
from sonographer.models.checkpoint import FORMAT, load_checkpoint, non_finite_weights, weights_checksum
from sonographer.reporting import atomic_write_bytes


def _equal(a, b) -> bool:
    """Deep equality of checkpoint payload entries (tensors bit for bit)."""
    if isinstance(a, torch.Tensor) or isinstance(b, torch.Tensor):
        return (isinstance(a, torch.Tensor) and isinstance(b, torch.Tensor) and a.dtype == b.dtype
                and a.shape == b.shape and torch.equal(a, b))
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_equal(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        return type(a) is type(b) and len(a) == len(b) and all(_equal(x, y) for x, y in zip(a, b))
    return a == b


def add_checksum(path: Path) -> str:
    """Adds the checksum to ``path``; returns what was done ("added", "verified").  DataError on a file that
    is not a checkpoint, has non-finite weights or a wrong checksum."""
    payload = torch.load(path, map_location="cpu", weights_only=True)
    if not isinstance(payload, dict) or payload.get("format") != FORMAT:
        raise DataError(f"{path} is not a sonographer reward checkpoint")
    states = [payload["model_state"], *payload.get("ensemble_states", [])]
    checksum = weights_checksum(states)
    if "weights_sha256" in payload:
        if payload["weights_sha256"] != checksum:
            raise DataError(f"{path}: its weights do not match the checksum it holds; left unchanged")
        load_checkpoint(path)
        return "verified"
    bad = non_finite_weights(states)
    if bad:
        raise DataError(f"{path}: weights {', '.join(bad[:3])} hold NaN or infinite values; left unchanged")
    updated = {**payload, "weights_sha256": checksum}
    buffer = io.BytesIO()
    torch.save(updated, buffer)
    atomic_write_bytes(path, buffer.getvalue())
    reread = torch.load(path, map_location="cpu", weights_only=True)
    if set(reread) != set(payload) | {"weights_sha256"} or not all(_equal(reread[k], payload[k]) for k in payload):
        raise DataError(f"{path}: the rewritten file differs from the original in more than the checksum")
    load_checkpoint(path)  # loads with the checksum now required
    return "added"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("checkpoints", nargs="+", type=Path, help="reward checkpoints (.pt)")
    args = parser.parse_args(argv)
    status = 0
    for path in args.checkpoints:
        try:
            print(f"{path}: checksum {add_checksum(path)}")
        except DataError as error:
            print(f"add_checkpoint_checksum: error: {error}", file=sys.stderr)
            status = 2
    return status


if __name__ == "__main__":
    sys.exit(main())
