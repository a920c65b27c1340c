"""Bad input gives one clear error naming the file and frame, and nothing is overwritten."""

from __future__ import annotations

import numpy as np
import pytest

from sonographer.cli import main
from sonographer.errors import ConfigError, DataError
from sonographer.tracked import fileio
from sonographer.tracked.compounding import CompoundingConfig, compound
from sonographer.tracked.plus_config import read_plus_config
from sonographer.tracked.sequence import TrackedSequence, read_sequence, write_sequence
from test_tracked_sequence import simulated_sequence


@pytest.fixture
def sweep_file(tmp_path):
    return write_sequence(simulated_sequence(n=4), tmp_path / "sweep.igs.mha")


def test_truncated_compressed_file(tmp_path, sweep_file):
    data = sweep_file.read_bytes()
    cut = tmp_path / "cut.igs.mha"
    cut.write_bytes(data[: len(data) - 500])
    with pytest.raises(DataError, match=r"cut\.igs\.mha.*truncated"):
        read_sequence(cut)


def test_truncated_raw_file(tmp_path):
    path = write_sequence(simulated_sequence(n=3), tmp_path / "raw.igs.mha", compress=False)
    data = path.read_bytes()
    path.write_bytes(data[:-100])
    with pytest.raises(DataError, match=r"raw\.igs\.mha: pixel data is truncated"):
        read_sequence(path)


def test_corrupt_compressed_data(tmp_path, sweep_file):
    data = bytearray(sweep_file.read_bytes())
    start = data.find(b"ElementDataFile = LOCAL\n") + len(b"ElementDataFile = LOCAL\n")
    data[start + 10:start + 60] = b"\xff" * 50
    bad = tmp_path / "bad.igs.mha"
    bad.write_bytes(bytes(data))
    with pytest.raises(DataError, match=r"bad\.igs\.mha: compressed data is corrupt"):
        read_sequence(bad)


def test_not_a_sequence_file(tmp_path):
    junk = tmp_path / "junk.igs.mha"
    junk.write_bytes(b"\x00\x01garbage without a header")
    with pytest.raises(DataError, match="junk.igs.mha"):
        read_sequence(junk)
    with pytest.raises(DataError, match="file not found"):
        read_sequence(tmp_path / "missing.igs.mha")


def test_missing_transform_field_names_the_frame(tmp_path):
    frames = np.zeros((3, 2, 2), dtype=np.uint8)
    fields = {}
    for k in range(3):
        if k != 2:
            fields[f"Seq_Frame{k:04d}_ImageToReferenceTransform"] = fileio.format_numbers(np.eye(4))
        fields[f"Seq_Frame{k:04d}_Timestamp"] = str(k)
    path = fileio.write_metaimage(tmp_path / "gap.igs.mha", frames, (1, 1, 1), (0, 0, 0), fields=fields)
    with pytest.raises(DataError, match=r"gap\.igs\.mha: frame 2 has no ImageToReferenceTransform field"):
        read_sequence(path)


def test_missing_calibration_says_how_to_fix(plus_data_dir):
    with pytest.raises(DataError, match=r"cannot build ImageToReference.*--config"):
        read_sequence(plus_data_dir / "SpinePhantomFreehand.igs.mha")


def test_nan_transform_in_file_names_the_frame(tmp_path):
    frames = np.zeros((3, 2, 2), dtype=np.uint8)
    fields = {}
    for k in range(3):
        M = np.eye(4)
        if k == 1:
            M[0, 3] = np.nan
        fields[f"Seq_Frame{k:04d}_ImageToReferenceTransform"] = " ".join(str(v) for v in M.ravel())
        fields[f"Seq_Frame{k:04d}_Timestamp"] = str(k)
    path = fileio.write_metaimage(tmp_path / "nan.igs.mha", frames, (1, 1, 1), (0, 0, 0), fields=fields)
    with pytest.raises(DataError, match=r"nan\.igs\.mha: frame 1: ImageToReferenceTransform holds NaN"):
        read_sequence(path)


def test_nan_pose_in_memory_names_the_frame():
    seq = simulated_sequence(n=4)
    poses = seq.X_RefImage.copy()
    poses[3, 1, 1] = np.nan
    with pytest.raises(DataError, match="frame 3: X_RefImage holds NaN"):
        TrackedSequence(seq.frames, poses, seq.timestamps_s, seq.pixel_spacing_m)


