"""Speckle and contrast at the loop's display size: the scanner formation against pymust and real frames.

Three images of statistics on the same display pixels (the 128 x 128 grid of ``scanner_vascular``,
0.29 x 0.39 mm):

- **ours**: the scanner formation (:mod:`sonographer.imaging.scanner`) of ``vessel_seen`` with vessel 1
  (6 mm, 36 mm deep) in cross-section, with a preset matched to pymust's L11-5v plane-wave set-up
  (two-way bandwidth 0.77 / sqrt(2), receive F# 2, side-lobe tails, anechoic lumen, no clutter,
  specular echoes or heterogeneity: pymust is a weak-scattering model and has none of them);
- **pymust** (SIMUS): point scatterers over the same region, none in the lumen, beamformed on a fine
  grid, then area-resampled onto the same display pixels.  pymust attenuates uniformly (or not at all),
  so the fluid's lower attenuation is given to it as it acts on a ray-traced line: a scatterer beneath
  the lumen gets the amplitude gain ``exp(ln10 / 20 x 2 (alpha_gel - alpha_fluid) f L)`` of the lumen
  chord L above it (our model, with TGC matched to the gel, then shows the same enhancement);
- **real**: a homogeneous window of the PLUS spine-phantom frames (``SpinePhantomFreehand.igs.mha``),
  its 8-bit display values turned back into envelope with ``E ~ 10^(DR g / (20 x 255))`` (an assumed
  display dynamic range, 60 dB, as the file does not record it), area-resampled to the same pixel size.

Statistics on the envelope amplitude: speckle SNR (mean / std), axial and lateral autocovariance FWHM
(mm) in the background strips above and below the vessel (rows normalised), lumen-to-tissue contrast
(dB, mean inside 0.7 R against the ring 1.3-2 R), posterior enhancement (dB, mean intensity beneath
the lumen, within half a radius of its axis, against beside it at the same depth).

Units: SI inside; mm and dB in the returned dictionaries as named.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace

import numpy as np

from sonographer.errors import DataError, SonographerError
from sonographer.geometry import probe_pose_from_vector
from sonographer.imaging.presets import Preset, get_preset
from sonographer.imaging.scan_conversion import area_resampling_matrix
from sonographer.imaging.speckle import envelope_snr, speckle_size

VESSEL_DEPTH_M = 0.036
VESSEL_RADIUS_M = 0.003
ALPHA_GEL, ALPHA_FLUID = 0.50, 0.002
"""Attenuation of the vessel phantom's gel and lumen, dB/cm/MHz (as in its tissue table)."""


@dataclass(frozen=True)
class DisplayValidationConfig:
    """Set-up of the display-size comparison (SI units).

    Attributes:
        rows, cols: display size (the loop's 128 x 128).
        half_width_m: half width of the compared region about the vessel axis, metres.
        z_min_m, z_max_m: depth range of the compared region, metres.
        scatterers_per_cell: pymust scatterers per resolution cell.
        receive_f_number: pymust's receive F-number.
        fine_dx_m, fine_dz_m: pymust's beamforming grid, metres (an integer fraction of a pixel).
        real_dynamic_range_db: display dynamic range assumed to invert the real frames' grey levels, dB.
        seed: seed of pymust's scatterers and of our speckle.
    """

    rows: int = 128
    cols: int = 128
    half_width_m: float = 0.0065
    z_min_m: float = 0.028
    z_max_m: float = 0.046
    scatterers_per_cell: float = 10.0
    receive_f_number: float = 2.0
    fine_dx_m: float = 0.0375 / 128 / 6
    fine_dz_m: float = 0.050 / 128 / 16
    real_dynamic_range_db: float = 60.0
    seed: int = 0


def matched_scanner_preset(config: DisplayValidationConfig) -> Preset:
    """``scanner_vascular`` matched to pymust's L11-5v plane-wave set-up (see the module docstring)."""
    base = get_preset("scanner_vascular")
    s = replace(base.scanner, blood_echo_db=-300.0, near_field_clutter_db=-300.0, reverberation_db=-300.0,
                edge_shadow_db=0.0, tgc_db=(0.0,) * 8, tgc_slope_error=0.0, edge_contact_m=0.0,
                heterogeneity_db=0.0, boundary_roughness_m=0.0, specular_gain=0.0, organ_structure=False)
    return replace(base, name="scanner_pymust_L11-5v", fractional_bandwidth=0.77 / np.sqrt(2.0),
                   f_number=config.receive_f_number, lateral_rayleigh_m=1e3, sidelobe_power=2,
                   focus_m=VESSEL_DEPTH_M, scanner=s)


