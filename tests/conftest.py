"""Shared test set-up: one torch thread (two are 30-100x slower on a shared 2-core machine)."""

import os
from pathlib import Path

import pytest

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

try:
    import torch

    torch.set_num_threads(1)
except ImportError:  # pragma: no cover
    pass


def record_quick_demos(folder: Path, phantom: str, seed: int, **config) -> Path:
    """Two short kinematic demonstrations of ``phantom`` (5 Hz, 0.4 s hold, 128 x 128) in ``folder``;
    ``config`` overrides other :class:`~sonographer.demos.recording.RecordConfig` fields (e.g. off_target)."""
    from sonographer.demos.expert import ExpertConfig
    from sonographer.demos.recording import RecordConfig, record_demonstrations

    record_demonstrations(RecordConfig(phantom, **{"count": 2, "seed": seed, "rows": 128, "cols": 128,
                                                   "mode": "kinematic",
                                                   "expert": ExpertConfig(rate_hz=5.0, hold_s=0.4), **config}),
                          folder, show_progress=False)
    return folder


def _shared_data_candidates() -> list[Path]:
    """Where the shared test data may be: $SONOGRAPHER_SHARED_DATA, ``../shared/data`` beside the
    checkout, or the project's work folder ``/work/shared/data``."""
    if "SONOGRAPHER_SHARED_DATA" in os.environ:
        return [Path(os.environ["SONOGRAPHER_SHARED_DATA"])]
    return [Path(__file__).resolve().parents[2] / "shared" / "data", Path("/work/shared/data")]


@pytest.fixture
def plus_data_dir() -> Path:
    """The PLUS test data folder (``../shared/data/plus``); skips the test where it is absent."""
    for folder in (c / "plus" for c in _shared_data_candidates()):
        if folder.is_dir():
            return folder
    pytest.skip("PLUS test data not found in " + ", ".join(str(c) for c in _shared_data_candidates())
                + " (set SONOGRAPHER_SHARED_DATA)")
