"""The fast trilinear MAXIMUM path (run-reduced, blocked) against the per-pixel reference path."""

from __future__ import annotations

import numpy as np
import pytest

from sonographer.tracked import compounding
from sonographer.tracked.compounding import CompoundingConfig, compound
from sonographer.tracked.sequence import TrackedSequence

MM = 1e-3


def oblique_sweep(n_frames: int = 6, rows: int = 40, cols: int = 56, seed: int = 0) -> TrackedSequence:
    """Frames tilted and turned a little each, pixels finer than the voxels, random grey levels."""
    rng = np.random.default_rng(seed)
    frames = rng.integers(0, 256, size=(n_frames, rows, cols), dtype=np.uint8)
    poses = []
    for k in range(n_frames):
        a, b = 0.3 * rng.standard_normal(), 0.3 * rng.standard_normal()
        Rz = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
        Rx = np.array([[1, 0, 0], [0, np.cos(b), -np.sin(b)], [0, np.sin(b), np.cos(b)]])
        X = np.eye(4)
        X[:3, :3] = Rz @ Rx @ np.diag([0.11 * MM, 0.13 * MM, 1.0])
        X[:3, 3] = (0.37 * MM * k, 0.21 * MM * k, 0.5 * MM * k)
        poses.append(X)
    return TrackedSequence(frames=frames, X_RefImage=np.stack(poses), timestamps_s=np.arange(n_frames, dtype=float),
                           pixel_spacing_m=(0.11 * MM, 0.13 * MM))


def reference(seq, config, monkeypatch):
    with monkeypatch.context() as m:
        m.setattr(compounding, "_maximum_linear_frame", lambda *args, **kwargs: False)
        return compound(seq, config)


@pytest.mark.parametrize("extra", [
    {},
    {"clip_origin_px": (3, 2), "clip_size_px": (40, 30)},
    {"pixel_rejection_threshold": 40.5},
    {"fan_angles_deg": (-25.0, 25.0), "fan_origin_px": (28.0, -5.0), "fan_radius_start_px": 8.0,
     "fan_radius_stop_px": 45.0},
])
def test_fast_maximum_equals_the_per_pixel_path(extra, monkeypatch):
    seq = oblique_sweep()
    config = CompoundingConfig(spacing_m=(0.3 * MM,) * 3, interpolation="linear", compounding="maximum", **extra)
    fast = compound(seq, config)
    slow = reference(seq, config, monkeypatch)
    assert fast.data.any()
    np.testing.assert_array_equal(fast.data, slow.data)
    np.testing.assert_array_equal(fast.covered, slow.covered)
    for key in ("contributions", "pixels_inside"):
        assert fast.metadata[key] == slow.metadata[key]


def test_fast_maximum_with_frames_partly_outside_a_fixed_grid(monkeypatch):
    seq = oblique_sweep(seed=3)
    # A fixed output grid smaller than the sweep: frames cross its border, their outside pixels are dropped.
    config = CompoundingConfig(spacing_m=(0.25 * MM,) * 3, interpolation="linear", compounding="maximum",
                               output_origin_m=(0.5 * MM, 0.4 * MM, 0.2 * MM), output_size=(14, 12, 9))
    fast = compound(seq, config)
    slow = reference(seq, config, monkeypatch)
    assert 0 < fast.metadata["pixels_inside"] < seq.frames.size
    np.testing.assert_array_equal(fast.data, slow.data)
    np.testing.assert_array_equal(fast.covered, slow.covered)
    assert fast.metadata["contributions"] == slow.metadata["contributions"]