def display_window(config: DisplayValidationConfig) -> tuple[slice, slice, np.ndarray, np.ndarray]:
    """Rows and columns of the display grid inside the region, and their centres (x (cols,), z (rows,)), m."""
    g = get_preset("scanner_vascular").geometry(config.rows, config.cols)
    c0 = int(np.floor((g.width_m / 2 - config.half_width_m) / g.dx))
    c1 = int(np.ceil((g.width_m / 2 + config.half_width_m) / g.dx))
    r0, r1 = int(np.floor(config.z_min_m / g.dz)), int(np.ceil(config.z_max_m / g.dz))
    x = (np.arange(c0, c1) + 0.5) * g.dx - g.width_m / 2
    z = (np.arange(r0, r1) + 0.5) * g.dz
    return slice(r0, r1), slice(c0, c1), x, z


def measure_display(env: np.ndarray, x: np.ndarray, z: np.ndarray) -> dict[str, float]:
    """SNR, speckle FWHM (mm), lumen contrast and posterior enhancement (dB) of a display-size envelope."""
    env = np.asarray(env, dtype=float)
    dz, dx = float(z[1] - z[0]), float(x[1] - x[0])
    Z, X = np.meshgrid(z, x, indexing="ij")
    r = np.hypot(X, Z - VESSEL_DEPTH_M)
    R = VESSEL_RADIUS_M
    strips = [env[z < VESSEL_DEPTH_M - 1.5 * R], env[(z > VESSEL_DEPTH_M + 1.5 * R)]]
    strips = [s / s.mean(axis=1, keepdims=True) for s in strips if s.shape[0] >= 6]
    if not strips:
        raise SonographerError("display region leaves no background above or below the vessel")
    sizes = [speckle_size(s, dz, dx, max_lag=8) for s in strips]
    below = (Z > VESSEL_DEPTH_M + 1.3 * R) & (np.abs(X) < 0.5 * R)
    beside = (Z > VESSEL_DEPTH_M + 1.3 * R) & (np.abs(X) > 1.5 * R)
    return {"speckle_snr": envelope_snr(np.concatenate(strips, axis=0)),
            "speckle_fwhm_axial_mm": float(np.mean([s[0] for s in sizes]) * 1e3),
            "speckle_fwhm_lateral_mm": float(np.mean([s[1] for s in sizes]) * 1e3),
            "lumen_contrast_db": float(20 * np.log10(env[r < 0.7 * R].mean() / env[(r > 1.3 * R) & (r < 2 * R)].mean())),
            "posterior_enhancement_db": float(10 * np.log10((env[below] ** 2).mean() / (env[beside] ** 2).mean()))}


def run_ours_display(config: DisplayValidationConfig, seeds: int = 4) -> tuple[np.ndarray, np.ndarray]:
    """Our display-size envelope of the region (rows, cols) for the first seed, and the stack of ``seeds``
    of them (seeds, rows, cols) (independent speckle, the probe moved 4 mm along the vessel each)."""
    from sonographer.imaging.bmode import BModeSimulator

    preset = matched_scanner_preset(config)
    rs, cs, _, _ = display_window(config)
    sim = BModeSimulator("vessel_seen", preset, geometry=preset.geometry(config.rows, config.cols), seed=config.seed)
    out = [np.sqrt(sim.envelope2(probe_pose_from_vector(0.004 * k, -0.012, 0.0, 0.0, 0.0, np.pi / 2)))[rs, cs]
           for k in range(max(1, seeds))]
    return out[0], np.stack(out)


