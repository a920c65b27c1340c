"""Coarse planner: candidate validity, smoothing (with the R_z wrap), known optima, real slices of a
hand-made vessel volume, and bad input."""

import math

import numpy as np
import pytest

from sonographer.errors import DataError
from sonographer.geometry import PROBE_WIDTH_M, ImageGeometry
from sonographer.planning.coarse import (CoarsePlannerConfig, check_image_shape, coarse_plan_volume,
                                         footprint_inside_mask, make_pose_grid, plan_coarse, slice_geometry,
                                         smooth_reward_field)
from sonographer.planning.metrics import vessel_errors
from sonographer.tracked.volume import ProjectionMask, Volume


def _rect_mask(x_len, y_len, spacing=0.001):
    nx, ny = int(round(x_len / spacing)) + 1, int(round(y_len / spacing)) + 1
    return ProjectionMask(mask=np.ones((ny, nx), bool), origin_m=np.array([-x_len / 2, -y_len / 2]),
                          spacing_m=np.array([spacing, spacing]))


def test_probe_line_validity_matches_geometry():
    mask = _rect_mask(0.100, 0.030)  # 100 mm along x, 30 mm along y
    assert footprint_inside_mask(mask, 0.0, 0.0, 0.0)  # long axis along x fits
    assert not footprint_inside_mask(mask, 0.0, 0.0, math.pi / 2)  # 37.5 mm across a 30 mm strip does not
    # Along x the centre may move until the line end reaches the edge.
    half = 0.050 - PROBE_WIDTH_M / 2
    assert footprint_inside_mask(mask, half - 0.0006, 0.0, 0.0)
    assert not footprint_inside_mask(mask, half + 0.0015, 0.0, 0.0)
    grid = make_pose_grid(mask, CoarsePlannerConfig(), surface_z_m=0.0)
    assert grid.shape[2:] == (36, 13)  # R_z 0..175, R_x -30..30
    irz90 = int(np.argmin(np.abs(grid.rzs - math.pi / 2)))
    assert not grid.valid[:, :, irz90].any()
    assert grid.valid[:, :, 0].any()
    # Validity does not depend on R_x (tilting about the long axis keeps the footprint line).
    assert np.all(grid.valid == grid.valid[..., :1])


def test_closed_form_reward_optimum_found():
    mask = _rect_mask(0.090, 0.060)
    config = CoarsePlannerConfig(window=[1, 1, 1, 1])
    grid = make_pose_grid(mask, config, surface_z_m=0.01)
    target = np.array([0.012, -0.009, math.radians(40), math.radians(-10)])

    def reward(poses):
        # Closed form of the pose: peak at the target (x, y, rz, rx), on grid nodes.
        x, y = poses[:, 0, 3], poses[:, 1, 3]
        rz = np.arctan2(poses[:, 1, 0], poses[:, 0, 0])
        tilt = np.arcsin(np.clip(poses[:, 2, 1], -1, 1))  # y_I's z component = -sin(rx)... sign below
        return np.exp(-((x - target[0]) / 0.01) ** 2 - ((y - target[1]) / 0.01) ** 2
                      - ((rz - target[2]) / 0.3) ** 2 - ((-tilt - target[3]) / 0.3) ** 2)

    result = plan_coarse(grid, reward, config)
    np.testing.assert_allclose(result.vector[[0, 1, 5, 3]], target, atol=1e-9)
    assert result.vector[2] == 0.01
    assert result.n_images == int(grid.valid.sum())
    assert result.reward == pytest.approx(1.0)


