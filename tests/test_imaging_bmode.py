"""B-mode model: determinism, anatomy at the right depth, gain, coherence, contact, compression, errors."""

from dataclasses import replace

import numpy as np
import pytest

from sonographer.errors import SonographerError
from sonographer.geometry import probe_pose_from_vector
from sonographer.imaging.bmode import BModeSimulator
from sonographer.imaging.phantoms import Tissue, get_phantom
from sonographer.imaging.presets import get_preset, list_presets
from sonographer.imaging.speckle import RAYLEIGH_SNR, speckle_at_focus

VESSEL_Y = -0.012  # vessel 1 of vessel_seen, 36 mm deep, 6 mm across


@pytest.fixture(scope="module")
def vessel_sim():
    return BModeSimulator("vessel_seen", "vascular")


def cross_view(z=0.0):
    """Probe across vessel 1 (long axis along y_Ph), centred over it: the lumen is at the centre column."""
    return probe_pose_from_vector(0.0, VESSEL_Y, z, 0.0, 0.0, np.pi / 2)


def lumen_rows(env2, sim, half_cols=6):
    """First and last dark row of the central columns (intensity below 1 % of the tissue median)."""
    c = sim.geometry.cols // 2
    profile = env2[:, c - half_cols:c + half_cols].mean(axis=1)
    dark = np.flatnonzero(profile < 0.01 * np.median(env2))
    return dark[0], dark[-1]


def test_presets_match_the_paper_and_the_pulse_formula():
    assert list_presets() == ["vascular", "exvivo"]
    v, e = get_preset("vascular"), get_preset("exvivo")
    assert (v.depth_m, v.center_frequency_hz, v.focus_m, v.gain_db, v.dynamic_range_db) == (0.05, 7.6e6, 0.031, 66, 88)
    assert (e.depth_m, e.center_frequency_hz, e.focus_m) == (0.055, 5.7e6, 0.05)
    assert v.axial_fwhm_m() == pytest.approx(0.116e-3, abs=1e-6)
    assert e.axial_fwhm_m() == pytest.approx(0.155e-3, abs=1e-6)
    assert v.lateral_fwhm_m() == pytest.approx(0.886 * 1540 / 7.6e6 * v.f_number)
    assert get_preset("vascular", gain_db=48).gain_db == 48
    with pytest.raises(SonographerError, match="unknown preset 'cardiac'.*vascular"):
        get_preset("cardiac")


def test_same_pose_same_image_and_seed_controls_speckle(vessel_sim):
    X = probe_pose_from_vector(0.01, 0.0, -0.0005, 0.05, 0.01, 0.3)
    a = vessel_sim.image(X, 5.0)
    assert a.dtype == np.uint8 and a.shape == (256, 256)
    assert np.array_equal(a, vessel_sim.image(X, 5.0))
    assert np.array_equal(a, BModeSimulator("vessel_seen", "vascular", seed=0).image(X, 5.0))
    # Another seed: other speckle (envelopes of the same tissue uncorrelated row by row).
    e0 = vessel_sim.envelope2(X, 5.0)
    e1 = BModeSimulator("vessel_seen", "vascular", seed=1).envelope2(X, 5.0)
    assert abs(np.mean([np.corrcoef(e0[r], e1[r])[0, 1] for r in range(20, 120)])) < 0.05


