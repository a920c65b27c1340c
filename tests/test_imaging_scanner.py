"""Scanner image formation (opt-in presets scanner_*): grid, scan conversion, beam, artifacts, tissue."""

from dataclasses import replace

import numpy as np
import pytest

from sonographer.errors import SonographerError
from sonographer.geometry import probe_pose_from_vector
from sonographer.imaging.bmode import BModeSimulator
from sonographer.imaging.phantoms import Tissue, Vessel, get_phantom
from sonographer.imaging.presets import get_preset, list_presets
from sonographer.imaging.scan_conversion import area_resampling_matrix
from sonographer.imaging.scanner import acoustic_geometry
from sonographer.imaging.speckle import envelope_snr, speckle_size
from sonographer.imaging.tissue_structure import organ_structure_db

P = get_preset("scanner_vascular")
QUIET = replace(P, scanner=replace(P.scanner, near_field_clutter_db=-200.0, reverberation_db=-200.0,
                                   heterogeneity_db=0.0, boundary_roughness_m=0.0))
"""Scanner preset without clutter, reverberation, heterogeneity and roughness (one effect at a time)."""
G = P.geometry(256, 256)


def _row(z_mm):
    return int(z_mm / 1e3 / G.dz)


def _col(x_mm):
    return int((x_mm / 1e3 + G.width_m / 2) / G.dx)


def _db(a):
    return float(10 * np.log10(np.mean(a)))


def _sim(phantom, preset=QUIET, n=256):
    return BModeSimulator(phantom, preset, geometry=preset.geometry(n, n))


CROSS_V1 = probe_pose_from_vector(0.0, -0.012, 0.0, 0.0, 0.0, np.pi / 2)   # vessel 1 in cross-section


def test_scanner_presets_are_opt_in():
    assert list_presets() == ["vascular", "exvivo"]
    assert set(list_presets(include_scanner=True)) >= {"scanner_vascular", "scanner_exvivo"}
    assert get_preset("vascular").scanner is None and BModeSimulator("vessel_seen", "vascular")._formation is None
    assert BModeSimulator("vessel_seen", "scanner_vascular")._formation is not None


def test_acoustic_grid_samples_the_envelope_and_every_element():
    ag = acoustic_geometry(P, P.scanner, G.width_m)
    assert ag.dz <= P.speed_of_sound_m_s / (2 * P.fractional_bandwidth * P.center_frequency_hz) + 1e-12
    assert ag.dx <= P.scanner.element_pitch_m * 1.02


def test_area_resampling_is_a_block_mean_and_interpolates_upward():
    A = area_resampling_matrix(12, 1.0, 4, 3.0)
    assert np.allclose(A.sum(axis=1), 1.0)
    x = np.arange(12, dtype=float) ** 2
    assert np.allclose((A @ x)[1:3], [x[3:6].mean(), x[6:9].mean()], rtol=0.02)
    up = area_resampling_matrix(4, 1.0, 8, 0.5)
    assert np.allclose(up @ np.arange(4.0), np.interp((np.arange(8) + 0.5) * 0.5 - 0.5, np.arange(4), np.arange(4.0)),
                       atol=0.02)


def test_speckle_at_display_size_is_averaged_speckle():
    sim = _sim("calibration_speckle", P, 128)
    env = np.sqrt(sim.envelope2(probe_pose_from_vector(0.01, 0.0, 0.0)))
    region = env[int(25 / 50 * 128):int(37 / 50 * 128), 10:-10]
    region = region / region.mean(axis=1, keepdims=True)
    snr = envelope_snr(region)
    ax, lat = speckle_size(region, 50e-3 / 128, 37.5e-3 / 128, 20)
    # Each 128 x 128 pixel averages 2-4 resolution cells: SNR well above Rayleigh's 1.91, below 16 cells' 7.6.
    assert 2.6 < snr < 5.0
    assert 0.3e-3 < ax < 1.0e-3 and 0.4e-3 < lat < 1.5e-3


def test_lateral_speckle_narrowest_near_the_transmit_focus():
    sim = _sim("calibration_speckle", P, 256)
    ac = sim._formation.acoustic
    env = np.sqrt(ac.acoustic_intensity(probe_pose_from_vector(0.01, 0.0, 0.0)))
    dz = ac.geometry.dz

    def width(z_mm):
        r = env[int((z_mm - 3) / 1e3 / dz):int((z_mm + 3) / 1e3 / dz), 5:-5]
        return speckle_size(r / r.mean(axis=1, keepdims=True), dz, ac.geometry.dx, 30)[1]

    assert width(31.0) < 0.75 * width(6.0)


