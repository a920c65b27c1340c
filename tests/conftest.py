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

SHARED_DATA = Path(os.environ.get("SONOGRAPHER_SHARED_DATA", Path(__file__).resolve().parents[2] / "shared" / "data"))


@pytest.fixture
def plus_data_dir() -> Path:
    """The PLUS test data folder (``../shared/data/plus``); skips the test where it is absent."""
    folder = SHARED_DATA / "plus"
    if not folder.is_dir():
        pytest.skip(f"PLUS test data not found at {folder} (set SONOGRAPHER_SHARED_DATA)")
    return folder
