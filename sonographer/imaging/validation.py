"""Validation of the B-mode model against an independent simulator: PyPI ``pymust`` (SIMUS).

Both simulators image the shared small cyst phantom (:data:`~sonographer.imaging.phantoms.CYST_RADIUS_M`
radius, :data:`~sonographer.imaging.phantoms.CYST_DEPTH_M` deep, in homogeneous fully developed
speckle; ``calibration_cyst``) with a 7.6 MHz linear array (pymust's ``L11-5v``: 128 elements, 0.3 mm
pitch, 77 % bandwidth).  pymust transmits a plane wave and beamforms with delay-and-sum at a receive
F-number; our model runs with a preset matched to that set-up:

- pymust's ``bandwidth`` is the transducer's one-way -6 dB bandwidth; a Gaussian pulse-echo spectrum
  is the square of the one-way one, so the two-way fractional bandwidth is ``B / sqrt(2)``;
- a plane-wave transmit has no transmit focus: the lateral amplitude PSF is the one-way receive
  beam (a sinc, FWHM ``1.206 lambda F#_rx``), but the speckle size is set by the autocorrelation of
  the receive aperture (van Cittert-Zernike): the intensity autocovariance of the speckle has FWHM
  ``0.886 lambda F#_rx``.  Our Gaussian model's speckle FWHM equals its lateral FWHM
  ``0.886 lambda F#``, so the matched preset uses ``F# = F#_rx`` and no widening with depth.  (A
  first run that matched the amplitude PSF instead, ``F# = 1.206 / 0.886 F#_rx``, gave a lateral
  speckle 24 % larger than pymust's: 0.476 vs 0.384 mm.)
- the receive beam's sinc^2 side-lobe tails (``sidelobe_power = 2``) carry echoes from the tissue
  around the cyst into it; without them the cyst of our Gaussian-PSF model falls to the noise floor
  (-65.7 dB against pymust's -16.7 dB in the first runs).

Compared on the envelope (before log compression): speckle SNR and axial/lateral speckle FWHM in
the background, and cyst contrast ``20 log10(mean inside / mean outside)`` (dB).  pymust takes
minutes (it sums every scatterer's echo on every element), so this runs as ``sonographer
validate-imaging`` with a saved report, not as a unit test.  pymust is a weak-scattering model in a
uniform medium: it cannot check shadowing, interfaces or attenuation.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, replace

import numpy as np

from sonographer.errors import SonographerError
from sonographer.geometry import ImageGeometry, probe_pose_from_vector
from sonographer.imaging.phantoms import CYST_DEPTH_M, CYST_RADIUS_M, get_phantom
from sonographer.imaging.presets import Preset, get_preset
from sonographer.imaging.speckle import envelope_snr, speckle_size


@dataclass(frozen=True)
class ValidationConfig:
    """Set-up of the cyst comparison (SI units).

    Attributes:
        half_width_m: half width of the simulated region across the probe, metres.
        z_min_m, z_max_m: depth range of the scatterers and of the image, metres.
        scatterers_per_cell: scatterers per 2-D resolution cell (axial x lateral FWHM) for pymust.
        receive_f_number: pymust's delay-and-sum receive F-number.
        dx_m, dz_m: beamforming / image grid, metres.
        seed: seed of pymust's scatterers.
    """

    half_width_m: float = 0.005
    z_min_m: float = 0.013
    z_max_m: float = 0.027
    scatterers_per_cell: float = 20.0
    receive_f_number: float = 2.0
    dx_m: float = 50e-6
    dz_m: float = 25e-6
    seed: int = 0


def matched_preset(config: ValidationConfig, fc_hz: float = 7.6e6, one_way_bandwidth: float = 0.77) -> Preset:
    """Our preset matched to pymust's L11-5v plane-wave set-up (see the module docstring)."""
    base = get_preset("vascular")
    return replace(base, name="pymust_L11-5v", center_frequency_hz=fc_hz,
                   fractional_bandwidth=one_way_bandwidth / np.sqrt(2.0),
                   f_number=config.receive_f_number, lateral_rayleigh_m=1e3, sidelobe_power=2,
                   focus_m=CYST_DEPTH_M, depth_m=config.z_max_m + 0.002)


def measure(envelope: np.ndarray, x: np.ndarray, z: np.ndarray) -> dict[str, float]:
    """Speckle SNR, speckle FWHM (mm) and cyst contrast (dB) of an envelope image on grid (z, x), metres."""
    dz, dx = float(z[1] - z[0]), float(x[1] - x[0])
    Z, X = np.meshgrid(z, x, indexing="ij")
    r = np.hypot(X, Z - CYST_DEPTH_M)
    env = np.asarray(envelope, dtype=float)
    inside = r < 0.7 * CYST_RADIUS_M
    ring = (r > 1.3 * CYST_RADIUS_M) & (r < 2.0 * CYST_RADIUS_M)
    # Background: the strips above and below the cyst, normalised row by row (removes depth trends).
    strips = [env[(z < CYST_DEPTH_M - 1.4 * CYST_RADIUS_M)], env[(z > CYST_DEPTH_M + 1.4 * CYST_RADIUS_M)]]
    strips = [s / s.mean(axis=1, keepdims=True) for s in strips if s.shape[0] >= 8]
    if not strips:
        raise SonographerError("validation grid leaves no background above or below the cyst; widen z range")
    bg = np.concatenate(strips, axis=0)
    sizes = [speckle_size(part, dz, dx, max_lag=80) for part in strips]
    return {
        "speckle_snr": envelope_snr(bg),
        "speckle_fwhm_axial_mm": float(np.mean([s[0] for s in sizes]) * 1e3),
        "speckle_fwhm_lateral_mm": float(np.mean([s[1] for s in sizes]) * 1e3),
        "cyst_contrast_db": float(20 * np.log10(env[inside].mean() / env[ring].mean())),
    }