def test_lumen_is_anechoic_at_36_mm_with_posterior_enhancement(vessel_sim):
    g = vessel_sim.geometry
    env2 = vessel_sim.envelope2(cross_view(), 5.0)
    image = vessel_sim.compress_intensity(env2)
    top, bottom = lumen_rows(env2, vessel_sim)
    centre_mm = (top + bottom + 1) / 2 * g.dz * 1e3
    assert centre_mm == pytest.approx(36.0, abs=0.5)
    assert (bottom - top + 1) * g.dz * 1e3 == pytest.approx(6.0, abs=0.8)
    x = (np.arange(g.cols) + 0.5) * g.dx - g.width_m / 2
    z = (np.arange(g.rows) + 0.5) * g.dz
    inside = (np.hypot(x[None, :], z[:, None] - 0.036) < 0.7 * 0.003)
    assert image[inside].mean() < 3.0
    # Beneath the lumen the tissue is brighter by the attenuation it did not suffer:
    # 2 (alpha_gel - alpha_lumen) f chord, averaged over the central columns, in dB.
    ph = vessel_sim.phantom
    d_alpha = ph.tissues[1].attenuation_db_cm_mhz - ph.tissues[2].attenuation_db_cm_mhz
    cols = np.abs(x) < 0.0015
    chord_cm = 2 * np.sqrt(0.003 ** 2 - x[cols] ** 2) * 100
    expected_db = 10 * np.log10(np.mean(10 ** (2 * d_alpha * 7.6 * chord_cm / 10)))
    rows = (z > 0.041) & (z < 0.049)
    beside = (np.abs(x) > 0.006) & (np.abs(x) < 0.014)
    measured_db = 10 * np.log10(env2[np.ix_(rows, cols)].mean() / env2[np.ix_(rows, beside)].mean())
    assert expected_db == pytest.approx(4.5, abs=0.3)
    assert measured_db == pytest.approx(expected_db, abs=1.0)


def test_gain_66_to_48_darkens_by_the_log_compression_slope(vessel_sim):
    env2 = vessel_sim.envelope2(cross_view(), 5.0)
    hi = vessel_sim.compress_intensity(env2).astype(float)
    lo = vessel_sim.compress_intensity(env2, gain_db=48).astype(float)
    other = BModeSimulator("vessel_seen", "vascular", gain_db=48).image(cross_view(), 5.0)
    assert np.array_equal(lo, other)
    unclipped = (hi < 255) & (lo > 0)
    assert unclipped.mean() > 0.5
    assert (hi - lo)[unclipped].mean() == pytest.approx(255 * 18 / 88, abs=0.6)
    assert lo.mean() < hi.mean() - 40


def test_elevation_step_of_0_2_mm_stays_correlated_and_5_mm_decorrelates():
    sim = BModeSimulator("calibration_speckle", "vascular")
    base = probe_pose_from_vector(0.0, 0.0, 0.0, 0.0, 0.0, 0.7)
    i0 = sim.envelope2(base)
    rows = slice(20, 240)

    def corr(shift):
        X = base.copy()
        X[:3, 3] += shift * base[:3, 1]
        i1 = sim.envelope2(X)
        return np.mean([np.corrcoef(i0[r], i1[r])[0, 1] for r in range(rows.start, rows.stop)])

    predicted = np.mean(np.abs(sim.elevation_correlation(0.2e-3)[rows]) ** 2)
    near, far = corr(0.2e-3), corr(5e-3)
    assert near > 0.75 and near == pytest.approx(predicted, abs=0.08)
    assert abs(far) < 0.05
    assert np.mean(np.abs(sim.elevation_correlation(5e-3)) ** 2) < 1e-3


def test_in_plane_translation_shows_the_same_speckle_shifted():
    sim = BModeSimulator("calibration_speckle", "vascular")
    base = probe_pose_from_vector(0.0, 0.0, 0.0, 0.0, 0.0, 0.3)
    X = base.copy()
    X[:3, 3] += 4 * sim.geometry.dx * base[:3, 0]
    a, b = sim.envelope2(base), sim.envelope2(X)
    assert np.corrcoef(a[20:240, 4:].ravel(), b[20:240, :-4].ravel())[0, 1] > 0.9


