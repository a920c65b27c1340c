"""Virtual slicing: trilinear exactness, batching, the shared pixel geometry, footprint-in-mask, errors."""

import numpy as np
import pytest

from sonographer.errors import DataError, SonographerError
from sonographer.geometry import ImageGeometry, PROBE_WIDTH_M, probe_pose_from_vector
from sonographer.imaging.slicing import probe_line_inside_mask, slice_volume
from sonographer.tracked.volume import ProjectionMask, Volume

COEF = np.array([3.0, -2.0, 5.0])  # grey levels per mm along x, y, z


@pytest.fixture(scope="module")
def linear_volume():
    """A volume holding an affine function of position: trilinear interpolation reproduces it exactly."""
    nz, ny, nx = 90, 100, 130
    spacing = np.array([0.5e-3, 0.45e-3, 0.6e-3])
    origin = np.array([-0.036, -0.022, -0.052])
    k, j, i = np.meshgrid(np.arange(nz), np.arange(ny), np.arange(nx), indexing="ij")
    p = origin + np.stack([i, j, k], -1) * spacing
    data = (p @ COEF * 1000 + 100).astype(np.float32)
    return Volume(data, origin, spacing, covered=np.ones(data.shape, bool))


def truth(geometry, X):
    return geometry.pixel_centers_in(X) @ COEF * 1000 + 100


@pytest.mark.parametrize("tilt", [0.0, 0.12])
def test_trilinear_reproduces_an_affine_field(linear_volume, tilt):
    g = ImageGeometry(depth_m=0.04, rows=64, cols=48)
    X = np.stack([probe_pose_from_vector(0.001 * n, 0.002, 0.0, tilt, tilt / 2, 0.3 * n) for n in range(5)])
    out = slice_volume(linear_volume, X, g, fill_value=np.nan)
    assert out.shape == (5, 64, 48) and out.dtype == np.float32
    ok = ~np.isnan(out)
    assert ok.mean() > 0.95
    assert np.abs(out[ok] - truth(g, X)[ok]).max() < 1e-3


def test_batch_equals_single_and_outside_reads_fill(linear_volume):
    g = ImageGeometry(depth_m=0.05, rows=40, cols=40)
    X = np.stack([probe_pose_from_vector(0.0, 0.0, 0.0, 0.0, 0.0, a) for a in (0.0, 1.0)])
    batch = slice_volume(linear_volume, X, g, fill_value=-7.0)
    single = slice_volume(linear_volume, X[1], g, fill_value=-7.0)
    assert single.shape == (40, 40) and np.array_equal(batch[1], single)
    # The volume ends 52 mm down minus half a voxel: the deepest rows of a 50 mm image at z = +5 mm
    # are inside, a probe 10 mm above them reads fill below the volume's bottom.
    far = slice_volume(linear_volume, probe_pose_from_vector(0.0, 0.0, 0.0, 0.0, 0.0, 0.0) @ np.diag([1, 1, 1, 1.0]),
                       ImageGeometry(depth_m=0.07, rows=70, cols=10), fill_value=-7.0)
    assert np.all(far[-5:] == -7.0) and np.all(far[:50] != -7.0)


def test_voxel_centres_read_voxel_values_and_uint8_output():
    data = np.random.default_rng(0).integers(0, 256, (20, 30, 40), dtype=np.uint8)
    vol = Volume(data, origin_m=np.zeros(3), spacing_m=np.full(3, 1e-3))
    # 1 mm pixels whose centres fall on voxel centres: face half a voxel off the grid in x and z.
    g = ImageGeometry(width_m=0.010, depth_m=0.010, rows=10, cols=10)
    X = probe_pose_from_vector(0.0105, 0.007, 0.0195)
    out = slice_volume(vol, X, g, dtype=np.uint8)
    assert out.dtype == np.uint8
    p = g.pixel_centers_in(X)
    idx = np.rint(p / 1e-3).astype(int)
    assert np.allclose(p / 1e-3, idx, atol=1e-9)
    assert np.array_equal(out, data[idx[..., 2], idx[..., 1], idx[..., 0]])


def test_inconsistent_volume_spacing_and_bad_poses_raise(linear_volume):
    g = ImageGeometry(rows=8, cols=8)
    with pytest.raises(DataError, match="spacing"):
        Volume(np.zeros((4, 4, 4)), np.zeros(3), np.array([1e-3, -1e-3, 1e-3]))
    mm_by_mistake = Volume(np.zeros((4, 4, 4)), np.zeros(3), np.array([0.5, 0.5, 0.5]))
    with pytest.raises(DataError, match="inconsistent"):
        slice_volume(mm_by_mistake, np.eye(4), g)
    broken = Volume(np.zeros((4, 4, 4)), np.zeros(3), np.full(3, 1e-3))
    broken.spacing_m = np.array([1e-3, 1e-3])
    with pytest.raises(DataError, match="3 positive"):
        slice_volume(broken, np.eye(4), g)
    with pytest.raises(SonographerError, match="4 x 4"):
        slice_volume(linear_volume, np.eye(3), g)


def test_probe_line_inside_mask():
    mask = np.zeros((50, 80), bool)
    mask[10:40, 10:70] = True  # x from 10 to 69 mm, y from 10 to 39 mm (1 mm cells, origin 0)
    M = ProjectionMask(mask, origin_m=np.zeros(2), spacing_m=np.full(2, 1e-3))
    inside = probe_pose_from_vector(0.040, 0.025, 0.0)                      # 37.5 mm along x: fits
    across = probe_pose_from_vector(0.040, 0.025, 0.0, 0.0, 0.0, np.pi / 2)  # along y: 30 mm cells, no
    edge = probe_pose_from_vector(0.055, 0.025, 0.0)                        # runs past x = 69.5 mm
    assert probe_line_inside_mask(M, inside) is True
    assert probe_line_inside_mask(M, np.stack([inside, across, edge])).tolist() == [True, False, False]
    short = probe_line_inside_mask(M, across, width_m=0.020)
    assert short is True and PROBE_WIDTH_M > 0.020


def test_slice_volume_keeps_its_column_copy_and_sees_edits():
    data = np.random.default_rng(2).integers(0, 256, (40, 50, 60), dtype=np.uint8)
    vol = Volume(data, origin_m=np.array([-0.03, -0.025, -0.04]), spacing_m=np.full(3, 1e-3))
    g = ImageGeometry(width_m=0.03, depth_m=0.035, rows=35, cols=30)
    X = probe_pose_from_vector(0.0, 0.0, 0.0, 0.0, 0.0, 0.5)
    first = slice_volume(vol, X, g)
    slicer = vol._sonographer_slicer[1]
    assert np.array_equal(slice_volume(vol, X, g), first) and vol._sonographer_slicer[1] is slicer
    vol.data[:, :, :] = 7
    assert np.allclose(slice_volume(vol, X, g)[1:], 7.0, atol=1e-4) and vol._sonographer_slicer[1] is not slicer