def test_smoothing_rejects_isolated_spike():
    mask = _rect_mask(0.090, 0.060)
    config = CoarsePlannerConfig()
    grid = make_pose_grid(mask, config, surface_z_m=0.0)
    spike_index = (len(grid.xs) // 2 + 4, len(grid.ys) // 2 - 3, 4, 2)
    assert grid.valid[spike_index]
    spike = (grid.xs[spike_index[0]], grid.ys[spike_index[1]], grid.rzs[4], grid.rxs[2])
    broad = (0.0, 0.0, math.radians(90), 0.0)

    def reward(poses):
        x, y = poses[:, 0, 3], poses[:, 1, 3]
        rz = np.arctan2(poses[:, 1, 0], poses[:, 0, 0]) % math.pi
        out = 0.8 * np.exp(-((x - broad[0]) / 0.02) ** 2 - ((y - broad[1]) / 0.02) ** 2 - ((rz - broad[2]) / 0.5) ** 2)
        is_spike = (np.isclose(x, spike[0]) & np.isclose(y, spike[1]) & np.isclose(rz, spike[2] % math.pi)
                    & np.isclose(np.arcsin(-poses[:, 2, 1]), spike[3]))
        return np.where(is_spike, 1.0, out)

    smoothed = plan_coarse(grid, reward, config)
    raw = plan_coarse(grid, reward, CoarsePlannerConfig(window=[1, 1, 1, 1]))
    assert raw.reward == 1.0  # without smoothing the outlier wins
    assert smoothed.reward < 1.0
    assert abs(smoothed.vector[0] - broad[0]) <= 0.003 and abs(smoothed.vector[1]) <= 0.003
    assert abs(smoothed.vector[5] - broad[2]) <= math.radians(5) + 1e-9


def test_rz_wrap_mirrors_rx():
    shape = (1, 1, 36, 13)
    field = np.zeros(shape)
    valid = np.ones(shape, bool)
    field[0, 0, 0, 2] = 27.0  # rz = 0, rx = -20 deg
    wrapped = smooth_reward_field(field, valid, (1, 1, 3, 1), wrap_rz=True)
    plain = smooth_reward_field(field, valid, (1, 1, 3, 1), wrap_rz=False)
    # rz = 175 with rx = +20 deg (index 10) neighbours rz = 0 with rx = -20 deg.
    assert wrapped[0, 0, 35, 10] == pytest.approx(9.0)
    assert wrapped[0, 0, 35, 2] == 0.0
    assert plain[0, 0, 35, 10] == 0.0
    # Normalised convolution at the unwrapped edge averages over 2 cells.
    assert plain[0, 0, 0, 2] == pytest.approx(13.5)
    assert wrapped[0, 0, 0, 2] == pytest.approx(9.0)


def test_invalid_cells_do_not_count_in_smoothing():
    field = np.array([1.0, 5.0, 3.0]).reshape(3, 1, 1, 1)
    valid = np.array([True, False, True]).reshape(3, 1, 1, 1)
    out = smooth_reward_field(field, valid, (3, 1, 1, 1), wrap_rz=False)
    assert out[0, 0, 0, 0] == 1.0 and np.isnan(out[1, 0, 0, 0]) and out[2, 0, 0, 0] == 3.0


def _vessel_volume():
    """Uniform speckle-free tissue (value 60) with a bright tube of radius 2 mm along a known line."""
    spacing = 0.0007
    nx, ny, nz = 101, 81, 60
    origin = np.array([-0.035, -0.028, -0.0413])
    ii, jj, kk = np.meshgrid(np.arange(nx), np.arange(ny), np.arange(nz), indexing="ij")
    p = origin + np.stack([ii, jj, kk], -1) * spacing
    angle = math.radians(30)
    d = np.array([math.cos(angle), math.sin(angle), 0.0])
    p_C = np.array([0.003, -0.004, -0.022])
    w = p - p_C
    dist = np.linalg.norm(w - (w @ d)[..., None] * d, axis=-1)
    data = np.where(dist < 0.002, 220, 60).astype(np.uint8).transpose(2, 1, 0)
    return Volume(data=data, origin_m=origin, spacing_m=np.full(3, spacing)), p_C, d


def test_plans_on_real_slices_of_vessel_volume():
    volume, p_C, d = _vessel_volume()
    geometry = slice_geometry((32, 32), depth_m=0.040)

    def score(images):
        # Stand-in reward: mean brightness of the image's central columns (the vessel centred and along).
        assert images.dtype == np.uint8 and images.shape[1:] == (32, 32)
        return images[:, :, 8:24].mean(axis=(1, 2)) / 255.0

    # Unsmoothed, so the known optimum is exact: the grid holds rz = 30 deg and a point 0.1 mm off the line.
    config = CoarsePlannerConfig(xy_step_mm=3.0, rz_step_deg=10.0, rx_min_deg=0.0, rx_max_deg=0.0,
                                 window=[1, 1, 1, 1])
    result = coarse_plan_volume(volume, score, geometry, config)
    assert result.vector[2] == pytest.approx(volume.origin_m[2] + (volume.data.shape[0] - 0.5) * 0.0007)
    e = vessel_errors(result.pose, p_C, d)
    assert e.position_m < 0.0005
    assert math.degrees(e.rotation_rad) == pytest.approx(0.0, abs=1e-6)
    assert result.timings_s["slice"] > 0 and result.timings_s["score"] > 0
    poses, values = result.top_candidates(5)
    assert poses.shape == (5, 4, 4) and np.all(np.diff(values) <= 0)


def test_empty_or_too_small_mask_raises():
    volume = Volume(data=np.zeros((10, 10, 10), np.uint8), origin_m=np.zeros(3), spacing_m=np.full(3, 0.001))
    with pytest.raises(DataError, match="no covered voxel"):
        coarse_plan_volume(volume, lambda im: np.zeros(len(im)), ImageGeometry(rows=8, cols=8))
    small = np.zeros((10, 30, 30), np.uint8)
    small[:, 5:25, 5:25] = 100  # 20 mm square: no 37.5 mm probe line fits
    volume = Volume(data=small, origin_m=np.zeros(3), spacing_m=np.full(3, 0.001))
    with pytest.raises(DataError, match="no virtual probe line"):
        coarse_plan_volume(volume, lambda im: np.zeros(len(im)), ImageGeometry(rows=8, cols=8))


def test_reward_model_for_another_image_size_raises():
    check_image_shape((64, 64), 64, 64)
    with pytest.raises(DataError, match="expects 64x64 images but the live images are 128x128"):
        check_image_shape((64, 64), 128, 128)


def test_tilted_plane_must_stay_over_the_mask():
    # Strip 100 mm (x) by 40 mm (y); probe along x at y = +15 mm, 5 mm from the +y edge.
    mask = _rect_mask(0.100, 0.040)
    config = CoarsePlannerConfig(xy_step_mm=5.0, rz_max_deg=10.0, rz_step_deg=10.0, rx_min_deg=-20.0,
                                 rx_max_deg=20.0, rx_step_deg=20.0)
    grid = make_pose_grid(mask, config, surface_z_m=0.0, depth_m=0.05)
    ix, iy = int(np.argmin(np.abs(grid.xs))), int(np.argmin(np.abs(grid.ys - 0.015)))
    # rx = +20 deg tilts the deep edge toward +y (50 mm * sin 20 deg = 17 mm: off the strip); -20 deg stays.
    np.testing.assert_allclose(np.degrees(grid.rxs), [-20, 0, 20])
    assert list(grid.valid[ix, iy, 0]) == [True, True, False]
    paper_rule = make_pose_grid(mask, CoarsePlannerConfig(**{**config.__dict__, "full_image": False}), 0.0,
                                depth_m=0.05)
    assert list(paper_rule.valid[ix, iy, 0]) == [True, True, True]


def test_virtual_slice_shape_and_repeat_upsampling():
    from sonographer.planning.coarse import VolumeSliceReward, virtual_slice_shape

    assert virtual_slice_shape((256, 256), (32, 32), 2) == (64, 64)
    assert virtual_slice_shape((256, 256), (32, 32), 0) == (256, 256)  # off
    assert virtual_slice_shape((128, 128), (64, 64), 2) == (128, 128)  # nothing to save
    assert virtual_slice_shape((100, 100), (32, 32), 2) == (100, 100)  # does not divide
    assert virtual_slice_shape((256, 256), None, 2) == (256, 256)      # unknown network size
    volume, _, _ = _vessel_volume()
    seen = {}

    def score(images):
        seen["images"] = images
        return images.reshape(len(images), -1).mean(axis=1)

    coarse = ImageGeometry(depth_m=0.04, rows=16, cols=16)
    reward = VolumeSliceReward(volume, coarse, score, upsample=(4, 4))
    from sonographer.geometry import probe_pose_from_vector
    poses = np.stack([probe_pose_from_vector(0.003, -0.004, -0.0003, rz=math.radians(30))])
    reward(poses)
    images = seen["images"]
    assert images.shape == (1, 64, 64) and images.dtype == np.uint8
    # Each sliced pixel became a 4 x 4 block: area averaging (what the network does) gives it back.
    import cv2
    from sonographer.imaging.slicing import slice_volume
    direct = slice_volume(volume, poses, coarse, dtype=np.uint8)
    back = cv2.resize(images[0].astype(np.float32), (16, 16), interpolation=cv2.INTER_AREA)
    np.testing.assert_array_equal(back, direct[0].astype(np.float32))


def _grid(valid=None):
    from sonographer.planning.coarse import PoseGrid

    xs, ys = np.arange(4) * 0.003, np.arange(3) * 0.003 - 0.003
    rzs, rxs = np.radians(np.arange(0, 180, 5.0)), np.radians([-10.0, -5.0, 0.0, 5.0, 10.0])
    shape = (len(xs), len(ys), len(rzs), len(rxs))
    return PoseGrid(xs, ys, rzs, rxs, 0.0, np.ones(shape, bool) if valid is None else valid)


def test_interpolate_field_known_answers():
    from sonographer.planning.coarse import interpolate_field

    grid = _grid()
    X, Y, RZ, RX = np.meshgrid(grid.xs, grid.ys, grid.rzs, grid.rxs, indexing="ij")
    linear = 2.0 * X - 3.0 * Y + 0.5 * RZ + 0.25 * RX   # multilinear interpolation is exact on it
    v = np.array([[0.0041, -0.0017, 0.0, np.radians(3.3), 0.0, np.radians(47.0)],
                  [0.0090, 0.0030, 0.0, np.radians(-10.0), 0.0, np.radians(175.0)]])
    expected = 2.0 * v[:, 0] - 3.0 * v[:, 1] + 0.5 * v[:, 5] + 0.25 * v[:, 3]
    np.testing.assert_allclose(interpolate_field(grid, linear, v, wrap_rz=False), expected, atol=1e-12)
    # Wrap: rz + 180 deg with rx mirrored is the same plane, the same value; between 175 deg and
    # 180 deg the field continues into cell 0 mirrored.
    field_ = np.random.default_rng(0).random(grid.shape)
    turned = v.copy()
    turned[:, 5] += np.pi
    turned[:, 3] *= -1
    np.testing.assert_allclose(interpolate_field(grid, field_, turned, True), interpolate_field(grid, field_, v, True),
                               atol=1e-12)
    seam = np.array([[0.0, 0.0, 0.0, np.radians(5.0), 0.0, np.radians(177.5)]])
    ix, iy = 0, 1
    np.testing.assert_allclose(interpolate_field(grid, field_, seam, True),
                               0.5 * field_[ix, iy, -1, 3] + 0.5 * field_[ix, iy, 0, 1], atol=1e-12)
    # Outside the grid: NaN; a NaN corner is dropped and the others renormalised.
    outside = v[:1].copy()
    outside[0, 0] = 0.02
    assert np.isnan(interpolate_field(grid, field_, outside, True)[0])
    holes = np.ones(grid.shape)
    holes[0, 1, 0, 2] = np.nan
    on = np.array([[0.0015, 0.0, 0.0, 0.0, 0.0, np.radians(2.5)]])
    assert interpolate_field(grid, holes, on, True)[0] == pytest.approx(1.0)
    holes[:] = np.nan
    assert np.isnan(interpolate_field(grid, holes, on, True)[0])