def test_no_signal_without_acoustic_contact(vessel_sim):
    blank_level = vessel_sim.compress_intensity(vessel_sim._noise2).mean()
    lifted = vessel_sim.image(probe_pose_from_vector(0.0, 0.0, 0.005), 5.0)  # above the 3 mm gel bridge
    no_force = vessel_sim.image(probe_pose_from_vector(0.0, 0.0, 0.0), 0.0)
    assert lifted.mean() == pytest.approx(blank_level) and no_force.mean() == pytest.approx(blank_level)
    assert blank_level < 1.0
    # Tilted about the short axis by 20 deg: the end lifted more than the 3 mm gel bridge is dark.
    assert vessel_sim.config.contact_tolerance_m == pytest.approx(3e-3)
    X = probe_pose_from_vector(0.0, 0.03, 0.0, 0.0, np.deg2rad(20.0), 0.0)
    image = vessel_sim.image(X, 5.0)
    g = vessel_sim.geometry
    x = (np.arange(g.cols) + 0.5) * g.dx - g.width_m / 2
    height = X[2, 3] + x * X[2, 0]
    touching = height <= 3e-3
    assert 0.2 < touching.mean() < 0.8
    assert image[:, touching].mean() > 60 and image[:, ~touching].mean() < 1.0


def test_light_contact_couples_less(vessel_sim):
    X = cross_view()
    full = vessel_sim.envelope2(X, 5.0)
    light = vessel_sim.envelope2(X, 0.05)
    tissue = full > 100 * vessel_sim._noise2
    ratio_db = 10 * np.log10(np.median(light[tissue] / full[tissue]))
    assert ratio_db == pytest.approx(20 * np.log10(0.05 / 0.5), abs=0.2)


def test_pressing_compresses_the_tissue_above_the_vessel(vessel_sim):
    delta, L = 0.003, vessel_sim.config.compression_length_m
    env2 = vessel_sim.envelope2(cross_view(z=-delta), 5.0)
    top, bottom = lumen_rows(env2, vessel_sim)
    g = vessel_sim.geometry
    centre = (top + bottom + 1) / 2 * g.dz
    expected = 0.036 - delta * (1 - np.exp(-0.036 / L))
    assert centre == pytest.approx(expected, abs=0.5e-3)
    assert centre < 0.036 - 0.002


def test_strong_reflector_casts_a_shadow_of_the_predicted_depth():
    ph = get_phantom("vessel_seen")
    bone = Tissue("lumen", 10.0, 7.8, 2.0)
    sim = BModeSimulator(replace(ph, name="vessel_bone", tissues=(ph.tissues[0], ph.tissues[1], bone)), "vascular")
    env2 = sim.envelope2(cross_view(), 5.0)
    g = sim.geometry
    x = (np.arange(g.cols) + 0.5) * g.dx - g.width_m / 2
    z = (np.arange(g.rows) + 0.5) * g.dz
    cols = np.abs(x) < 0.0015
    R = ((7.8 - 1.6) / (7.8 + 1.6)) ** 2
    chord_cm = 2 * np.sqrt(0.003 ** 2 - x[cols] ** 2) * 100
    loss_db = 2 * (2.0 - 0.5) * 7.6 * chord_cm - 2 * 20 * np.log10(1 - R)
    expected_db = -10 * np.log10(np.mean(10 ** (-loss_db / 10)))
    rows = (z > 0.041) & (z < 0.049)
    beside = (np.abs(x) > 0.006) & (np.abs(x) < 0.014)
    shadow_db = 10 * np.log10(env2[np.ix_(rows, beside)].mean() / env2[np.ix_(rows, cols)].mean())
    assert shadow_db == pytest.approx(expected_db, abs=1.5)
    # The top of the reflector gives a bright specular echo.
    top_row = int(round(0.033 / g.dz))
    assert env2[top_row - 2:top_row + 2, cols].max(axis=0).mean() > 30 * np.median(env2)


@pytest.mark.parametrize("preset,tilt_deg", [("vascular", 0.0), ("exvivo", 0.0), ("vascular", 17.0)])
def test_speckle_snr_and_size_match_the_pulse_and_beam(preset, tilt_deg):
    s = speckle_at_focus(preset, tilt_deg=tilt_deg)
    assert s["speckle_snr"] == pytest.approx(RAYLEIGH_SNR, abs=0.1)
    assert abs(s["axial_relative_error"]) < 0.25
    assert abs(s["lateral_relative_error"]) < 0.25