def run_pymust_display(config: DisplayValidationConfig, progress=None) -> tuple[np.ndarray, float, int]:
    """pymust's envelope area-resampled to the display pixels of the region (rows, cols), its run time (s)
    and the number of scatterers."""
    try:
        import pymust
    except ImportError:
        raise SonographerError("pymust is not installed; install the optional extra: "
                               "pip install 'pymust==0.1.9' (or pip install -e '.[validate]')") from None
    rs, cs, x, z = display_window(config)
    g = get_preset("scanner_vascular").geometry(config.rows, config.cols)
    nfx, nfz = int(round(g.dx / config.fine_dx_m)), int(round(g.dz / config.fine_dz_m))
    fx = x[0] - g.dx / 2 + (np.arange(x.size * nfx) + 0.5) * (g.dx / nfx)
    fz = z[0] - g.dz / 2 + (np.arange(z.size * nfz) + 0.5) * (g.dz / nfz)
    param = pymust.getparam("L11-5v")
    param.fnumber = float(config.receive_f_number)
    c = 1540.0
    lam = c / param.fc
    sigma_t = np.sqrt(2 * np.log(2)) / (np.pi * param.bandwidth / 100.0 / np.sqrt(2.0) * param.fc)
    cell_mm2 = (c * 2.355 * sigma_t / 2) * (0.886 * lam * config.receive_f_number) * 1e6
    rng = np.random.default_rng(config.seed)
    w = 2 * (config.half_width_m + 0.002)
    zlo, zhi = config.z_min_m - 0.001, config.z_max_m + 0.001
    n = int(config.scatterers_per_cell / cell_mm2 * (w * 1e3) * ((zhi - zlo) * 1e3))
    xs, zs = rng.uniform(-w / 2, w / 2, n), rng.uniform(zlo, zhi, n)
    rc = rng.standard_normal(n)
    inside = np.hypot(xs, zs - VESSEL_DEPTH_M) < VESSEL_RADIUS_M
    chord = np.where((np.abs(xs) < VESSEL_RADIUS_M) & (zs > VESSEL_DEPTH_M),
                     2 * np.sqrt(np.maximum(VESSEL_RADIUS_M ** 2 - xs ** 2, 0.0)), 0.0)
    chord = np.where(inside, 0.0, chord)
    gain_db = 2 * (ALPHA_GEL - ALPHA_FLUID) * param.fc * 1e-6 * chord * 100
    rc = rc * 10 ** (gain_db / 20)
    keep = ~inside
    xs, zs, rc = xs[keep], zs[keep], rc[keep]
    t0 = time.perf_counter()
    dels = pymust.txdelay(param, 0.0)
    rf = pymust.simus(xs, zs, rc, dels, param)
    if isinstance(rf, tuple):
        rf = rf[0]
    if progress is not None:
        progress(f"pymust simus: {time.perf_counter() - t0:.0f} s for {xs.size} scatterers")
    iq = pymust.rf2iq(rf, param)
    X, Z = np.meshgrid(fx, fz)
    M = pymust.dasmtx(1j * np.ones(iq.shape), X, Z, dels, param)
    env = np.abs((M @ iq.flatten(order="F")).reshape(X.shape, order="F"))
    A_z = area_resampling_matrix(fz.size, g.dz / nfz, z.size, g.dz)
    A_x = area_resampling_matrix(fx.size, g.dx / nfx, x.size, g.dx)
    return A_z @ env @ A_x.T, time.perf_counter() - t0, int(xs.size)


