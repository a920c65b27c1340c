"""Against the PLUS toolkit's own reconstructions of the real spine-phantom sweep (../shared/data/plus).

The targets: PLUS's grid (same size, origin within 0.01 mm), LN_MAXI >= 99.0 % identical voxels and
>= 99.5 % within +-2 grey levels, NN_MEAN >= 97 % within +-2, and a compounding time that shows the
work is vectorized.  The reconstructor replays PLUS's fixed-point arithmetic, so both configs currently
agree on every voxel; the thresholds leave room for other arithmetic.
"""

from __future__ import annotations

import functools
import json
import time
from pathlib import Path

import numpy as np

from sonographer.cli import main
from sonographer.tracked.compounding import compound
from sonographer.tracked.plus_config import config_from_plus
from sonographer.tracked.sequence import read_sequence
from sonographer.tracked.volume import compare_volumes, read_volume

SWEEP = "SpinePhantomFreehand.igs.mha"
CASES = {
    "LN_MAXI": ("PlusDeviceSet_VolumeReconstructionOnly_SpinePhantom_LN_MAXI.xml",
                "vtkVolumeReconstructorTestLNMAXIvolumeRef.mha"),
    "NN_MEAN": ("PlusDeviceSet_VolumeReconstructionOnly_SpinePhantom_NN_MEAN.xml",
                "vtkVolumeReconstructorTestNNMEANvolumeRef.mha"),
}


@functools.lru_cache(maxsize=None)
def _reconstruct(folder: str, case: str):
    """(our volume, PLUS's volume, seconds to compound); computed once per test run."""
    config_name, reference_name = CASES[case]
    folder = Path(folder)
    seq = read_sequence(folder / SWEEP, config=folder / config_name)
    start = time.perf_counter()
    volume = compound(seq, config_from_plus(folder / config_name))
    return volume, read_volume(folder / reference_name), time.perf_counter() - start


def _check_grid(ours, plus):
    assert ours.shape_xyz == plus.shape_xyz == (147, 106, 105)
    np.testing.assert_allclose(ours.spacing_m, plus.spacing_m)
    # PLUS writes the origin with 6 significant digits; ours must agree within 0.01 mm.
    assert np.max(np.abs(ours.origin_m - plus.origin_m)) < 0.01e-3


def test_ln_maxi_matches_plus(plus_data_dir):
    ours, plus, _ = _reconstruct(str(plus_data_dir), "LN_MAXI")
    _check_grid(ours, plus)
    result = compare_volumes(ours, plus)
    assert result["identical_fraction"] >= 0.990
    assert result["within_tolerance_fraction"] >= 0.995
    # The volume is not trivially empty: PLUS fills about 16 % of the grid with echoes.
    assert 0.10 < np.mean(plus.data > 0) < 0.25
    assert result["nonempty_identical_fraction"] >= 0.94


def test_nn_mean_with_stick_hole_filling_matches_plus(plus_data_dir):
    ours, plus, _ = _reconstruct(str(plus_data_dir), "NN_MEAN")
    _check_grid(ours, plus)
    result = compare_volumes(ours, plus)
    assert result["within_tolerance_fraction"] >= 0.97
    assert ours.metadata["holes_filled"] > 0      # the STICK element did fill gaps between frames


def test_compounding_is_vectorized(plus_data_dir):
    # The target is <= 2 s on a quiet machine (`sonographer bench compound`) (see docs/tracked.md for measured values); a
    # per-pixel Python loop over 21 x 820 x 616 pixels would take minutes, so a loose bound here
    # catches that without failing on a loaded 2-core CI machine.
    _, _, seconds = _reconstruct(str(plus_data_dir), "LN_MAXI")
    assert seconds < 15.0


def test_linear_mean_and_latest_stay_close_to_plus_maximum_volume(plus_data_dir):
    # Sanity of the other modes on real data: same grid and coverage, values in the same range.
    folder = plus_data_dir
    config_name = CASES["LN_MAXI"][0]
    seq = read_sequence(folder / SWEEP, config=folder / config_name).subset(slice(0, 21, 4))
    maximum = compound(seq, config_from_plus(folder / config_name))
    latest = compound(seq, config_from_plus(folder / config_name, compounding="latest"))
    assert maximum.shape_xyz == latest.shape_xyz
    np.testing.assert_array_equal(maximum.covered, latest.covered)
    assert (latest.data <= maximum.data).all()


def test_cli_compound_and_compare_volumes(plus_data_dir, tmp_path, capsys):
    config_name, reference_name = CASES["LN_MAXI"]
    out = tmp_path / "spine.nrrd"
    report = tmp_path / "compound.json"
    code = main(["compound", "--sweep", str(plus_data_dir / SWEEP), "--config", str(plus_data_dir / config_name),
                 "--out", str(out), "--report", str(report), "--no-progress"])
    assert code == 0
    data = json.loads(report.read_text())
    assert data["grid_size"] == [147, 106, 105] and data["frames_compounded"] == 21
    assert data["settings"]["interpolation"] == "linear" and data["settings"]["compounding"] == "maximum"
    capsys.readouterr()
    compare_report = tmp_path / "compare.json"
    code = main(["compare-volumes", str(out), str(plus_data_dir / reference_name), "--report", str(compare_report)])
    printed = capsys.readouterr().out
    assert code == 0 and "identical voxels" in printed and "within +-2" in printed
    result = json.loads(compare_report.read_text())
    assert result["identical_fraction"] >= 0.99 and result["same_grid"]
    # A coarser grid cannot be compared voxel by voxel: exit code 1, reported as such.
    coarse = tmp_path / "coarse.mha"
    assert main(["compound", "--sweep", str(plus_data_dir / SWEEP), "--config", str(plus_data_dir / config_name),
                 "--spacing", "2", "--interpolation", "nearest", "--out", str(coarse), "--no-progress"]) == 0
    assert read_volume(coarse).shape_xyz == (38, 27, 27)
    assert main(["compare-volumes", str(coarse), str(plus_data_dir / reference_name)]) == 1