def test_bad_poses_and_names_raise_one_line_errors(vessel_sim):
    with pytest.raises(SonographerError, match="outside phantom vessel_seen"):
        vessel_sim.image(probe_pose_from_vector(0.2, 0.0, 0.0))
    with pytest.raises(SonographerError, match="below the surface"):
        vessel_sim.image(probe_pose_from_vector(0.0, 0.0, -0.03))
    with pytest.raises(SonographerError, match="does not point into"):
        vessel_sim.image(np.eye(4))
    bad = probe_pose_from_vector(0.0, 0.0, 0.0)
    bad[:3, :3] *= 1.1
    with pytest.raises(SonographerError, match="not a proper rotation"):
        vessel_sim.image(bad)
    with pytest.raises(SonographerError, match="4 x 4"):
        vessel_sim.image(np.eye(3))
    with pytest.raises(SonographerError, match="unknown phantom"):
        BModeSimulator("spleen", "vascular")
    with pytest.raises(SonographerError, match="unknown preset"):
        BModeSimulator("vessel_seen", "abdominal")
    for err in (SonographerError,):
        try:
            vessel_sim.image(probe_pose_from_vector(0.2, 0.0, 0.0))
        except err as e:
            assert "\n" not in str(e)


def test_beam_direction_bins_share_the_scatterers():
    """Crossing a 5 deg beam-direction bin (2.4 -> 2.6 deg tilt) keeps the speckle as correlated as a
    step of the same size inside a bin (2.4 -> 2.2 deg)."""
    from sonographer.imaging.bmode import beam_bin

    assert beam_bin(np.array([0.0, 0.0, -1.0]), 5.0) == (0.0, 0.0, -1.0)
    tilted = np.array([np.sin(np.deg2rad(10.0)), 0.0, -np.cos(np.deg2rad(10.0))])
    assert np.allclose(beam_bin(tilted, 5.0), tilted)
    sim = BModeSimulator("calibration_speckle", "vascular")

    def env(rx_deg):
        return sim.envelope2(probe_pose_from_vector(0.0, 0.0, 0.0, np.deg2rad(rx_deg), 0.0, 0.3))

    def corr(a, b):
        return np.mean([np.corrcoef(a[r], b[r])[0, 1] for r in range(20, 240)])

    a = env(2.4)
    across, within = corr(a, env(2.6)), corr(a, env(2.2))
    assert within > 0.8 and across > within - 0.05


def test_tissue_labels_show_the_anatomy_the_image_is_made_of():
    sim = BModeSimulator("kidney_seen", "exvivo")
    ph = sim.phantom
    sinus, cortex = ph.tissue_index("sinus"), ph.tissue_index("cortex")
    # The sinus of kidney_seen spans y_O from (0.35 - 0.42) * 16 mm = -1.12 mm to +12.3 mm: the standard
    # plane (y_O = 0) cuts a sliver of it, y_O = +5 mm nearly its widest section, y_O = -2 mm none.  The
    # standard pose's y_I is -y_O.
    def plane_at(y_m):  # the standard pose moved along its own y_I
        X = ph.standard_pose_Ph().copy()
        X[:3, 3] += y_m * X[:3, 1]
        return X
    standard, wide, beside = (sim.tissue_labels(plane_at(y)) for y in (0.0, -0.005, 0.002))
    assert standard.shape == (sim.geometry.rows, sim.geometry.cols) and standard.dtype == np.uint8
    assert 0 < (standard == sinus).sum() < (wide == sinus).sum() and (beside == sinus).sum() == 0
    assert (beside == cortex).sum() > 0          # the cortex is still in the off-sinus plane
    # The organ's centre (24 mm deep) is at its row: the labels follow the pixels of image().
    rows = np.flatnonzero((wide[:, sim.geometry.cols // 2] == sinus))
    depth_m = sim.geometry.depth_m * (rows.mean() + 0.5) / sim.geometry.rows
    assert abs(depth_m - ph.target_depth_m()) < 0.003
