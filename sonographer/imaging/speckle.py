"""Speckle statistics of envelope images: SNR, autocovariance and speckle size (pure numpy).

Fully developed speckle has a Rayleigh envelope with SNR = mean / std = sqrt(pi / (4 - pi)) = 1.913.
Speckle size is the full width at half maximum of the normalised autocovariance of the envelope along
each image axis (Wagner et al. 1983); for a Gaussian PSF it equals the FWHM of the amplitude PSF.
"""

from __future__ import annotations

import numpy as np

RAYLEIGH_SNR = float(np.sqrt(np.pi / (4.0 - np.pi)))
"""Envelope SNR of fully developed speckle, 1.913."""


def envelope_snr(envelope: np.ndarray) -> float:
    """Mean over standard deviation of an envelope region (any shape, linear envelope, not log)."""
    env = np.asarray(envelope, dtype=float)
    return float(env.mean() / env.std())


def autocovariance_profile(envelope: np.ndarray, axis: int, max_lag: int) -> np.ndarray:
    """Normalised autocovariance (max_lag + 1,) of a 2-D envelope along ``axis`` for lags 0..max_lag.

    Each line along ``axis`` has its mean removed; the covariance is averaged over all lines.
    """
    env = np.asarray(envelope, dtype=float)
    if axis == 1:
        env = env.T
    x = env - env.mean(axis=0, keepdims=True)
    n = x.shape[0]
    max_lag = int(min(max_lag, n - 1))
    cov = np.array([np.mean(x[: n - k] * x[k:]) for k in range(max_lag + 1)])
    return cov / cov[0]


def fwhm_of_profile(profile: np.ndarray, spacing: float) -> float:
    """Full width at half maximum of a symmetric profile given for lags 0, 1, ... (x spacing).

    The half-maximum crossing is interpolated linearly; returns 2 * lag at 0.5.
    """
    p = np.asarray(profile, dtype=float)
    below = np.flatnonzero(p < 0.5)
    if below.size == 0:
        return float("nan")
    k = int(below[0])
    lag = (k - 1) + (p[k - 1] - 0.5) / (p[k - 1] - p[k])
    return float(2.0 * lag * spacing)


def speckle_size(envelope: np.ndarray, dz: float, dx: float, max_lag: int = 64) -> tuple[float, float]:
    """(axial, lateral) speckle FWHM of an envelope region (rows along depth), in the units of dz, dx."""
    axial = fwhm_of_profile(autocovariance_profile(envelope, 0, max_lag), dz)
    lateral = fwhm_of_profile(autocovariance_profile(envelope, 1, max_lag), dx)
    return axial, lateral


def speckle_at_focus(preset_name: str, seed: int = 0, tilt_deg: float = 0.0) -> dict[str, float]:
    """Speckle SNR and FWHM at the focus of ``preset_name`` on a grid fine enough for the pulse.

    Homogeneous fully developed speckle (``calibration_speckle``), envelope before log compression,
    a window of +-4 mm around the transmit focus; figures in mm with the pulse/beam predictions.
    ``tilt_deg`` tilts the probe about its long axis (the beam leaves the vertical).
    """
    from sonographer.geometry import ImageGeometry, probe_pose_from_vector
    from sonographer.imaging.bmode import BModeSimulator
    from sonographer.imaging.presets import get_preset

    preset = get_preset(preset_name)
    dz = preset.axial_fwhm_m() / 5
    geometry = ImageGeometry(depth_m=preset.depth_m, rows=int(round(preset.depth_m / dz)), cols=1024)
    sim = BModeSimulator("calibration_speckle", preset, geometry=geometry, seed=seed)
    env = sim.envelope(probe_pose_from_vector(0.005, 0.01, 0.0, np.deg2rad(tilt_deg), 0.0, 0.4), 5.0)
    r0, w = int(preset.focus_m / geometry.dz), int(0.004 / geometry.dz)
    r0 = min(r0, geometry.rows - w - 1)
    region = env[r0 - w:r0 + w, 100:-100]
    region = region / region.mean(axis=1, keepdims=True)
    axial, lateral = speckle_size(region, geometry.dz, geometry.dx, max_lag=200)
    pred_ax, pred_lat = preset.axial_fwhm_m(), preset.lateral_fwhm_m(geometry.dz * r0)
    return {"speckle_snr": envelope_snr(region), "speckle_fwhm_axial_mm": axial * 1e3,
            "speckle_fwhm_lateral_mm": lateral * 1e3, "predicted_fwhm_axial_mm": pred_ax * 1e3,
            "predicted_fwhm_lateral_mm": pred_lat * 1e3, "axial_relative_error": axial / pred_ax - 1,
            "lateral_relative_error": lateral / pred_lat - 1, "grid_rows": geometry.rows,
            "grid_cols": geometry.cols, "depth_window_mm": [(r0 - w) * geometry.dz * 1e3,
                                                           (r0 + w) * geometry.dz * 1e3]}
