"""Compounding and hole filling on small synthetic sweeps with known answers."""

from __future__ import annotations

import numpy as np
import pytest

from sonographer.tracked.compounding import CompoundingConfig, compound, output_grid
from sonographer.tracked.holes import fill_holes
from sonographer.tracked.compounding_config import HoleFillingElement
from sonographer.tracked.sequence import TrackedSequence

MM = 1e-3


def plane_sequence(frames: np.ndarray, z_m: list[float], pixel_m: float = 0.5 * MM,
                   shift_m=(0.0, 0.0)) -> TrackedSequence:
    """Frames lying in planes z = const, columns along x, rows along y (pixel (c, r) at (c, r) * pixel_m)."""
    poses = []
    for z in z_m:
        X = np.eye(4)
        X[0, 0] = X[1, 1] = pixel_m
        X[:3, 3] = (shift_m[0], shift_m[1], z)
        poses.append(X)
    return TrackedSequence(frames=frames, X_RefImage=np.stack(poses), timestamps_s=np.arange(len(z_m), dtype=float),
                           pixel_spacing_m=(pixel_m, pixel_m))


def test_output_grid_follows_plus_rule():
    frames = np.zeros((2, 4, 6), dtype=np.uint8)
    seq = plane_sequence(frames, [0.0, 3.2 * MM], shift_m=(1.0 * MM, -2.0 * MM))
    origin, size = output_grid(seq, CompoundingConfig(spacing_m=(0.5 * MM,) * 3))
    np.testing.assert_allclose(origin, [1.0 * MM, -2.0 * MM, 0.0])
    # extent: x 5 px * 0.5 = 2.5 mm -> 6 voxels; y 1.5 mm -> 4; z 3.2 mm / 0.5 = 6.4 -> round 6, + 1 = 7
    assert size == (6, 4, 7)
    # A clip rectangle shrinks the grid to its corners (clamped to the image).
    # Corners: columns max(0, 1) .. min(5, 1 + 2) = 1 .. 3, rows 1 .. min(3, 11) = 3: 1 mm each -> 3 voxels.
    _, clipped = output_grid(seq, CompoundingConfig(spacing_m=(0.5 * MM,) * 3, clip_origin_px=(1, 1), clip_size_px=(2, 10)))
    assert clipped[:2] == (3, 3)