def grid(config: ValidationConfig) -> tuple[np.ndarray, np.ndarray]:
    """Image grid (x (nx,), z (nz,)) shared by both simulators, metres."""
    x = np.arange(-config.half_width_m, config.half_width_m + 1e-12, config.dx_m)
    z = np.arange(config.z_min_m + 0.001, config.z_max_m - 0.001 + 1e-12, config.dz_m)
    return x, z


def run_ours(config: ValidationConfig, seed: int = 0) -> tuple[np.ndarray, float]:
    """Our envelope on the shared grid (nz, nx) and the run time, s."""
    preset = matched_preset(config)
    x, z = grid(config)
    cols = int(round(preset_width(preset) / config.dx_m))
    geometry = ImageGeometry(depth_m=preset.depth_m, rows=int(round(preset.depth_m / config.dz_m)), cols=cols)
    from sonographer.imaging.bmode import BModeSimulator

    t0 = time.perf_counter()
    sim = BModeSimulator(get_phantom("calibration_cyst"), preset, geometry=geometry, seed=seed)
    env = sim.envelope(probe_pose_from_vector(0.0, 0.0, 0.0), contact_force_N=5.0)
    elapsed = time.perf_counter() - t0
    xc = (np.arange(geometry.cols) + 0.5) * geometry.dx - geometry.width_m / 2
    zc = (np.arange(geometry.rows) + 0.5) * geometry.dz
    ci = np.clip(np.searchsorted(xc, x), 0, geometry.cols - 1)
    ri = np.clip(np.searchsorted(zc, z), 0, geometry.rows - 1)
    return env[np.ix_(ri, ci)], elapsed


def preset_width(preset: Preset) -> float:
    """Lateral extent of our image for the comparison (the probe footprint), metres."""
    return ImageGeometry().width_m


def run_pymust(config: ValidationConfig, progress=None) -> tuple[np.ndarray, float, int]:
    """pymust's envelope on the shared grid (nz, nx), its run time (s) and the number of scatterers."""
    try:
        import pymust
    except ImportError:
        raise SonographerError("pymust is not installed; install the optional extra: "
                               "pip install 'pymust==0.1.9' (or pip install -e '.[validate]')") from None
    param = pymust.getparam("L11-5v")
    param.fnumber = float(config.receive_f_number)
    c = 1540.0
    lam = c / param.fc
    two_way_b = param.bandwidth / 100.0 / np.sqrt(2.0)
    sigma_t = np.sqrt(2 * np.log(2)) / (np.pi * two_way_b * param.fc)
    cell_mm2 = (c * 2.355 * sigma_t / 2) * (0.886 * lam * config.receive_f_number) * 1e6
    rng = np.random.default_rng(config.seed)
    w, z0, z1 = 2 * (config.half_width_m + 0.002), config.z_min_m, config.z_max_m
    n = int(config.scatterers_per_cell / cell_mm2 * (w * 1e3) * ((z1 - z0) * 1e3))
    xs = rng.uniform(-w / 2, w / 2, n)
    zs = rng.uniform(z0, z1, n)
    rc = rng.standard_normal(n)
    rc[np.hypot(xs, zs - CYST_DEPTH_M) < CYST_RADIUS_M] = 0.0
    keep = rc != 0.0
    xs, zs, rc = xs[keep], zs[keep], rc[keep]
    t0 = time.perf_counter()
    dels = pymust.txdelay(param, 0.0)
    rf = pymust.simus(xs, zs, rc, dels, param)
    if isinstance(rf, tuple):  # pymust 0.1.9 returns (RF, RFspectrum)
        rf = rf[0]
    if progress is not None:
        progress(f"pymust simus: {time.perf_counter() - t0:.0f} s for {xs.size} scatterers")
    iq = pymust.rf2iq(rf, param)
    x, z = grid(config)
    X, Z = np.meshgrid(x, z)
    M = pymust.dasmtx(1j * np.ones(iq.shape), X, Z, dels, param)
    bf = (M @ iq.flatten(order="F")).reshape(X.shape, order="F")
    elapsed = time.perf_counter() - t0
    return np.abs(bf), elapsed, int(xs.size)


def compare(ours: dict[str, float], theirs: dict[str, float], tolerance: float = 0.25) -> dict[str, object]:
    """Relative differences of the speckle figures and whether each is within ``tolerance``."""
    out: dict[str, object] = {}
    for key in ("speckle_snr", "speckle_fwhm_axial_mm", "speckle_fwhm_lateral_mm"):
        rel = (ours[key] - theirs[key]) / theirs[key]
        out[key] = {"ours": ours[key], "pymust": theirs[key], "relative_difference": rel,
                    "within_tolerance": bool(abs(rel) <= tolerance)}
    out["cyst_contrast_db"] = {"ours": ours["cyst_contrast_db"], "pymust": theirs["cyst_contrast_db"],
                               "difference_db": ours["cyst_contrast_db"] - theirs["cyst_contrast_db"]}
    return out


def config_dict(config: ValidationConfig) -> dict[str, object]:
    """The config as a JSON-friendly dict."""
    return asdict(config)
