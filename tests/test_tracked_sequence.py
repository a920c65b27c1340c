"""TrackedSequence and PLUS sequence files: round trips, the PLUS pose chain, skipped frames, orientation."""

from __future__ import annotations

import numpy as np
import pytest

from sonographer.geometry import ImageGeometry, probe_pose_from_vector
from sonographer.tracked import fileio
from sonographer.tracked.plus_config import read_plus_config
from sonographer.tracked.sequence import TrackedSequence, read_sequence, write_sequence

LN_MAXI = "PlusDeviceSet_VolumeReconstructionOnly_SpinePhantom_LN_MAXI.xml"
SWEEP = "SpinePhantomFreehand.igs.mha"


def simulated_sequence(n: int = 5, seed: int = 0) -> TrackedSequence:
    """A small simulated sweep: random frames, probe sliding along x, contact force, timestamps."""
    rng = np.random.default_rng(seed)
    geometry = ImageGeometry(width_m=0.0375, depth_m=0.05, rows=24, cols=32)
    X_RefI = np.stack([probe_pose_from_vector(0.002 * k - 0.004, 0.001, -0.003, 0.05, -0.02, 0.1 * k)
                       for k in range(n)])
    frames = rng.integers(0, 256, size=(n, geometry.rows, geometry.cols), dtype=np.uint8)
    return TrackedSequence.from_probe_poses(frames, X_RefI, geometry, timestamps_s=0.033 * np.arange(n) + 1.25,
                                            contact_force_N=rng.uniform(2, 6, n), metadata={"phantom": "vessel"})


def test_from_probe_poses_maps_pixels_to_geometry_pixel_centres():
    seq = simulated_sequence()
    geometry = ImageGeometry(width_m=0.0375, depth_m=0.05, rows=24, cols=32)
    centres = geometry.pixel_centers_in(seq.X_RefProbe)          # (N, rows, cols, 3)
    r, c = 7, 19
    p = seq.X_RefImage[:, :3, :] @ np.array([c, r, 0.0, 1.0])
    np.testing.assert_allclose(p, centres[:, r, c], atol=1e-15)
    np.testing.assert_allclose(seq.pixel_spacing_m, [geometry.dx, geometry.dz])


@pytest.mark.parametrize("suffix", [".igs.mha", ".igs.nrrd", ".seq.nrrd"])
def test_round_trip_is_identical(tmp_path, suffix):
    seq = simulated_sequence()
    path = write_sequence(seq, tmp_path / f"sweep{suffix}")
    back = read_sequence(path)
    np.testing.assert_array_equal(back.frames, seq.frames)
    np.testing.assert_array_equal(back.timestamps_s, seq.timestamps_s)
    np.testing.assert_array_equal(back.contact_force_N, seq.contact_force_N)
    np.testing.assert_array_equal(back.pixel_spacing_m, seq.pixel_spacing_m)
    # Poses go through mm in the file: equal to the last bit or one rounding of the unit conversion.
    np.testing.assert_allclose(back.X_RefImage, seq.X_RefImage, rtol=0, atol=1e-17)
    np.testing.assert_allclose(back.X_RefProbe, seq.X_RefProbe, rtol=0, atol=1e-17)
    assert back.metadata["phantom"] == "vessel"
    assert back.metadata["skipped_count"] == 0
    assert back.metadata["transform_chain"] == "ImageToReference"


def test_written_sequence_is_read_by_simpleitk_as_a_plus_sequence(tmp_path):
    sitk = pytest.importorskip("SimpleITK")
    seq = simulated_sequence(n=4)
    path = write_sequence(seq, tmp_path / "sweep.igs.mha")
    reader = sitk.ImageFileReader()
    reader.SetFileName(str(path))
    image = reader.Execute()
    assert image.GetSize() == (32, 24, 4)
    np.testing.assert_array_equal(sitk.GetArrayFromImage(image), seq.frames)
    assert reader.GetMetaData("UltrasoundImageOrientation") == "MFA"
    for k in range(4):
        matrix = np.array([float(v) for v in reader.GetMetaData(f"Seq_Frame{k:04d}_ImageToReferenceTransform").split()])
        np.testing.assert_allclose(matrix.reshape(4, 4)[:3], 1000.0 * seq.X_RefImage[k, :3], rtol=1e-15, atol=1e-15)
        assert reader.GetMetaData(f"Seq_Frame{k:04d}_ImageToReferenceTransformStatus") == "OK"
        assert float(reader.GetMetaData(f"Seq_Frame{k:04d}_Timestamp")) == seq.timestamps_s[k]
        assert float(reader.GetMetaData(f"Seq_Frame{k:04d}_ContactForce")) == seq.contact_force_N[k]