def test_nearest_on_grid_reproduces_pixels_and_latest_mean_maximum():
    rng = np.random.default_rng(1)
    frames = rng.integers(1, 256, size=(2, 5, 7), dtype=np.uint8)
    seq = plane_sequence(frames, [0.0, 0.0])            # both frames on the same plane
    base = dict(spacing_m=(0.5 * MM,) * 3, interpolation="nearest")
    latest = compound(seq, CompoundingConfig(**base, compounding="latest"))
    maximum = compound(seq, CompoundingConfig(**base, compounding="maximum"))
    mean = compound(seq, CompoundingConfig(**base, compounding="mean"))
    assert latest.data.shape == (1, 5, 7)
    np.testing.assert_array_equal(latest.data[0], frames[1])
    np.testing.assert_array_equal(maximum.data[0], np.maximum(frames[0], frames[1]))
    # PLUS's integer running mean: (256 v1 + v0 * 256) // 512 = floor((v0 + v1) / 2)
    np.testing.assert_array_equal(mean.data[0], (frames[0].astype(int) + frames[1]) // 2)
    assert latest.covered.all()


def test_linear_splat_at_voxel_centre_half_way_between_planes():
    # One pixel of value 200 at (0.25, 0.25, 0.25) mm: fractional position (0.5, 0.5, 0.5) in a 0.5 mm grid,
    # so all 8 trilinear weights are exactly 0.125 and MAXIMUM writes all 8 voxels.
    frames = np.zeros((2, 2, 2), dtype=np.uint8)
    frames[1, 0, 0] = 200
    seq = TrackedSequence(frames=frames, X_RefImage=np.stack([np.diag([0.5 * MM, 0.5 * MM, 1, 1]),
                                                              np.diag([0.5 * MM, 0.5 * MM, 1, 1])]),
                          timestamps_s=[0, 1], pixel_spacing_m=(0.5 * MM, 0.5 * MM))
    seq.X_RefImage[1, :3, 3] = (0.25 * MM, 0.25 * MM, 0.25 * MM)
    seq.X_RefImage[0, :3, 3] = (0.0, 0.0, 0.0)
    vol = compound(seq, CompoundingConfig(spacing_m=(0.5 * MM,) * 3, interpolation="linear", compounding="maximum"))
    # Grid: x, y from 0 to 0.75 mm -> round(1.5) + 1 = 3 voxels; z from 0 to 0.25 mm -> round(0.5) + 1 = 2.
    assert vol.shape_xyz == (3, 3, 2)
    expected = np.zeros((2, 3, 3), dtype=np.uint8)
    expected[:2, :2, :2] = 200
    np.testing.assert_array_equal(vol.data, expected)


def test_linear_mean_of_a_constant_image_is_that_constant():
    frames = np.full((3, 12, 16), 90, dtype=np.uint8)
    seq = plane_sequence(frames, [0.0, 0.37 * MM, 0.81 * MM], pixel_m=0.13 * MM, shift_m=(0.011 * MM, 0.023 * MM))
    vol = compound(seq, CompoundingConfig(spacing_m=(0.3 * MM,) * 3, interpolation="linear", compounding="mean"))
    assert vol.covered.any()
    assert set(np.unique(vol.data[vol.covered])) == {90}
    assert (vol.data[~vol.covered] == 0).all()


def test_maximum_is_order_independent():
    rng = np.random.default_rng(7)
    frames = rng.integers(0, 256, size=(4, 10, 14), dtype=np.uint8)
    z = [0.0, 0.21 * MM, 0.43 * MM, 0.62 * MM]
    seq = plane_sequence(frames, z, pixel_m=0.17 * MM)
    config = CompoundingConfig(spacing_m=(0.25 * MM,) * 3, interpolation="linear", compounding="maximum")
    forward = compound(seq, config)
    backward = compound(seq.subset([3, 2, 1, 0]), config)
    np.testing.assert_array_equal(forward.data, backward.data)
    np.testing.assert_array_equal(forward.covered, backward.covered)
    assert forward.data.max() > 0


def test_frames_outside_the_grid_edge_are_skipped_not_wrapped():
    frames = np.full((1, 4, 4), 50, dtype=np.uint8)
    seq = plane_sequence(frames, [0.0])
    config = CompoundingConfig(spacing_m=(0.5 * MM,) * 3, interpolation="nearest", compounding="maximum",
                               output_origin_m=(1.0 * MM, 0.0, 0.0), output_size=(3, 4, 1))
    vol = compound(seq, config)
    # Columns 2, 3 (x = 1.0, 1.5 mm) land in voxels 0, 1; voxel 2 (x = 2.0 mm) receives nothing.
    np.testing.assert_array_equal(vol.data[0, :, :2], 50)
    np.testing.assert_array_equal(vol.data[0, :, 2], 0)


def test_projection_mask_is_the_swept_footprint():
    frames = np.full((2, 6, 8), 120, dtype=np.uint8)
    seq = plane_sequence(frames, [0.0, 1.0 * MM], pixel_m=0.5 * MM)
    vol = compound(seq, CompoundingConfig(spacing_m=(0.5 * MM,) * 3, interpolation="nearest"))
    mask = vol.projection_mask()
    assert mask.mask.shape == (6, 8) and mask.mask.all()
    assert mask.contains(np.array([[1.0 * MM, 1.0 * MM], [10 * MM, 0.0]])).tolist() == [True, False]


def test_stick_interpolates_between_two_known_planes():
    data = np.zeros((1, 1, 7), dtype=np.uint8)
    known = np.zeros_like(data, dtype=bool)
    data[0, 0, 1], data[0, 0, 5] = 10, 20
    known[0, 0, [1, 5]] = True
    out, filled = fill_holes(data, known, [HoleFillingElement(type="STICK", stick_length_limit=9, number_of_sticks=1)])
    # Hole x = 2: back 1 step to 10, forward 3 steps to 20; total 5; w_fwd = (1 + 1) / 5 = 0.4 -> 0.6*10 + 0.4*20 = 14.
    # x = 3: w = 0.6 -> 16; x = 4: w = 0.8 -> 18.  x = 0 and 6 have a known voxel on one side only.
    assert out[0, 0].tolist() == [0, 10, 14, 16, 18, 20, 0]
    assert filled[0, 0].tolist() == [False, False, True, True, True, False, False]
    # A stick longer than the limit does not fill: limit 4 allows fwd + rvs + 1 <= 4.
    out, filled = fill_holes(data, known, [HoleFillingElement(type="STICK", stick_length_limit=4, number_of_sticks=1)])
    assert not filled.any()


def test_distance_weighted_and_nearest_fill_a_single_hole():
    data = np.full((3, 3, 3), 60, dtype=np.uint8)
    data[0] = 30
    known = np.ones_like(data, dtype=bool)
    known[1, 1, 1] = False
    data[1, 1, 1] = 0
    inverse = HoleFillingElement(type="DISTANCE_WEIGHT_INVERSE", size=3, min_known_ratio=0.5)
    out, filled = fill_holes(data, known, [inverse])
    # 9 voxels of 30 below, 17 of 60 around and above, weighted 1/distance (1, 1/sqrt2, 1/sqrt3 shells).
    w = {1: 1.0, 2: 1 / np.sqrt(np.float32(2)), 3: 1 / np.sqrt(np.float32(3))}
    num = den = 0.0
    for z in range(3):
        for y in range(3):
            for x in range(3):
                d2 = (z - 1) ** 2 + (y - 1) ** 2 + (x - 1) ** 2
                if d2:
                    num += data[z, y, x] * float(np.float32(w[d2]))
                    den += float(np.float32(w[d2]))
    assert filled[1, 1, 1] and out[1, 1, 1] == int(num / den)
    nearest = HoleFillingElement(type="NEAREST_NEIGHBOR", size=3, min_known_ratio=0.5)
    out, _ = fill_holes(data, known, [nearest])
    assert out[1, 1, 1] == int((9 * 30 + 17 * 60) / 26)
    # Elements are tried in order: an impossible ratio fails, the next element fills.
    strict = HoleFillingElement(type="NEAREST_NEIGHBOR", size=3, min_known_ratio=0.99)
    out, filled = fill_holes(data, known, [strict, inverse])
    assert filled[1, 1, 1] and out[1, 1, 1] == int(num / den)


def test_bad_compounding_config_is_refused():
    from sonographer.errors import ConfigError

    with pytest.raises(ConfigError, match="interpolation 'cubic'"):
        CompoundingConfig(interpolation="cubic")
    with pytest.raises(ConfigError, match="spacing"):
        CompoundingConfig(spacing_m=(0.0, 1.0, 1.0))


def test_pixel_rejection_threshold_skips_dark_pixels():
    frames = np.array([[[10, 200, 30, 180]]], dtype=np.uint8)
    seq = plane_sequence(frames, [0.0])
    config = CompoundingConfig(spacing_m=(0.5 * MM,) * 3, interpolation="nearest", compounding="maximum",
                               pixel_rejection_threshold=50)
    vol = compound(seq, config)
    assert vol.data[0, 0].tolist() == [0, 200, 0, 180]
    assert vol.covered[0, 0].tolist() == [False, True, False, True]


def test_latest_linear_takes_the_last_frame_where_planes_coincide():
    frames = np.stack([np.full((6, 8), 40, np.uint8), np.full((6, 8), 90, np.uint8)])
    seq = plane_sequence(frames, [0.1 * MM, 0.1 * MM], pixel_m=0.21 * MM)
    vol = compound(seq, CompoundingConfig(spacing_m=(0.5 * MM,) * 3, interpolation="linear", compounding="latest"))
    assert vol.covered.any() and set(np.unique(vol.data[vol.covered])) == {90}
    swapped = compound(seq.subset([1, 0]), CompoundingConfig(spacing_m=(0.5 * MM,) * 3, interpolation="linear",
                                                             compounding="latest"))
    assert set(np.unique(swapped.data[swapped.covered])) == {40}


def test_fan_mask_follows_plus_edges_and_radii():
    from sonographer.tracked.compounding import fan_mask

    config = CompoundingConfig(fan_angles_deg=(-45.0, 45.0), fan_origin_px=(10.0, 0.0),
                               fan_radius_start_px=3.0, fan_radius_stop_px=8.0)
    mask = fan_mask(config, rows=12, cols=21)
    # Row 5: edges at ceil(-5 + 10 + 1) = 6 and floor(5 + 10 - 1) = 14; stop radius: dx = sqrt(64 - 25) = 6.24
    # -> columns ceil(10 - 6.24 + 1) = 5 .. floor(10 + 6.24 - 1) = 15; start radius 3 < 5: nothing skipped.
    assert np.flatnonzero(mask[5]).tolist() == list(range(6, 15))
    # Row 2: edges 9 .. 11; inside the start radius (dx = sqrt(9 - 4) = 2.24): skip ceil(8.76) = 9 .. floor(11.24) = 11.
    assert not mask[2].any()
    # Rows beyond the stop radius are empty.
    assert not mask[9:].any()
    assert fan_mask(CompoundingConfig(), 12, 21) is None


def test_fan_clipping_limits_what_is_pasted():
    frames = np.full((1, 12, 21), 77, dtype=np.uint8)
    seq = plane_sequence(frames, [0.0], pixel_m=0.5 * MM)
    config = CompoundingConfig(spacing_m=(0.5 * MM,) * 3, interpolation="nearest", compounding="maximum",
                               fan_angles_deg=(-45.0, 45.0), fan_origin_px=(10.0, 0.0), fan_radius_stop_px=8.0)
    from sonographer.tracked.compounding import fan_mask

    vol = compound(seq, config)
    np.testing.assert_array_equal(vol.covered[0], fan_mask(config, 12, 21))


def test_plus_config_written_reads_back_as_the_same_compounding_config(tmp_path):
    from sonographer.tracked.plus_config import config_from_plus, plus_settings
    from sonographer.tracked.plus_config import read_plus_config, write_plus_config

    config = CompoundingConfig(
        spacing_m=(0.4 * MM, 0.5 * MM, 0.25 * MM), interpolation="nearest", compounding="latest",
        clip_origin_px=(3, 4), clip_size_px=(100, 80), skip_interval=2, pixel_rejection_threshold=5.0,
        hole_filling=(HoleFillingElement(type="STICK", stick_length_limit=7, number_of_sticks=2),
                      HoleFillingElement(type="GAUSSIAN", size=5, stdev=0.75, min_known_ratio=0.25)),
        fan_angles_deg=(-30.0, 40.0), fan_origin_px=(50.0, 2.0), fan_radius_start_px=10.0, fan_radius_stop_px=90.0)
    image_to_probe = np.array([[0.1, 0, 0, 5.0], [0, 0.2, 0, -3.0], [0, 0, 1, 0.5], [0, 0, 0, 1]])
    path = write_plus_config(tmp_path / "PlusDeviceSet_sweep.xml", {("Image", "Probe"): image_to_probe},
                             plus_settings(config))
    device_set = read_plus_config(path)
    np.testing.assert_array_equal(device_set.transform("Image", "Probe"), image_to_probe)
    back = config_from_plus(device_set)
    assert back.interpolation == "nearest" and back.compounding == "latest"
    assert back.clip_origin_px == (3, 4) and back.clip_size_px == (100, 80) and back.skip_interval == 2
    assert back.hole_filling == config.hole_filling and back.pixel_rejection_threshold == 5.0
    assert back.fan_angles_deg == (-30.0, 40.0) and back.fan_origin_px == (50.0, 2.0)
    np.testing.assert_allclose(back.spacing_m, config.spacing_m, rtol=1e-15)


def test_compounded_sweep_resliced_at_a_frame_pose_gives_that_frame_back():
    """Interface check with the imaging slicer: same pixel convention (sonographer.geometry) both ways."""
    from sonographer.geometry import ImageGeometry, probe_pose_from_vector
    from sonographer.imaging.slicing import slice_volume

    geometry = ImageGeometry(width_m=0.03, depth_m=0.02, rows=40, cols=60)
    centres = geometry.pixel_centers_I()
    # A smooth pattern in the imaging plane: splatting then reslicing blurs it by well under a grey level.
    pattern = 120 + 80 * np.sin(centres[..., 0] / 0.004) * np.cos(centres[..., 2] / 0.006)
    poses = np.stack([probe_pose_from_vector(0.001, -0.004 + 0.0004 * k, 0.0, rz=0.3) for k in range(21)])
    frames = np.stack([np.rint(pattern).astype(np.uint8)] * len(poses))
    seq = TrackedSequence.from_probe_poses(frames, poses, geometry, timestamps_s=0.05 * np.arange(len(poses)))
    vol = compound(seq, CompoundingConfig(spacing_m=(0.3 * MM,) * 3, interpolation="linear", compounding="mean"))
    resliced = slice_volume(vol, poses[10], geometry)
    inner = (slice(4, -4), slice(4, -4))                   # away from the swept region's edges
    difference = np.abs(resliced[inner] - frames[10][inner].astype(float))
    # (measured: median 0.09, 95th percentile 0.7; shifting the slice by 1.5 mm gives a median of 9.8)
    assert np.median(difference) <= 0.5 and np.percentile(difference, 95) <= 2.0
