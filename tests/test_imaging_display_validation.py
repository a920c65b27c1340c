"""Display-size statistics of the scanner formation and of real PLUS frames (no pymust run here)."""

import numpy as np
import pytest

from sonographer.errors import DataError
from sonographer.imaging import display_validation as dv


def test_ours_at_display_size_on_the_vessel_geometry():
    config = dv.DisplayValidationConfig()
    _, _, x, z = dv.display_window(config)
    one, stack = dv.run_ours_display(config, seeds=2)
    assert one.shape == (z.size, x.size) and stack.shape[0] == 2
    m = dv.measure_display(one, x, z)
    # Anechoic lumen seen through side lobes and the area average: well below tissue, not at the noise floor.
    assert -25.0 < m["lumen_contrast_db"] < -8.0
    # 2 (alpha_gel - alpha_fluid) f chord = 4.5 dB at the centre line, less off axis.
    assert 2.5 < m["posterior_enhancement_db"] < 6.0
    assert 2.0 < m["speckle_snr"] < 5.0


def test_real_frames_statistics(plus_data_dir):
    stats, env = dv.real_frames_statistics(plus_data_dir / "SpinePhantomFreehand.igs.mha")
    assert env.ndim == 2 and min(env.shape) >= 12
    assert 1.0 < stats["native_speckle_snr"] < 3.0 and stats["speckle_snr"] > stats["native_speckle_snr"]
    assert 0.1 < stats["speckle_fwhm_axial_mm"] < 2.0


def test_unreadable_real_frames_are_a_data_error(tmp_path):
    bad = tmp_path / "x.mha"
    bad.write_text("not an image")
    with pytest.raises(DataError):
        dv.real_frames_statistics(bad)


def test_compare_display_flags_out_of_tolerance():
    a = {"speckle_snr": 2.0, "speckle_fwhm_axial_mm": 0.4, "speckle_fwhm_lateral_mm": 0.8,
         "lumen_contrast_db": -15.0, "posterior_enhancement_db": 4.0}
    b = dict(a, speckle_snr=2.5, posterior_enhancement_db=1.0)
    c = dv.compare_display(a, b)
    assert not c["speckle_snr"]["within_tolerance"] and c["speckle_fwhm_axial_mm"]["within_tolerance"]
    assert c["posterior_enhancement_db"]["difference_db"] == pytest.approx(3.0)
    assert not c["posterior_enhancement_db"]["within_tolerance"]
    assert np.isclose(c["speckle_snr"]["relative_difference"], -0.2)
