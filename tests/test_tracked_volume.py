"""Volume files (.mha/.nrrd in mm) read back identically and open in SimpleITK at the right place."""

from __future__ import annotations

import numpy as np
import pytest

from sonographer.errors import DataError
from sonographer.tracked.volume import Volume, compare_volumes, read_volume, write_volume


def sample_volume(seed: int = 3) -> Volume:
    rng = np.random.default_rng(seed)
    data = rng.integers(0, 256, size=(4, 5, 6), dtype=np.uint8)
    data[0, 0, :3] = 0
    return Volume(data=data, origin_m=np.array([-0.0745217, 0.165573, 0.029072]),
                  spacing_m=np.array([0.0005, 0.00025, 0.001]))


@pytest.mark.parametrize("suffix", [".mha", ".nrrd"])
@pytest.mark.parametrize("compress", [True, False])
def test_write_read_round_trip(tmp_path, suffix, compress):
    vol = sample_volume()
    back = read_volume(write_volume(vol, tmp_path / f"v{suffix}", compress=compress))
    np.testing.assert_array_equal(back.data, vol.data)
    np.testing.assert_allclose(back.origin_m, vol.origin_m, rtol=1e-15)
    np.testing.assert_allclose(back.spacing_m, vol.spacing_m, rtol=1e-15)
    np.testing.assert_array_equal(back.covered, vol.data > 0)


@pytest.mark.parametrize("suffix", [".mha", ".nrrd"])
def test_simpleitk_sees_mm_origin_and_spacing(tmp_path, suffix):
    sitk = pytest.importorskip("SimpleITK")
    vol = sample_volume()
    image = sitk.ReadImage(str(write_volume(vol, tmp_path / f"v{suffix}")))
    assert image.GetSize() == (6, 5, 4)
    np.testing.assert_allclose(image.GetOrigin(), vol.origin_m * 1000, rtol=1e-12)
    np.testing.assert_allclose(image.GetSpacing(), vol.spacing_m * 1000, rtol=1e-12)
    np.testing.assert_allclose(image.GetDirection(), np.eye(3).ravel())
    np.testing.assert_array_equal(sitk.GetArrayFromImage(image), vol.data)
    # Voxel (i, j, k) = (2, 3, 1) sits at origin + (i dx, j dy, k dz) in both conventions.
    np.testing.assert_allclose(image.TransformIndexToPhysicalPoint((2, 3, 1)),
                               vol.index_to_point([2, 3, 1]) * 1000, rtol=1e-12)


def test_compare_volumes_counts_differences():
    a = sample_volume()
    b = Volume(data=a.data.copy(), origin_m=a.origin_m, spacing_m=a.spacing_m)
    flat = b.data.reshape(-1)
    flat[:10] = np.clip(flat[:10].astype(int) + 1, 0, 255)   # within +-2 (some may clip at 255)
    flat[10:12] = (flat[10:12].astype(int) + 100) % 256      # far off
    result = compare_volumes(a, b)
    n = a.data.size
    changed = int(np.count_nonzero(a.data != b.data))
    assert result["identical_fraction"] == pytest.approx(1 - changed / n)
    assert result["within_tolerance_fraction"] == pytest.approx(1 - 2 / n)
    assert result["same_grid"] and result["max_abs_difference"] >= 56


def test_rotated_volume_is_refused(tmp_path):
    path = write_volume(sample_volume(), tmp_path / "v.mha", compress=False)
    text = path.read_bytes().replace(b"TransformMatrix = 1 0 0 0 1 0 0 0 1", b"TransformMatrix = 0 1 0 -1 0 0 0 0 1")
    path.write_bytes(text)
    with pytest.raises(DataError, match="rotated"):
        read_volume(path)


def test_volume_validation():
    with pytest.raises(DataError, match="3-D"):
        Volume(data=np.zeros((2, 2)), origin_m=np.zeros(3), spacing_m=np.ones(3))
    with pytest.raises(DataError, match="spacing"):
        Volume(data=np.zeros((2, 2, 2)), origin_m=np.zeros(3), spacing_m=np.array([1.0, 0.0, 1.0]))
    with pytest.raises(DataError, match="covered mask shape"):
        Volume(data=np.zeros((2, 2, 2)), origin_m=np.zeros(3), spacing_m=np.ones(3), covered=np.zeros((2, 2), bool))


def test_covered_mask_round_trip(tmp_path):
    from sonographer.tracked.volume import write_covered_mask

    vol = sample_volume()
    vol.covered = np.zeros(vol.data.shape, dtype=bool)
    vol.covered[1:3, 2:4, :] = True                      # covered voxels may hold 0 (an anechoic lumen)
    vol.data[1, 2, 0] = 0
    write_volume(vol, tmp_path / "v.nrrd")
    write_covered_mask(vol, tmp_path / "v_mask.nrrd")
    back = read_volume(tmp_path / "v.nrrd", mask_path=tmp_path / "v_mask.nrrd")
    np.testing.assert_array_equal(back.covered, vol.covered)
    other = Volume(data=np.zeros((2, 2, 2), np.uint8), origin_m=vol.origin_m, spacing_m=vol.spacing_m)
    write_volume(other, tmp_path / "small.mha")
    with pytest.raises(DataError, match="mask grid"):
        read_volume(tmp_path / "v.nrrd", mask_path=tmp_path / "small.mha")


def test_nrrd_with_per_axis_spacings_and_no_space_keeps_the_spacing(tmp_path):
    from sonographer.tracked import fileio
    from sonographer.tracked.volume import read_volume

    data = np.arange(24, dtype=np.uint8).reshape(2, 3, 4)  # [z, y, x]
    path = fileio.write_nrrd(tmp_path / "plain.nrrd", data, {"spacings": "0.5 0.25 2"})
    volume = read_volume(path)
    np.testing.assert_allclose(volume.spacing_m, [0.5e-3, 0.25e-3, 2e-3])
    np.testing.assert_array_equal(volume.data, data)