def test_frames_of_different_sizes_name_the_frame():
    frames = [np.zeros((4, 5), np.uint8), np.zeros((4, 5), np.uint8), np.zeros((4, 6), np.uint8)]
    with pytest.raises(DataError, match=r"frame 2: size \(4, 6\) differs from frame 0's \(4, 5\)"):
        TrackedSequence.from_frames(frames, np.stack([np.eye(4)] * 3), [0, 1, 2], (1e-4, 1e-4))


def test_empty_sweep_is_refused():
    empty = TrackedSequence.from_frames([], np.zeros((0, 4, 4)), [], (1e-4, 1e-4))
    assert len(empty) == 0
    with pytest.raises(DataError, match="empty sweep"):
        compound(empty, CompoundingConfig())


def test_failed_write_leaves_existing_file_untouched(tmp_path):
    target = tmp_path / "keep.igs.mha"
    target.write_bytes(b"precious")
    empty = TrackedSequence.from_frames([], np.zeros((0, 4, 4)), [], (1e-4, 1e-4))
    with pytest.raises(DataError, match="empty sequence"):
        write_sequence(empty, target)
    assert target.read_bytes() == b"precious"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["keep.igs.mha"]   # no temporary file left


def test_output_may_not_be_an_input(tmp_path, sweep_file, capsys):
    before = sweep_file.read_bytes()
    code = main(["compound", "--sweep", str(sweep_file), "--out", str(sweep_file)])
    assert code == 2
    assert "is also an input" in capsys.readouterr().err
    assert sweep_file.read_bytes() == before


def test_bad_config_files(tmp_path):
    bad_xml = tmp_path / "bad.xml"
    bad_xml.write_text("<PlusConfiguration><VolumeReconstruction OutputSpacing='0.5 0.5'/></PlusConfiguration>")
    with pytest.raises(ConfigError, match=r"bad\.xml: VolumeReconstruction attribute OutputSpacing"):
        read_plus_config(bad_xml)
    broken = tmp_path / "broken.xml"
    broken.write_text("<PlusConfiguration><Transform From='Image'")
    with pytest.raises(ConfigError, match=r"broken\.xml: not valid XML"):
        read_plus_config(broken)
    holes = tmp_path / "holes.xml"
    holes.write_text("<PlusConfiguration><VolumeReconstruction OutputSpacing='1 1 1' FillHoles='ON'>"
                     "<HoleFilling><HoleFillingElement Type='STICK' StickLengthLimit='9'/></HoleFilling>"
                     "</VolumeReconstruction></PlusConfiguration>")
    with pytest.raises(ConfigError, match=r"HoleFillingElement\[0\] \(STICK\) needs a NumberOfSticksToUse"):
        read_plus_config(holes)


def test_cli_reports_bad_input_in_one_line(tmp_path, capsys):
    junk = tmp_path / "junk.igs.mha"
    junk.write_bytes(b"nothing")
    code = main(["compound", "--sweep", str(junk), "--out", str(tmp_path / "v.mha")])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "junk.igs.mha" in err
    assert not (tmp_path / "v.mha").exists()


@pytest.mark.parametrize("clip, needle", [(["0", "0", "-5", "-5"], "--clip"),
                                          (["10000", "10000", "5", "5"], "does not overlap")])
def test_bad_clip_rectangle_is_a_one_line_error(tmp_path, capsys, sweep_file, clip, needle):
    code = main(["compound", "--sweep", str(sweep_file), "--out", str(tmp_path / "v.mha"), "--clip", *clip])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and needle in err
    assert not (tmp_path / "v.mha").exists()


def test_negative_compare_tolerance_is_a_one_line_error(tmp_path, capsys, sweep_file):
    code = main(["compare-volumes", str(sweep_file), str(sweep_file), "--tolerance", "-1"])
    err = capsys.readouterr().err
    assert code == 2 and "--tolerance" in err and err.count("\n") == 1


def test_non_integer_ndims_is_a_data_error(tmp_path):
    bad = tmp_path / "nd.mha"
    bad.write_bytes(b"ObjectType = Image\nNDims = x\nDimSize = 2 2 1\nElementType = MET_UCHAR\n"
                    b"ElementDataFile = LOCAL\n\0\0\0\0")
    with pytest.raises(DataError, match=r"nd\.mha: NDims 'x'"):
        fileio.read_metaimage(bad)
