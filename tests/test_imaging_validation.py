"""Validation helpers: speckle measures on a field of known statistics, our side of the cyst comparison."""

import numpy as np
import pytest
from scipy import ndimage

from sonographer.imaging.phantoms import CYST_DEPTH_M, CYST_RADIUS_M
from sonographer.imaging.speckle import RAYLEIGH_SNR, speckle_size
from sonographer.imaging import validation as val


def gaussian_speckle(shape, sigma_px, seed=0):
    """|complex white noise * Gaussian amplitude PSF|: Rayleigh envelope with speckle FWHM 2.355 sigma."""
    rng = np.random.default_rng(seed)
    field = rng.standard_normal(shape) + 1j * rng.standard_normal(shape)
    re = ndimage.gaussian_filter(field.real, sigma_px, mode="wrap")
    im = ndimage.gaussian_filter(field.imag, sigma_px, mode="wrap")
    return np.hypot(re, im)


def test_speckle_size_of_a_known_psf():
    env = gaussian_speckle((600, 600), (4.0, 6.0))
    axial, lateral = speckle_size(env, dz=1.0, dx=1.0, max_lag=40)
    assert axial == pytest.approx(2.3548 * 4.0, rel=0.08)
    assert lateral == pytest.approx(2.3548 * 6.0, rel=0.08)
    assert env.mean() / env.std() == pytest.approx(RAYLEIGH_SNR, abs=0.03)


def test_measure_finds_snr_size_and_cyst_contrast():
    config = val.ValidationConfig()
    x, z = val.grid(config)
    env = gaussian_speckle((z.size, x.size), (2.0, 3.0), seed=1)
    Z, X = np.meshgrid(z, x, indexing="ij")
    env[np.hypot(X, Z - CYST_DEPTH_M) < CYST_RADIUS_M] *= 0.01
    m = val.measure(env, x, z)
    assert m["speckle_snr"] == pytest.approx(RAYLEIGH_SNR, abs=0.1)
    assert m["speckle_fwhm_axial_mm"] == pytest.approx(2.3548 * 2.0 * config.dz_m * 1e3, rel=0.15)
    assert m["speckle_fwhm_lateral_mm"] == pytest.approx(2.3548 * 3.0 * config.dx_m * 1e3, rel=0.15)
    assert m["cyst_contrast_db"] == pytest.approx(-40.0, abs=1.0)


def test_our_side_of_the_cyst_comparison_matches_the_matched_preset():
    config = val.ValidationConfig()
    preset = val.matched_preset(config)
    assert preset.fractional_bandwidth == pytest.approx(0.77 / np.sqrt(2))
    env, _ = val.run_ours(config)
    m = val.measure(env, *val.grid(config))
    assert abs(m["speckle_fwhm_axial_mm"] / (preset.axial_fwhm_m() * 1e3) - 1) < 0.25
    assert abs(m["speckle_fwhm_lateral_mm"] / (preset.lateral_fwhm_m() * 1e3) - 1) < 0.25
    # With the receive beam's sinc^2 side-lobe tails the cyst fills with clutter from the tissue
    # around it; the expected level follows from the tail kernel (1/a)(a/(pi x))^2 beyond x = a.
    x, z = val.grid(config)
    a = preset.wavelength_m * preset.f_number
    Z, X = np.meshgrid(z, x, indexing="ij")
    r = np.hypot(X, Z - CYST_DEPTH_M)
    inside = r < 0.7 * CYST_RADIUS_M
    xs = np.linspace(-0.02, 0.02, 8001)
    dx = xs[1] - xs[0]

    def tail_from_tissue(x0, zz):
        d = np.abs(xs - x0)
        tissue = np.hypot(xs, zz - CYST_DEPTH_M) >= CYST_RADIUS_M
        k = np.where(d >= a, (a / (np.pi * np.maximum(d, a))) ** 2 / a, 0.0)
        return np.sum(k * tissue) * dx

    total_tail = 2 / np.pi ** 2
    expected_in = np.mean([tail_from_tissue(x0, zz) for x0, zz in zip(X[inside][::50], Z[inside][::50])])
    expected_db = 10 * np.log10(expected_in / (1 + total_tail))
    assert m["cyst_contrast_db"] == pytest.approx(expected_db, abs=2.5)
    assert -25 < m["cyst_contrast_db"] < -10
    cmp = val.compare(m, {**m, "speckle_snr": m["speckle_snr"] * 1.5})
    assert cmp["speckle_snr"]["within_tolerance"] is False
    assert cmp["speckle_fwhm_axial_mm"]["within_tolerance"] is True
