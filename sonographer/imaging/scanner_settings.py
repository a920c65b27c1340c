"""Settings of the scanner image formation (the opt-in alternative to the legacy pixel-grid model).

A :class:`~sonographer.imaging.presets.Preset` whose ``scanner`` field holds a :class:`ScannerSettings`
is imaged the way a scanner forms its picture (:mod:`sonographer.imaging.scanner`): envelope on an
acoustic grid of scan lines and depth samples, artifacts and tissue structure on that grid, then scan
conversion to the display size by area-correct resampling.  A preset with ``scanner=None`` (the
built-in ``vascular`` and ``exvivo``) keeps the legacy model and its images bit for bit.

Units: SI; dB where named.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class ScannerSettings:
    """Scanner-formation settings of a preset (frozen, hashable).

    Attributes:
        element_pitch_m: element pitch of the array; one scan line per element, metres.
        lines_per_element: scan lines per element pitch (2: lines also between elements; with one line
            per element the scan converter's interpolation widens the lateral speckle by about 24 %
            against pymust's finely beamformed image at 128 x 128, with two by 4 %).
        axial_samples_per_resolution: acoustic samples per ``c / (2 B f0)`` (the complex envelope's
            Nyquist spacing); 1 samples exactly at it, more is finer.
        elevation_sheets: speckle sheets across the elevation slice (each with its own tissue labels,
            so thin structures are partial-volumed).
        elevation_step_sigmas: sheet spacing, in units of the scatterer tile's horizontal sigma.
        specular_gain: specular echo amplitude per unit sqrt(R) relative to the speckle RMS of 0 dB tissue.
        specular_angle_power: specular echo ~ cos(incidence)^power (bright only near normal incidence).
        blood_echo_db: echogenicity given to anechoic fluid (blood, water-filled lumens), dB (-30 to -40).
        near_field_clutter_db: clutter level at the probe face relative to 0 dB tissue, dB.
        near_field_clutter_length_m: depth over which the clutter falls by 1/e in amplitude, metres.
        reverberation_db: level of the first reverberation copy of the echo band just under the face, dB.
        reverberation_depth_m: depth of the reverberating layer (the copies repeat at its multiples), m.
        edge_shadow_db: extra round-trip loss of a line that meets a boundary at grazing incidence
            (refraction at the lateral edges of round structures), dB.
        edge_shadow_cos: incidence cosine below which the edge shadow starts (full at 0).
        tgc_db: user TGC: slider gains (dB) at evenly spaced depths from the face to the bottom,
            interpolated linearly (8 pots on a typical console).
        tgc_slope_error: fractional mismatch of the default TGC slope (0.1 over-compensates by 10 %).
        edge_contact_m: width lost at each end of the footprint at zero force (partial contact: less as
            the force reaches ``edge_contact_force_N``), metres.
        edge_contact_force_N: force at which the footprint's ends are fully coupled, N.
        heterogeneity_db: RMS of the smooth scatterer-density modulation (fixed in the phantom), dB.
        heterogeneity_length_m: correlation length of that modulation, metres.
        boundary_roughness_m: RMS displacement of tissue boundaries (small irregularities), metres.
        organ_structure: kidney pyramids and sinus fat, heart fibre texture (True) or plain organs.
        speckle_filter: strength of the edge-preserving speckle-reduction filter, 0 (off) to 1.
        persistence: frame persistence ``a`` of ``y <- a y + (1 - a) x`` (0 off, below 1).
        noise_floor_db: electronic noise RMS relative to 0 dB tissue, dB.
    """

    element_pitch_m: float = 0.3e-3
    lines_per_element: int = 2
    axial_samples_per_resolution: float = 1.0
    elevation_sheets: int = 3
    elevation_step_sigmas: float = 2.5
    specular_gain: float = 220.0
    specular_angle_power: float = 6.0
    blood_echo_db: float = -35.0
    near_field_clutter_db: float = -14.0
    near_field_clutter_length_m: float = 0.004
    reverberation_db: float = -24.0
    reverberation_depth_m: float = 0.0025
    edge_shadow_db: float = 12.0
    edge_shadow_cos: float = 0.7
    tgc_db: tuple[float, ...] = (0.0, -1.0, -1.0, 0.0, 1.0, 1.5, 2.0, 2.5)
    tgc_slope_error: float = -0.08
    edge_contact_m: float = 1.2e-3
    edge_contact_force_N: float = 3.0
    heterogeneity_db: float = 1.5
    heterogeneity_length_m: float = 0.003
    boundary_roughness_m: float = 0.15e-3
    organ_structure: bool = True
    speckle_filter: float = 0.0
    persistence: float = 0.0
    noise_floor_db: float = -65.0