def test_plus_sweep_pose_chain_matches_independent_computation(plus_data_dir):
    sitk = pytest.importorskip("SimpleITK")
    seq = read_sequence(plus_data_dir / SWEEP, config=plus_data_dir / LN_MAXI)
    assert len(seq) == 21 and seq.image_shape == (616, 820)
    assert seq.metadata["transform_chain"] == "inv(ReferenceToTracker) * ProbeToTracker * ImageToProbe"
    reader = sitk.ImageFileReader()
    reader.SetFileName(str(plus_data_dir / SWEEP))
    reader.ReadImageInformation()
    image_to_probe = read_plus_config(plus_data_dir / LN_MAXI).transform("Image", "Probe")
    for k in (0, 10, 20):
        def field(name):
            return np.array([float(v) for v in reader.GetMetaData(f"Seq_Frame{k:04d}_{name}").split()]).reshape(4, 4)
        expected_mm = np.linalg.inv(field("ReferenceToTrackerTransform")) @ field("ProbeToTrackerTransform") @ image_to_probe
        np.testing.assert_allclose(seq.X_RefImage[k, :3] * 1000.0, expected_mm[:3], rtol=1e-12, atol=1e-9)
        assert seq.timestamps_s[k] == float(reader.GetMetaData(f"Seq_Frame{k:04d}_Timestamp"))
    # Column / row steps are the calibration's pixel spacing (0.085, 0.079 mm; the tracking rotations in the
    # file have 6 digits, so they are orthonormal to about 1e-6).
    np.testing.assert_allclose(seq.pixel_spacing_m * 1000, np.linalg.norm(image_to_probe[:3, :2], axis=0), rtol=1e-5)
    # The probe pose is rigid (PLUS's Probe marker frame in Reference, metres).
    R = seq.X_RefProbe[:, :3, :3]
    np.testing.assert_allclose(R @ np.transpose(R, (0, 2, 1)), np.broadcast_to(np.eye(3), R.shape), atol=1e-5)


def test_plus_sweep_round_trip_and_image_to_probe_given_directly(plus_data_dir, tmp_path):
    image_to_probe = read_plus_config(plus_data_dir / LN_MAXI).transform("Image", "Probe")
    seq = read_sequence(plus_data_dir / SWEEP, image_to_probe_mm=image_to_probe)
    via_config = read_sequence(plus_data_dir / SWEEP, config=plus_data_dir / LN_MAXI)
    np.testing.assert_array_equal(seq.X_RefImage, via_config.X_RefImage)
    back = read_sequence(write_sequence(seq, tmp_path / "copy.igs.mha"))
    np.testing.assert_array_equal(back.frames, seq.frames)
    np.testing.assert_array_equal(back.timestamps_s, seq.timestamps_s)
    np.testing.assert_allclose(back.X_RefImage, seq.X_RefImage, rtol=0, atol=1e-17)


def _plus_style_file(path, frames, statuses, image_to_reference_mm, orientation="MF", drop=None):
    fields = {"UltrasoundImageOrientation": orientation}
    for k in range(frames.shape[0]):
        fields[f"Seq_Frame{k:04d}_ImageToReferenceTransform"] = fileio.format_numbers(image_to_reference_mm[k])
        fields[f"Seq_Frame{k:04d}_ImageToReferenceTransformStatus"] = statuses[k]
        fields[f"Seq_Frame{k:04d}_Timestamp"] = str(0.1 * k)
        fields[f"Seq_Frame{k:04d}_ImageStatus"] = "OK"
    if drop:
        del fields[drop]
    fileio.write_metaimage(path, frames, spacing=(1, 1, 1), offset=(0, 0, 0), fields=fields)
    return path