def test_elevation_slice_partial_volumes_a_vessel_just_outside_the_plane():
    X = probe_pose_from_vector(0.0, -0.012 + 0.00325, 0.0, 0.0, 0.0, 0.0)   # 0.25 mm outside vessel 1's wall
    for preset, lo, hi in ((QUIET, -4.0, -1.0), (get_preset("vascular"), -0.6, 0.6)):
        sim = _sim("vessel_seen", preset)
        assert not (sim.tissue_labels(X) == 2).any()
        e = sim.envelope2(X)
        drop = _db(e[_row(35.5):_row(36.5), 20:-20]) - _db(np.r_[e[_row(31):_row(33), 20:-20], e[_row(39):_row(41), 20:-20]])
        assert lo < drop < hi, (preset.name, drop)


def test_vessel_walls_enhancement_blood_and_edge_shadows():
    e = _sim("vessel_seen").envelope2(CROSS_V1)
    beside = e[_row(41):_row(47), _col(6):_col(9)]
    below = e[_row(41):_row(47), _col(-1.5):_col(1.5)]
    assert 3.0 < _db(below) - _db(beside) < 7.0                       # posterior enhancement, 2 (a_t - a_f) f L = 4.5 dB
    lumen, tissue = e[_row(35):_row(37), _col(-1):_col(1)], e[_row(34):_row(38), _col(6):_col(9)]
    assert -40.0 < _db(lumen) - _db(tissue) < -28.0                    # faint blood echoes, not black
    edges = np.concatenate([e[_row(41):_row(47), _col(-3.1):_col(-2.5)], e[_row(41):_row(47), _col(2.6):_col(3.2)]], 1)
    assert _db(edges) - _db(beside) < -3.0                             # edge shadows under the flanks
    top = e[_row(32.6):_row(33.4), _col(-0.7):_col(0.7)].max()
    flank = e[_row(35.5):_row(36.5), np.r_[_col(-3.2):_col(-2.7), _col(2.7):_col(3.2)]].max()
    assert 10 * np.log10(top / flank) > 8.0                            # specular: bright at normal incidence only


def test_strong_reflector_shadows():
    ph = get_phantom("vessel_seen")
    bone = Tissue("lumen", 10.0, 7.8, 15.0)
    e = _sim(replace(ph, name="vessel_bone", tissues=(ph.tissues[0], ph.tissues[1], bone))).envelope2(CROSS_V1)
    assert _db(e[_row(41):_row(47), _col(-1):_col(1)]) - _db(e[_row(41):_row(47), _col(6):_col(9)]) < -30.0


def test_near_field_clutter_fills_a_shallow_lumen():
    ph = get_phantom("vessel_seen")
    shallow = replace(ph, name="vessel_shallow", vessels=(Vessel((0.0, 0.0, -0.006), 0.006),))
    X = probe_pose_from_vector(0.0, 0.0, 0.0, 0.0, 0.0, np.pi / 2)
    on, off = _sim(shallow, P).envelope2(X), _sim(shallow).envelope2(X)
    win = (slice(_row(5), _row(7)), slice(_col(-1), _col(1)))
    assert _db(on[win]) - _db(off[win]) > 5.0


def test_user_tgc_curve_adds_its_interpolated_gain():
    flat = replace(QUIET, scanner=replace(QUIET.scanner, tgc_db=(0.0,) * 8))
    last = replace(QUIET, scanner=replace(QUIET.scanner, tgc_db=(0.0,) * 7 + (6.0,)))
    X = probe_pose_from_vector(0.01, 0.0, 0.0)
    a, b = _sim("calibration_speckle", flat).envelope2(X), _sim("calibration_speckle", last).envelope2(X)
    expected = 6.0 * (47.5 - 50 * 6 / 7) / (50 / 7)
    assert _db(b[_row(47):_row(48)]) - _db(a[_row(47):_row(48)]) == pytest.approx(expected, abs=0.6)
    assert abs(_db(b[_row(2):_row(20)]) - _db(a[_row(2):_row(20)])) < 0.1


def test_default_tgc_is_imperfect():
    exact = replace(QUIET, scanner=replace(QUIET.scanner, tgc_db=(0.0,) * 8, tgc_slope_error=0.0))
    off = replace(exact, scanner=replace(exact.scanner, tgc_slope_error=0.2))
    X = probe_pose_from_vector(0.01, 0.0, 0.0)
    a, b = _sim("calibration_speckle", exact).envelope2(X), _sim("calibration_speckle", off).envelope2(X)
    gain_40mm = 0.2 * 2 * 0.5 * 7.6 * 4.0
    assert _db(b[_row(39):_row(41)]) - _db(a[_row(39):_row(41)]) == pytest.approx(gain_40mm, abs=0.5)