def real_frames_statistics(path, dynamic_range_db: float = 60.0, pixel_m: tuple[float, float] = (0.079e-3, 0.079e-3),
                           display_pixel_m: tuple[float, float] = (0.050 / 128, 0.0375 / 128),
                           window: int = 96) -> tuple[dict[str, float], np.ndarray]:
    """Speckle statistics of the most homogeneous window of real B-mode frames at the display pixel size.

    The frames' grey levels g become envelope ``10^(DR g / (20 x 255))``; every frame's window
    (``window`` px square, grey mean 40-200) is scored by the spread of its 16 px block means and the
    most homogeneous is area-resampled to ``display_pixel_m`` (axial, lateral) and measured.  Returns the
    statistics (SNR, FWHM in mm, the frame and window corner) and the resampled envelope.
    """
    import SimpleITK as sitk

    try:
        frames = sitk.GetArrayFromImage(sitk.ReadImage(str(path)))
    except RuntimeError as error:
        raise DataError(f"cannot read real frames {path}: {str(error).strip().splitlines()[0]}") from None
    frames = frames.reshape((-1,) + frames.shape[-2:])
    best = None
    for f, img in enumerate(frames):
        for r in range(40, img.shape[0] - window, window // 2):
            for c in range(0, img.shape[1] - window, window // 2):
                w = img[r:r + window, c:c + window].astype(float)
                if not 40 <= w.mean() <= 200:
                    continue
                blocks = w.reshape(window // 16, 16, window // 16, 16).mean(axis=(1, 3))
                score = blocks.std() / w.mean()
                if best is None or score < best[0]:
                    best = (score, f, r, c)
    if best is None:
        raise DataError(f"no homogeneous {window} px window with mean grey 40-200 in {path}")
    _, f, r, c = best
    env = 10 ** (dynamic_range_db * frames[f, r:r + window, c:c + window].astype(float) / (20 * 255))
    A_z = area_resampling_matrix(window, pixel_m[0], int(window * pixel_m[0] / display_pixel_m[0]), display_pixel_m[0])
    A_x = area_resampling_matrix(window, pixel_m[1], int(window * pixel_m[1] / display_pixel_m[1]), display_pixel_m[1])
    disp = A_z @ env @ A_x.T
    norm = disp / disp.mean(axis=1, keepdims=True)
    ax, lat = speckle_size(norm, display_pixel_m[0], display_pixel_m[1], max_lag=8)
    native = env / env.mean(axis=1, keepdims=True)
    nax, nlat = speckle_size(native, pixel_m[0], pixel_m[1], max_lag=40)
    return ({"speckle_snr": envelope_snr(norm), "speckle_fwhm_axial_mm": ax * 1e3, "speckle_fwhm_lateral_mm": lat * 1e3,
             "native_speckle_snr": envelope_snr(native), "native_fwhm_axial_mm": nax * 1e3,
             "native_fwhm_lateral_mm": nlat * 1e3, "frame": int(f), "window_row_col": [int(r), int(c)],
             "window_px": int(window), "dynamic_range_db_assumed": float(dynamic_range_db)}, disp)


def ours_homogeneous_statistics(rows: int = 128, cols: int = 128) -> dict[str, float]:
    """The same statistics as :func:`real_frames_statistics` on a homogeneous region of our default scanner
    image (``scanner_vascular``, ``calibration_speckle``, 25-37 mm deep) at the display size."""
    from sonographer.imaging.bmode import BModeSimulator

    p = get_preset("scanner_vascular")
    g = p.geometry(rows, cols)
    env = np.sqrt(BModeSimulator("calibration_speckle", p, geometry=g).envelope2(probe_pose_from_vector(0.01, 0.0, 0.0)))
    reg = env[int(0.025 / g.dz):int(0.037 / g.dz), 10:-10]
    reg = reg / reg.mean(axis=1, keepdims=True)
    ax, lat = speckle_size(reg, g.dz, g.dx, max_lag=8)
    return {"speckle_snr": envelope_snr(reg), "speckle_fwhm_axial_mm": ax * 1e3, "speckle_fwhm_lateral_mm": lat * 1e3}


def compare_display(ours: dict[str, float], theirs: dict[str, float], relative: float = 0.15,
                    db: float = 2.0) -> dict[str, object]:
    """Differences of the display statistics: SNR and widths relative (within ``relative``), contrast and
    enhancement in dB (within ``db``)."""
    out: dict[str, object] = {}
    for key in ("speckle_snr", "speckle_fwhm_axial_mm", "speckle_fwhm_lateral_mm"):
        rel = (ours[key] - theirs[key]) / theirs[key]
        out[key] = {"ours": ours[key], "pymust": theirs[key], "relative_difference": rel,
                    "within_tolerance": bool(abs(rel) <= relative)}
    for key in ("lumen_contrast_db", "posterior_enhancement_db"):
        d = ours[key] - theirs[key]
        out[key] = {"ours": ours[key], "pymust": theirs[key], "difference_db": d, "within_tolerance": bool(abs(d) <= db)}
    return out