def test_frames_with_invalid_transform_status_are_skipped_and_counted(tmp_path):
    frames = np.arange(4 * 3 * 5, dtype=np.uint8).reshape(4, 3, 5)
    M = np.stack([np.diag([0.1, 0.2, 1.0, 1.0]) + np.eye(4) * 0] * 4)
    M[:, :3, 3] = np.arange(4)[:, None] * np.array([0.0, 0.0, 1.0])
    path = _plus_style_file(tmp_path / "s.igs.mha", frames, ["OK", "INVALID", "OK", "INVALID"], M)
    seq = read_sequence(path)
    assert len(seq) == 2
    assert seq.metadata["skipped_frames"] == [1, 3] and seq.metadata["skipped_count"] == 2
    np.testing.assert_array_equal(seq.frames, frames[[0, 2]])
    np.testing.assert_allclose(seq.X_RefImage[1, 2, 3], 2.0 / 1000)
    np.testing.assert_allclose(seq.pixel_spacing_m, [0.1e-3, 0.2e-3])


def test_unmarked_far_orientation_is_flipped_to_mf(tmp_path):
    frames = np.arange(2 * 3 * 5, dtype=np.uint8).reshape(2, 3, 5)
    M = np.stack([np.eye(4)] * 2)
    seq = read_sequence(_plus_style_file(tmp_path / "uf.igs.mha", frames, ["OK", "OK"], M, orientation="UFA"))
    np.testing.assert_array_equal(seq.frames, frames[:, :, ::-1])
    seq = read_sequence(_plus_style_file(tmp_path / "mn.igs.mha", frames, ["OK", "OK"], M, orientation="MN"))
    np.testing.assert_array_equal(seq.frames, frames[:, ::-1, :])


def test_subset_keeps_everything_aligned():
    seq = simulated_sequence(n=6)
    part = seq.subset([1, 4])
    np.testing.assert_array_equal(part.frames, seq.frames[[1, 4]])
    np.testing.assert_array_equal(part.X_RefProbe, seq.X_RefProbe[[1, 4]])
    np.testing.assert_array_equal(part.contact_force_N, seq.contact_force_N[[1, 4]])


@pytest.mark.parametrize("suffix, sizes", [(".igs.nrrd", (32, 24, 3)), (".seq.nrrd", (32, 24, 1, 3))])
def test_nrrd_sequences_are_standard_nrrd(tmp_path, suffix, sizes):
    nrrd = pytest.importorskip("nrrd")
    seq = simulated_sequence(n=3)
    data, header = nrrd.read(str(write_sequence(seq, tmp_path / f"sweep{suffix}")))
    assert data.shape == sizes
    assert header["kinds"][-1] == "list"
    np.testing.assert_array_equal(np.moveaxis(data.reshape(32, 24, 3), [0, 1, 2], [2, 1, 0]), seq.frames)
    assert header["Seq_Frame0002_ImageToReferenceTransformStatus"] == "OK"


def test_metaimage_with_separate_data_file(tmp_path):
    frames = np.arange(2 * 3 * 4, dtype=np.uint8).reshape(2, 3, 4)
    (tmp_path / "s.raw").write_bytes(frames.tobytes())
    lines = ["ObjectType = Image", "NDims = 3", "DimSize = 4 3 2", "ElementType = MET_UCHAR",
             "UltrasoundImageOrientation = MF"]
    for k in range(2):
        lines += [f"Seq_Frame{k:04d}_ImageToReferenceTransform = {fileio.format_numbers(np.eye(4))}",
                  f"Seq_Frame{k:04d}_Timestamp = {k}"]
    lines.append("ElementDataFile = s.raw")
    (tmp_path / "s.igs.mhd").write_text("\n".join(lines) + "\n")
    seq = read_sequence(tmp_path / "s.igs.mhd")
    np.testing.assert_array_equal(seq.frames, frames)
    np.testing.assert_array_equal(seq.timestamps_s, [0.0, 1.0])
