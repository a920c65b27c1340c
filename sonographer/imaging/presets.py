"""Acquisition presets of the B-mode model and the pulse/beam predictions that go with them.

The paper's two settings (linear probe, 128 elements, 38.4 mm aperture):

- ``"vascular"``: depth 5.0 cm, 7.6 MHz, transmit focus 3.1 cm, gain 66 dB, dynamic range 88 dB.
- ``"exvivo"``:   depth 5.5 cm, 5.7 MHz, transmit focus 5.0 cm, gain 66 dB, dynamic range 88 dB.

Resolution model (all FWHM of the two-way amplitude point-spread function, metres):

- axial: Gaussian pulse envelope with ``sigma_t = sqrt(2 ln 2) / (pi B f0)``, so
  ``FWHM_axial = c * 2.355 * sigma_t / 2`` (0.116 mm at 7.6 MHz, 0.155 mm at 5.7 MHz for B = 0.77);
- lateral: ``0.886 * lambda * F#`` at the transmit focus with dynamic receive focusing at a constant
  F-number, widening away from the focus like a Gaussian beam,
  ``FWHM(z) = FWHM_f * sqrt(1 + ((z - z_f) / z_R)^2)``;
- elevation: the same law for the fixed elevation lens (``F#_e = elevation focus / elevation
  aperture``).

Scanner presets (``scanner_vascular``, ``scanner_exvivo``; :func:`list_presets` with
``include_scanner=True``) carry :class:`~sonographer.imaging.scanner_settings.ScannerSettings` and are
imaged by the scanner formation (:mod:`sonographer.imaging.scanner`); ``<scanner preset>_domain_<seed>``
draws one from the domain vocabulary (:mod:`sonographer.imaging.domains`).  The two legacy presets keep
``scanner=None`` and the legacy formation.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from sonographer.errors import SonographerError
from sonographer.geometry import ImageGeometry
from sonographer.imaging.scanner_settings import ScannerSettings

FWHM_PER_SIGMA = 2.0 * np.sqrt(2.0 * np.log(2.0))
"""FWHM of a Gaussian in units of its standard deviation (2.3548)."""


@dataclass(frozen=True)
class Preset:
    """Scanner settings of one acquisition preset (SI units).

    Attributes:
        name: preset name.
        depth_m: imaging depth, metres.
        center_frequency_hz: transmit centre frequency f0, Hz.
        focus_m: transmit focal depth, metres.
        gain_db: display gain, dB (brightness; 66 dB in the paper, 48 dB for the unseen vessel 2*).
        dynamic_range_db: displayed dynamic range, dB (88 dB).
        fractional_bandwidth: -6 dB fractional bandwidth B of the two-way pulse.
        speed_of_sound_m_s: assumed speed of sound c, m/s.
        f_number: receive/transmit F-number at the focus (lateral resolution).
        lateral_rayleigh_m: distance from the focus over which the lateral beam widens by sqrt(2), m.
        elevation_focus_m: elevation lens focal depth, metres.
        elevation_f_number: elevation F-number at the lens focus.
        elevation_rayleigh_m: distance from the lens focus over which the elevation beam widens by
            sqrt(2), metres.
        tgc_db_cm_mhz: time-gain compensation slope (compensates this one-way attenuation), dB/cm/MHz.
        reference_db: envelope level (dB re 1) shown black at gain 0; pixel value is
            ``255 / DR * (20 log10(envelope) + gain_db - reference_db)`` clipped to [0, 255].
        sidelobe_power: lateral side-lobe tails of the PSF outside its main lobe, intensity
            ``(a / (pi x))^p`` with ``a = lambda F#``: 0 none (default: a focused two-way beam's
            tails, p = 4, are 50 dB down 3 mm away, below the display floor), 2 for a plane-wave
            transmit (the one-way receive beam's sinc^2 tails; used to compare with pymust).
        scanner: settings of the scanner formation, or None for the legacy formation (default).
    """

    name: str
    depth_m: float
    center_frequency_hz: float
    focus_m: float
    gain_db: float = 66.0
    dynamic_range_db: float = 88.0
    fractional_bandwidth: float = 0.77
    speed_of_sound_m_s: float = 1540.0
    f_number: float = 2.0
    lateral_rayleigh_m: float = 0.030
    elevation_focus_m: float = 0.020
    elevation_f_number: float = 5.0
    elevation_rayleigh_m: float = 0.017
    tgc_db_cm_mhz: float = 0.5
    reference_db: float = 26.0
    sidelobe_power: int = 0
    scanner: ScannerSettings | None = None

    @property
    def wavelength_m(self) -> float:
        """Wavelength c / f0, metres."""
        return self.speed_of_sound_m_s / self.center_frequency_hz

    def axial_fwhm_m(self) -> float:
        """FWHM of the pulse envelope along the beam, metres (also the predicted axial speckle size)."""
        sigma_t = np.sqrt(2.0 * np.log(2.0)) / (np.pi * self.fractional_bandwidth * self.center_frequency_hz)
        return float(self.speed_of_sound_m_s * FWHM_PER_SIGMA * sigma_t / 2.0)

    def lateral_fwhm_m(self, depth_m: float | np.ndarray | None = None) -> float | np.ndarray:
        """Lateral FWHM of the two-way beam at ``depth_m`` (default: the focus), metres."""
        z = self.focus_m if depth_m is None else np.asarray(depth_m, dtype=float)
        focal = 0.886 * self.wavelength_m * self.f_number
        out = focal * np.sqrt(1.0 + ((z - self.focus_m) / self.lateral_rayleigh_m) ** 2)
        return float(out) if np.ndim(out) == 0 else out

    def elevation_fwhm_m(self, depth_m: float | np.ndarray | None = None) -> float | np.ndarray:
        """Elevation FWHM of the two-way beam at ``depth_m`` (default: the lens focus), metres."""
        z = self.elevation_focus_m if depth_m is None else np.asarray(depth_m, dtype=float)
        focal = 0.886 * self.wavelength_m * self.elevation_f_number
        out = focal * np.sqrt(1.0 + ((z - self.elevation_focus_m) / self.elevation_rayleigh_m) ** 2)
        return float(out) if np.ndim(out) == 0 else out

    def geometry(self, rows: int = 256, cols: int = 256) -> ImageGeometry:
        """The image geometry of this preset (its depth, the probe width) with ``rows`` x ``cols`` pixels."""
        return ImageGeometry(depth_m=self.depth_m, rows=int(rows), cols=int(cols))

    def with_gain(self, gain_db: float | None) -> "Preset":
        """This preset with another gain (``None`` keeps it)."""
        return self if gain_db is None else replace(self, gain_db=float(gain_db))


_PRESETS = {
    "vascular": Preset("vascular", depth_m=0.050, center_frequency_hz=7.6e6, focus_m=0.031),
    "exvivo": Preset("exvivo", depth_m=0.055, center_frequency_hz=5.7e6, focus_m=0.050,
                     elevation_focus_m=0.025, tgc_db_cm_mhz=0.55),
}


_SCANNER_PRESETS = {
    # The paper's two settings imaged as a scanner forms them; a single transmit focus with a depth of
    # field about twice 7 lambda F#^2, so the lateral beam visibly widens away from the focus.
    "scanner_vascular": Preset("scanner_vascular", depth_m=0.050, center_frequency_hz=7.6e6, focus_m=0.031,
                               lateral_rayleigh_m=0.012, scanner=ScannerSettings()),
    "scanner_exvivo": Preset("scanner_exvivo", depth_m=0.055, center_frequency_hz=5.7e6, focus_m=0.050,
                             elevation_focus_m=0.025, tgc_db_cm_mhz=0.55, lateral_rayleigh_m=0.015,
                             scanner=ScannerSettings()),
}


def list_presets(include_scanner: bool = False) -> list[str]:
    """Names of the built-in presets; ``include_scanner`` adds the scanner-formation presets."""
    return list(_PRESETS) + (list(_SCANNER_PRESETS) if include_scanner else [])


def get_preset(name: str | Preset, gain_db: float | None = None) -> Preset:
    """Returns the preset ``name`` (or ``name`` itself if it is a Preset), optionally with another gain.

    Also accepts the scanner presets and ``<scanner preset>_domain_<seed>`` (a drawn domain).  An
    unknown name raises :class:`SonographerError` listing the known presets.
    """
    if isinstance(name, Preset):
        return name.with_gain(gain_db)
    if name in _PRESETS:
        return _PRESETS[name].with_gain(gain_db)
    if name in _SCANNER_PRESETS:
        return _SCANNER_PRESETS[name].with_gain(gain_db)
    from sonographer.imaging.domains import draw_domain, parse_domain_name

    parsed = parse_domain_name(name)
    if parsed is not None and parsed[0] in _SCANNER_PRESETS:
        return draw_domain(_SCANNER_PRESETS[parsed[0]], parsed[1]).with_gain(gain_db)
    raise SonographerError(f"unknown preset {name!r}; known presets: {', '.join(list_presets(True))}, and "
                           "<scanner preset>_domain_<seed>")


def default_preset_name(phantom_kind: str) -> str:
    """The preset a phantom of ``phantom_kind`` is imaged with by default: "vascular" for the gel
    vessel and calibration phantoms, "exvivo" for the wax kidney and heart phantoms."""
    return "vascular" if phantom_kind in ("vessel", "calibration") else "exvivo"
