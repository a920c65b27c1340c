"""A vocabulary of imaging domains: scanner presets drawn from the ranges of real linear probes.

``<preset>_domain_<seed>`` (e.g. ``scanner_vascular_domain_7``) names the scanner preset ``<preset>``
with its probe, display and texture settings drawn from :data:`DOMAIN_RANGES` by ``seed`` (equal names
give equal presets); ``sonographer image --preset scanner_vascular --domain-seed 7`` draws the same.
The imaging depth stays near the base preset's so the base's targets stay in view.

Units: SI inside; the table keys say the unit.
"""

from __future__ import annotations

import re
from dataclasses import replace

import numpy as np

from sonographer.errors import SonographerError

DOMAIN_RANGES: dict[str, tuple[float, float]] = {
    "center_frequency_mhz": (5.0, 12.0),
    "fractional_bandwidth": (0.6, 0.9),
    "depth_scale": (0.95, 1.2),
    "focus_fraction_of_depth": (0.45, 0.85),
    "f_number": (1.5, 3.0),
    "depth_of_field_scale": (1.5, 3.0),
    "elevation_focus_mm": (15.0, 30.0),
    "elevation_f_number": (3.5, 6.0),
    "dynamic_range_db": (50.0, 90.0),
    "tissue_grey_level": (80.0, 150.0),
    "tgc_slider_db": (-4.0, 4.0),
    "tgc_slope_error": (-0.15, 0.15),
    "element_pitch_mm": (0.2, 0.3),
    "speckle_filter": (0.2, 0.8),
    "persistence": (0.2, 0.6),
    "heterogeneity_db": (0.5, 3.0),
    "heterogeneity_length_mm": (1.5, 5.0),
    "boundary_roughness_mm": (0.05, 0.3),
    "blood_echo_db": (-40.0, -30.0),
    "near_field_clutter_db": (-22.0, -10.0),
    "reverberation_db": (-30.0, -18.0),
    "edge_shadow_db": (4.0, 12.0),
    "specular_gain": (120.0, 320.0),
    "specular_angle_power": (4.0, 10.0),
}
"""Range (low, high) of each drawn setting, uniform.  Centre frequencies 5-12 MHz and dynamic ranges
50-90 dB span clinical linear presets; the tissue grey level (0-255) sets the gain through the display
map; depth_scale multiplies the base preset's depth (kept within 30-65 mm); depth_of_field_scale times
``7 lambda F#^2`` is the lateral beam's Rayleigh distance; the speckle filter and persistence are each
on for half the domains; element pitch is drawn from 0.2, 0.25 and 0.3 mm."""

_NAME = re.compile(r"^(?P<base>.+)_domain_(?P<seed>\d+)$")


def parse_domain_name(name: str) -> tuple[str, int] | None:
    """(base preset, seed) of a ``<base>_domain_<seed>`` name, or None."""
    m = _NAME.match(str(name))
    return (m.group("base"), int(m.group("seed"))) if m else None


def draw_domain(base, seed: int):
    """The scanner preset ``base`` (a Preset with scanner settings) with settings drawn by ``seed``."""
    from sonographer.imaging.presets import Preset

    if not isinstance(base, Preset) or base.scanner is None:
        raise SonographerError(f"domain draws need a scanner preset (e.g. scanner_vascular), got "
                               f"{getattr(base, 'name', base)!r}")
    if not (0 <= int(seed) < 2 ** 32):
        raise SonographerError(f"domain seed {seed} must be in [0, 2^32)")
    rng = np.random.default_rng([int(seed), 0xD0A1])

    def u(key: str) -> float:
        lo, hi = DOMAIN_RANGES[key]
        return float(rng.uniform(lo, hi))

    f0 = u("center_frequency_mhz") * 1e6
    depth = float(np.clip(base.depth_m * u("depth_scale"), 0.030, 0.065))
    f_number = u("f_number")
    lam = base.speed_of_sound_m_s / f0
    dr = u("dynamic_range_db")
    gain = base.reference_db + u("tissue_grey_level") * dr / 255.0
    sliders = tuple(round(float(rng.uniform(*DOMAIN_RANGES["tgc_slider_db"])), 2) for _ in range(8))
    pitch = float(rng.choice([0.2e-3, 0.25e-3, 0.3e-3]))
    filt = u("speckle_filter") if rng.random() < 0.5 else 0.0
    pers = u("persistence") if rng.random() < 0.5 else 0.0
    scanner = replace(base.scanner, element_pitch_m=pitch, tgc_db=sliders, tgc_slope_error=u("tgc_slope_error"),
                      speckle_filter=filt, persistence=pers, heterogeneity_db=u("heterogeneity_db"),
                      heterogeneity_length_m=u("heterogeneity_length_mm") * 1e-3,
                      boundary_roughness_m=u("boundary_roughness_mm") * 1e-3, blood_echo_db=u("blood_echo_db"),
                      near_field_clutter_db=u("near_field_clutter_db"), reverberation_db=u("reverberation_db"),
                      edge_shadow_db=u("edge_shadow_db"), specular_gain=u("specular_gain"),
                      specular_angle_power=u("specular_angle_power"))
    return replace(base, name=f"{base.name}_domain_{int(seed)}", depth_m=depth, center_frequency_hz=f0,
                   fractional_bandwidth=u("fractional_bandwidth"), focus_m=u("focus_fraction_of_depth") * depth,
                   f_number=f_number, lateral_rayleigh_m=u("depth_of_field_scale") * 7 * lam * f_number ** 2,
                   elevation_focus_m=u("elevation_focus_mm") * 1e-3, elevation_f_number=u("elevation_f_number"),
                   dynamic_range_db=dr, gain_db=gain, scanner=scanner)