def test_light_contact_drops_lines_at_the_footprint_ends():
    sim = _sim("vessel_seen")
    X = probe_pose_from_vector(0.0, 0.0, 0.0)
    light, firm = sim.image(X, 0.6), sim.image(X, 5.0)
    assert light[:, :4].mean() < 2 and light[:, -4:].mean() < 2 and light[:, 20:-20].mean() > 60
    assert firm[:, :4].mean() > 60


def test_kidney_pyramids_and_heart_fibres():
    kidney = get_phantom("kidney_seen")
    sim = _sim(kidney, get_preset("scanner_exvivo"))
    ac = sim._formation.acoustic
    X = ac.check_pose(kidney.standard_pose_Ph())
    P_r, P_c = ac._plane_points(X)
    labels = ac._labels(X, P_r, P_c, ac._coupled_columns(X))
    lift = organ_structure_db(kidney, P_r, P_c, labels, np.zeros(labels.shape, np.float32))
    med = labels == kidney.tissue_index("medulla")
    columns = np.mean(lift[med] > 5.0)
    assert 0.1 < columns < 0.7            # pyramids (dark) separated by cortex-bright columns
    heart = get_phantom("heart_seen")
    Xh = ac.check_pose(heart.standard_pose_Ph())
    P_r, P_c = ac._plane_points(Xh)
    hl = heart.labels_grid(P_r, P_c)
    fib = organ_structure_db(heart, P_r, P_c, hl, np.zeros(hl.shape, np.float32))
    assert fib[hl == heart.tissue_index("myocardium")].std() > 1.0


def test_boundary_roughness_moves_the_wall():
    rough = replace(QUIET, scanner=replace(QUIET.scanner, boundary_roughness_m=0.3e-3))
    X = probe_pose_from_vector(0.0, -0.012, 0.0)   # vessel 1 along the image
    tops = []
    for preset in (QUIET, rough):
        ac = _sim("vessel_seen", preset)._formation.acoustic
        P_r, P_c = ac._plane_points(ac.check_pose(X))
        smooth = ac._smooth.sample(P_r, P_c)
        warp = ac._warp_index(np.rint(smooth[1] * np.float32(ac._rough_samples)).astype(np.int32))
        lab = np.take(ac._labels(X, P_r, P_c, ac._coupled_columns(X)), warp)
        tops.append(np.argmax(lab == 2, axis=0).std() * ac.geometry.dz)
    assert tops[0] < 0.05e-3 and tops[1] > 0.1e-3


def test_speckle_filter_and_persistence():
    X = probe_pose_from_vector(0.01, 0.0, 0.0)
    plain = _sim("calibration_speckle", QUIET).image(X)
    filt = _sim("calibration_speckle", replace(QUIET, scanner=replace(QUIET.scanner, speckle_filter=0.8))).image(X)
    assert filt[60:200, 20:-20].std() < 0.8 * plain[60:200, 20:-20].std()
    pers = _sim("calibration_speckle", replace(QUIET, scanner=replace(QUIET.scanner, persistence=0.5)))
    X2 = probe_pose_from_vector(0.011, 0.004, 0.0)
    first, second = pers.image(X), pers.image(X2)
    fresh = _sim("calibration_speckle", QUIET).image(X2)
    assert np.abs(second.astype(float) - (0.5 * first + 0.5 * fresh)).max() <= 1.0


def test_domains_are_seeded_and_in_range():
    a, b = get_preset("scanner_vascular_domain_3"), get_preset("scanner_vascular_domain_3")
    assert a == b and a != get_preset("scanner_vascular_domain_4") and a.scanner is not None
    for seed in range(40):
        p = get_preset(f"scanner_vascular_domain_{seed}")
        assert 5e6 <= p.center_frequency_hz <= 12e6 and 50 <= p.dynamic_range_db <= 90
        assert 0.03 <= p.depth_m <= 0.065 and 0.4 * p.depth_m < p.focus_m < 0.9 * p.depth_m
        assert 0.0 <= p.scanner.persistence < 1 and len(p.scanner.tgc_db) == 8
    img = BModeSimulator("vessel_seen", "scanner_vascular_domain_5",
                         geometry=get_preset("scanner_vascular_domain_5").geometry(128, 128)).image(
        probe_pose_from_vector(0.0, -0.012, 0.0))
    assert img.shape == (128, 128) and 20 < img.mean() < 200
    with pytest.raises(SonographerError, match="unknown preset"):
        get_preset("vascular_domain_3")
