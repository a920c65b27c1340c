"""Fast convolution-model B-mode simulator of a linear probe on a tissue phantom (pure numpy).

Model (Bamber & Dickinson 1980; COLE, Gao et al. 2009), per image, on the pixel grid of an
:class:`~sonographer.geometry.ImageGeometry` in the probe's imaging frame I:

1. **Scatterers belong to the phantom.**  The complex baseband scatterer field of a phantom is a
   3-D random field fixed in Ph: white complex Gaussian scatterers (density, bright clumps and seed
   from the phantom's :class:`~sonographer.imaging.phantoms.Texture`) on a fine lattice, already
   convolved with the part of the point-spread function (PSF) that does not depend on the probe's
   rotation about its beam: the axial pulse envelope along the beam (Gaussian, FWHM from frequency
   and bandwidth; the beam direction rounded to a 5 degree grid, one tile per bin, all from the same
   scatterers) and an isotropic Gaussian across the beam with the focal lateral width.  It is stored as
   a periodic tile (3.8 x 4.8 x 4.8 mm, 4 MB, small enough to stay in cache), rotated by a fixed oblique rotation so that image planes cut it
   at irrational angles and show no repeats.  A tissue point therefore gives the same speckle from
   every pose; a probe translated in its plane sees the same pattern shifted.
2. **Elevational beam profile.**  The image is the weighted sum of ``elevation_sheets`` parallel
   sheets of the field at offsets along y_I, with depth-dependent Gaussian weights, so the effective
   elevation profile has the preset's elevation FWHM (lens focus, widening away from it).
3. **Lateral beam widening** away from the transmit focus: an extra in-plane Gaussian blur of the
   complex field along x_I, per depth band.
4. **Echogenicity** of each tissue multiplies the field (anechoic fluid has none).
5. **Reflection and shadowing along scan lines** (image columns): at each tissue change the
   intensity reflection ``R = ((Z2 - Z1) / (Z2 + Z1))^2`` adds a specular echo (weighted by the
   angle between the interface normal and the beam) and the round-trip amplitude transmission
   ``1 - R`` multiplies everything beneath; air (outside the block) reflects all.
6. **Attenuation and TGC**: round-trip attenuation ``2 alpha f z`` (dB, alpha per tissue) integrated
   along each scan line, compensated by the preset's TGC slope; fluid attenuates little, so tissue
   under a vessel is brighter (posterior enhancement).
7. **Envelope and log compression**: envelope = modulus of the analytic (baseband) signal plus a
   fixed electronic noise floor; ``pixel = 255 / DR * (20 log10 env + gain - reference)``.
8. **Acoustic contact**: a scan line carries signal only where its element touches the phantom (face
   within ``contact_tolerance_m`` of the surface, over the block) and the contact force is positive;
   coupling grows with force up to ``full_coupling_force_N``.  A face pressed in by ``delta`` compresses
   the tissue beneath: tissue at undeformed depth d moves down by ``delta exp(-d / L)``, so the image
   shows compressed tissue instead of cutting it off, and the speckle deforms with it.

Units: SI inside; images are uint8 (rows, cols) with row 0 at the probe face.
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import scipy.fft
from scipy import ndimage

from sonographer.errors import SonographerError
from sonographer.geometry import ImageGeometry, rot_x, rot_y, rot_z
from sonographer.imaging.phantoms import Phantom, Texture, get_phantom
from sonographer.imaging.presets import FWHM_PER_SIGMA, Preset, get_preset


@dataclass(frozen=True)
class BModeConfig:
    """Numerical settings of the B-mode model (defaults suit 256 x 256 live images).

    Attributes:
        elevation_sheets: number of field sheets summed across the elevation beam.
        elevation_step_sigmas: sheet spacing in units of the field's horizontal correlation sigma.
        tile_shape: (nz, ny, nx) voxels of the periodic scatterer tile (powers of two).
        tile_spacing_m: (hz, hy, hx) voxel size of the tile, metres.
        contact_tolerance_m: a scan line is coupled while its element is at most this far above the
            surface, metres (default 3 mm: couplant gel bridges a gap of a few millimetres, so a face
            tilted in plane by up to about 9 degrees about its centre stays coupled; 0.3 mm is a dry
            contact on a stiff block, the coupling the one-phantom models were trained with).
        full_coupling_force_N: contact force at which coupling is complete, N (linear below).
        compression_length_m: decay length L of the tissue displacement under a pressing probe, m.
        max_penetration_m: deepest allowed face penetration below the surface, metres.
        specular_gain: specular echo amplitude per unit sqrt(R), relative to the speckle RMS of a
            0 dB tissue.
        specular_angle_power: the specular echo scales with cos(incidence)^power.
        noise_floor_db: electronic noise RMS relative to the speckle RMS of a 0 dB tissue, dB.
        beam_bin_deg: the scatterer tile's axial PSF follows the beam direction rounded to this grid
            (one tile per direction bin, built on first use, about 0.1 s; same scatterers in all).
        max_tiles: direction tiles kept per simulator (4 MB each), least recently used dropped.
    """

    elevation_sheets: int = 7
    elevation_step_sigmas: float = 1.5
    tile_shape: tuple[int, int, int] = (128, 64, 64)
    tile_spacing_m: tuple[float, float, float] = (30e-6, 75e-6, 75e-6)
    contact_tolerance_m: float = 3.0e-3
    full_coupling_force_N: float = 0.5
    compression_length_m: float = 0.015
    max_penetration_m: float = 0.012
    specular_gain: float = 150.0
    specular_angle_power: float = 4.0
    noise_floor_db: float = -65.0
    beam_bin_deg: float = 5.0
    max_tiles: int = 16


_TILE_ROTATION = rot_z(np.deg2rad(31.7)) @ rot_x(np.deg2rad(7.3)) @ rot_y(np.deg2rad(4.1))
"""R_TPh^T: tile axes in Ph.  Oblique so that planes cut the periodic tile at irrational angles."""


def speckle_sigmas_m(preset: Preset) -> tuple[float, float]:
    """(axial, horizontal) amplitude-PSF standard deviations baked into the scatterer tile, metres."""
    return preset.axial_fwhm_m() / FWHM_PER_SIGMA, preset.lateral_fwhm_m() / FWHM_PER_SIGMA


@lru_cache(maxsize=4)
def _white_spectrum(texture: Texture, seed: int, shape: tuple[int, int, int],
                    spacing_m: tuple[float, float, float]) -> np.ndarray:
    """FFT (complex64 (nz, ny, nx), read-only) of the phantom's white scatterer lattice (see scatterer_tile)."""
    hz, hy, hx = spacing_m
    rng = np.random.default_rng([int(texture.seed), int(seed), 0x5CA7])
    voxel_mm3 = hz * hy * hx * 1e9
    field = (rng.standard_normal(shape, dtype=np.float32)
             + 1j * rng.standard_normal(shape, dtype=np.float32)).astype(np.complex64)
    p_fine = min(1.0, texture.scatterer_density_per_mm3 * voxel_mm3)
    if p_fine < 1.0:
        field *= (rng.random(shape, dtype=np.float32) < p_fine).astype(np.float32)
    if texture.clump_fraction > 0.0 and texture.clump_density_per_mm3 > 0.0:
        p_clump = min(1.0, texture.clump_density_per_mm3 * voxel_mm3)
        field *= np.float32(np.sqrt((1.0 - texture.clump_fraction) / p_fine))
        idx = np.flatnonzero(rng.random(shape, dtype=np.float32) < p_clump)
        amp = np.sqrt(texture.clump_fraction / p_clump)
        field.reshape(-1)[idx] += (amp * np.exp(2j * np.pi * rng.random(idx.size))).astype(np.complex64)
    spectrum = scipy.fft.fftn(field, overwrite_x=True, workers=1).astype(np.complex64)
    spectrum.setflags(write=False)
    return spectrum


@lru_cache(maxsize=8)
def scatterer_tile(texture: Texture, seed: int, sigma_axial_m: float, sigma_horizontal_m: float,
                   shape: tuple[int, int, int], spacing_m: tuple[float, float, float],
                   beam_Ph: tuple[float, float, float] = (0.0, 0.0, -1.0)) -> np.ndarray:
    """The phantom's PSF-filtered complex scatterer field as a periodic tile.

    The white scatterer lattice (complex Gaussian amplitudes, Bernoulli-thinned to the texture's
    density, plus bright clumps) is the same for every beam direction; it is convolved with a
    Gaussian amplitude PSF of sigma ``sigma_axial_m`` along the beam direction ``beam_Ph`` and
    ``sigma_horizontal_m`` in the plane perpendicular to it (lateral and elevation).

    Args:
        texture: scatterer density, clumps and seed.
        seed: simulator seed, mixed with ``texture.seed``.
        sigma_axial_m: amplitude-PSF sigma along the beam (the pulse envelope), metres.
        sigma_horizontal_m: amplitude-PSF sigma across the beam, metres.
        shape: (nz, ny, nx) voxels, powers of two.
        spacing_m: (hz, hy, hx) voxel size, metres.
        beam_Ph: unit beam direction in Ph (default straight down).

    Returns:
        complex64 (nz, ny, nx) with mean |T|^2 = 1 (read-only).  Tile voxel (k, j, i) sits at
        ``R_PhT @ (i hx, j hy, k hz)`` in Ph (plus a seeded offset added by the simulator).
    """
    nz, ny, nx = shape
    hz, hy, hx = spacing_m
    d = np.asarray(beam_Ph, dtype=float)
    d /= np.linalg.norm(d)
    cov_Ph = sigma_horizontal_m ** 2 * np.eye(3) + (sigma_axial_m ** 2 - sigma_horizontal_m ** 2) * np.outer(d, d)
    R_PhT = _TILE_ROTATION
    cov_T = R_PhT.T @ cov_Ph @ R_PhT
    kz = 2 * np.pi * np.fft.fftfreq(nz, hz).astype(np.float32)
    ky = 2 * np.pi * np.fft.fftfreq(ny, hy).astype(np.float32)
    kx = 2 * np.pi * np.fft.fftfreq(nx, hx).astype(np.float32)
    K = (kx[None, None, :], ky[None, :, None], kz[:, None, None])
    quad = np.zeros(shape, dtype=np.float32)
    for a in range(3):
        for b in range(3):
            quad += np.float32(cov_T[a, b]) * (K[a] * K[b])
    spectrum = _white_spectrum(texture, seed, shape, spacing_m) * np.exp(-0.5 * quad)
    del quad
    tile = scipy.fft.ifftn(spectrum, overwrite_x=True, workers=1).astype(np.complex64)
    tile /= np.sqrt(np.mean(np.abs(tile) ** 2))
    tile.setflags(write=False)
    return tile


def beam_bin(ez_Ph: np.ndarray, step_deg: float) -> tuple[float, float, float]:
    """The beam direction ``ez_Ph`` (unit, pointing into the tissue) rounded to a grid of about
    ``step_deg`` degrees (tilt rings, azimuths spaced about ``step_deg`` along each ring); straight
    down within half a step.  Returns a unit vector as a tuple (a cache key)."""
    ez = np.asarray(ez_Ph, dtype=float)
    tilt = float(np.arccos(np.clip(-ez[2], -1.0, 1.0)))
    step = np.deg2rad(step_deg)
    k = int(round(tilt / step))
    if k == 0:
        return (0.0, 0.0, -1.0)
    t = k * step
    n_az = max(1, int(round(2 * np.pi * np.sin(t) / step)))
    az = np.arctan2(ez[1], ez[0])
    a = (round(az / (2 * np.pi / n_az)) % n_az) * (2 * np.pi / n_az)
    return (round(float(np.sin(t) * np.cos(a)), 12), round(float(np.sin(t) * np.sin(a)), 12),
            round(float(-np.cos(t)), 12))


def _check_transform(X: np.ndarray, name: str) -> np.ndarray:
    X = np.asarray(X, dtype=float)
    if X.shape != (4, 4) or not np.all(np.isfinite(X)):
        raise SonographerError(f"{name} must be a finite 4 x 4 transform, got shape {X.shape}")
    R = X[:3, :3]
    if np.abs(R.T @ R - np.eye(3)).max() > 1e-5 or np.linalg.det(R) < 0:
        raise SonographerError(f"{name} has a rotation part that is not a proper rotation")
    return X


class BModeSimulator:
    """B-mode images of one phantom through one preset, from probe poses in the phantom frame.

    Args:
        phantom: a :class:`Phantom` or a built-in phantom name.
        preset: a :class:`Preset` or a preset name ("vascular", "exvivo"); a preset with scanner
            settings (``scanner_vascular``, ...) is imaged by :mod:`sonographer.imaging.scanner` instead
            (``image`` and ``envelope2`` delegate to it; the legacy model runs otherwise).
        geometry: the image geometry; default ``preset.geometry(256, 256)``.
        seed: mixed into the phantom's scatterer seed (same seed, same images).
        gain_db: overrides the preset's gain.
        config: numerical settings.
    """

    def __init__(self, phantom: Phantom | str, preset: Preset | str = "vascular",
                 geometry: ImageGeometry | None = None, seed: int = 0, gain_db: float | None = None,
                 config: BModeConfig = BModeConfig()) -> None:
        self.phantom = get_phantom(phantom) if isinstance(phantom, str) else phantom
        self.preset = get_preset(preset, gain_db)
        self.geometry = geometry if geometry is not None else self.preset.geometry()
        if self.geometry.rows < 2 or self.geometry.cols < 2:
            raise SonographerError(f"image geometry needs at least 2 x 2 pixels, got "
                                   f"{self.geometry.rows} x {self.geometry.cols}")
        self.seed = int(seed)
        self.config = config
        nz, ny, nx = config.tile_shape
        for n in config.tile_shape:
            if n & (n - 1):
                raise SonographerError(f"tile_shape {config.tile_shape} must be powers of two")
        self._sigma_axial, self._sigma_h = speckle_sigmas_m(self.preset)
        self._tiles: OrderedDict[tuple[float, float, float], np.ndarray] = OrderedDict()
        self._tile_flat = self._tile_for((0.0, 0.0, -1.0))
        rng = np.random.default_rng([int(self.phantom.texture.seed), self.seed, 0x0FF5])
        self._tile_offset_Ph = rng.uniform(-1.0, 1.0, 3)
        self._shift_y = int(np.log2(nx))
        self._shift_z = int(np.log2(nx * ny))
        self._masks = np.array([(nx - 1), (ny - 1) << self._shift_y, (nz - 1) << self._shift_z], dtype=np.int32)
        self._shifts = np.array([0, self._shift_y, self._shift_z])
        self._tissue_tables()
        self._precompute_geometry()
        self._formation = None
        if self.preset.scanner is not None:   # opt-in scanner formation (sonographer.imaging.scanner)
            from sonographer.imaging.scanner import ScannerFormation

            self._formation = ScannerFormation(self)

    # ------------------------------------------------------------------------------ precomputation
    def _tile_for(self, beam: tuple[float, float, float]) -> np.ndarray:
        """Flat scatterer tile whose axial PSF runs along the binned beam direction ``beam``."""
        if beam in self._tiles:
            self._tiles.move_to_end(beam)
        else:
            cfg = self.config
            self._tiles[beam] = scatterer_tile(self.phantom.texture, self.seed, self._sigma_axial, self._sigma_h,
                                               tuple(cfg.tile_shape), tuple(cfg.tile_spacing_m), beam).reshape(-1)
            while len(self._tiles) > max(1, cfg.max_tiles):
                self._tiles.popitem(last=False)
        return self._tiles[beam]

    def _tissue_tables(self) -> None:
        tissues = self.phantom.tissues
        # Index len(tissues) is the couplant (gel film between a lifted face and the surface).
        self._couplant = len(tissues)
        echo = [0.0 if t.echogenicity_db is None else 10 ** (t.echogenicity_db / 20) for t in tissues]
        self._echo = np.array(echo + [0.0], dtype=np.float32)
        self._impedance = np.array([t.impedance_mrayl for t in tissues] + [1.50], dtype=np.float32)
        self._alpha = np.array([t.attenuation_db_cm_mhz for t in tissues] + [0.0], dtype=np.float32)

    def _precompute_geometry(self) -> None:
        g, p, cfg = self.geometry, self.preset, self.config
        self._x_c = ((np.arange(g.cols) + 0.5) * g.dx - g.width_m / 2)
        self._z_r = (np.arange(g.rows) + 0.5) * g.dz
        # Elevation sheets and their depth-dependent weights.
        n_sheets = max(1, int(cfg.elevation_sheets))
        step = cfg.elevation_step_sigmas * self._sigma_h
        self._e_j = (np.arange(n_sheets) - (n_sheets - 1) / 2) * step
        sigma_e = np.asarray(p.elevation_fwhm_m(self._z_r)) / FWHM_PER_SIGMA
        sigma_w = np.sqrt(np.maximum(sigma_e ** 2 - self._sigma_h ** 2, (0.25 * step) ** 2))
        w = np.exp(-0.5 * (self._e_j[:, None] / sigma_w[None, :]) ** 2)  # (sheets, rows)
        lag = self._e_j[:, None] - self._e_j[None, :]
        rho = np.exp(-lag ** 2 / (4 * self._sigma_h ** 2))
        norm = np.sqrt(np.einsum("jr,jk,kr->r", w, rho, w))
        self._w_jr = (w / norm[None, :]).astype(np.float32)[:, :, None]  # (sheets, rows, 1)
        # Lateral widening away from the focus: extra blur sigma per row, in pixels, in 0.25 px steps.
        sigma_lat = np.asarray(p.lateral_fwhm_m(self._z_r)) / FWHM_PER_SIGMA
        extra_px = np.sqrt(np.maximum(sigma_lat ** 2 - self._sigma_h ** 2, 0.0)) / g.dx
        self._lateral_bands = []
        q = np.round(extra_px * 4) / 4
        for value in np.unique(q):
            if value >= 0.3:
                self._lateral_bands.append((float(value), np.flatnonzero(q == value)))
        self._axial_sigma_px = self._sigma_axial / g.dz
        rng = np.random.default_rng([int(self.phantom.texture.seed), self.seed, 0x7015E])
        noise = rng.standard_normal((2, g.rows, g.cols))
        level = 10 ** (cfg.noise_floor_db / 20) / np.sqrt(2)
        self._noise2 = ((level * noise[0]) ** 2 + (level * noise[1]) ** 2).astype(np.float32)
        self._tgc_db = (2 * p.tgc_db_cm_mhz * p.center_frequency_hz * 1e-6 * self._z_r * 100).astype(np.float32)

    # ------------------------------------------------------------------------------------ checks
    def check_pose(self, X_PhI: np.ndarray) -> np.ndarray:
        """Validates a probe pose ``X_PhI`` (4, 4); raises SonographerError naming the problem."""
        X = _check_transform(X_PhI, "probe pose X_PhI")
        L, W, H = self.phantom.box_size_m
        p = X[:3, 3]
        if abs(p[0]) > L / 2 or abs(p[1]) > W / 2:
            raise SonographerError(
                f"probe pose outside phantom {self.phantom.name}: face centre at x = {p[0] * 1e3:.1f} mm, "
                f"y = {p[1] * 1e3:.1f} mm is off the {L * 1e3:.0f} x {W * 1e3:.0f} mm top surface")
        if -p[2] > min(self.config.max_penetration_m, H / 2):
            raise SonographerError(
                f"probe pose outside phantom {self.phantom.name}: face {-p[2] * 1e3:.1f} mm below the surface "
                f"(at most {min(self.config.max_penetration_m, H / 2) * 1e3:.0f} mm)")
        if X[2, 2] > -0.05:
            raise SonographerError(f"probe pose does not point into phantom {self.phantom.name}: the beam "
                                   f"axis z_I makes {np.degrees(np.arccos(np.clip(-X[2, 2], -1, 1))):.0f} deg "
                                   f"with the downward vertical")
        return X

    # ------------------------------------------------------------------------------------- model
    def _axial_offsets(self, X: np.ndarray) -> np.ndarray:
        """Distance along z_I from the face of the undeformed tissue shown in each row, metres (rows,)."""
        ez_z = X[2, 2]
        delta = max(0.0, -X[2, 3]) / max(-ez_z, 1e-3)
        z = self._z_r
        if delta <= 0.0:
            return z.copy()
        L = self.config.compression_length_m
        d = z + delta
        for _ in range(8):  # Newton on z = d - delta (1 - exp(-d / L)), monotonic for delta < L
            e = np.exp(-d / L)
            d -= (d - delta * (1 - e) - z) / (1 - delta / L * e)
        return d - delta

    def envelope(self, X_PhI: np.ndarray, contact_force_N: float = 5.0) -> np.ndarray:
        """Envelope after TGC and before log compression, float32 (rows, cols), RMS 1 in 0 dB tissue.

        Args:
            X_PhI: probe pose (4, 4), metres, in the phantom frame.
            contact_force_N: probe contact force along z_I, N (0 or less: no contact, no signal).
        """
        return np.sqrt(self.envelope2(X_PhI, contact_force_N))

    def _coupled_columns(self, X: np.ndarray) -> np.ndarray:
        """Per scan line (cols,) whether its element is on the block within the coupling tolerance."""
        p_face, ex = X[:3, 3], X[:3, 0]
        L, W, _ = self.phantom.box_size_m
        elems = p_face[None, :] + self._x_c[:, None] * ex[None, :]
        on_block = (np.abs(elems[:, 0]) <= L / 2) & (np.abs(elems[:, 1]) <= W / 2)
        return on_block & (elems[:, 2] <= self.config.contact_tolerance_m)

    def _plane_points(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The image plane's points as row offsets ``P_r`` (rows, 3) plus column offsets ``P_c`` (cols, 3),
        metres in Ph, in the undeformed tissue (the compression of :meth:`_axial_offsets` undone)."""
        p_face, ex, ez = X[:3, 3], X[:3, 0], X[:3, 2]
        return p_face[None, :] + self._axial_offsets(X)[:, None] * ez[None, :], self._x_c[:, None] * ex[None, :]

    def _labels(self, X: np.ndarray, P_r: np.ndarray, P_c: np.ndarray, coupled: np.ndarray) -> np.ndarray:
        """Tissue labels (rows, cols) at the plane's points; pixels above the surface under a coupled
        element hold the couplant."""
        labels = self.phantom.labels_grid(P_r, P_c)
        if P_r[:, 2].max() + np.abs(self._x_c).max() * abs(X[2, 0]) > 0.0:   # some pixels above the surface
            above = (P_r[:, 2, None] + P_c[None, :, 2]) > 0.0
            labels[above & coupled[None, :]] = self._couplant
        return labels

    def tissue_labels(self, X_PhI: np.ndarray) -> np.ndarray:
        """Tissue index (uint8 (rows, cols), into ``phantom.tissues``) at each pixel's point in the centre of
        the elevation beam, for probe pose ``X_PhI`` (4, 4, metres, in Ph): which anatomy the image shows,
        with the same tissue compression as :meth:`image` (0 outside the block)."""
        X = self.check_pose(X_PhI)
        P_r, P_c = self._plane_points(X)
        return self._labels(X, P_r, P_c, self._coupled_columns(X))

    def envelope2(self, X_PhI: np.ndarray, contact_force_N: float = 5.0) -> np.ndarray:
        """Squared envelope (intensity), float32 (rows, cols); see :meth:`envelope`."""
        if self._formation is not None:
            return self._formation.envelope2(X_PhI, contact_force_N)
        X = self.check_pose(X_PhI)
        cfg = self.config
        ey, ez = X[:3, 1], X[:3, 2]
        coupled = self._coupled_columns(X)   # acoustic contact, per scan line
        coupling = float(np.clip(contact_force_N / cfg.full_coupling_force_N, 0.0, 1.0))
        if coupling <= 0.0 or not coupled.any():
            return self._noise2.copy()
        P_r, P_c = self._plane_points(X)
        labels = self._labels(X, P_r, P_c, coupled)
        self._tile_flat = self._tile_for(beam_bin(ez, cfg.beam_bin_deg))
        field = self._speckle(P_r, P_c, ey)
        field *= self._echo[labels]
        loss_db, spec = self._losses_and_echoes(labels)
        field += spec
        self._blur(field)
        if self.preset.sidelobe_power > 0:
            field += self._sidelobe_clutter(field, P_r, P_c, ey)
        # Round-trip attenuation and transmission losses accumulate down each scan line; TGC undoes
        # the nominal attenuation.  gain2 is the squared amplitude gain.
        total_db = np.cumsum(loss_db, axis=0)
        np.subtract(self._tgc_db[:, None], total_db, out=total_db)
        gain2 = np.exp(total_db * np.float32(np.log(10.0) / 10.0))
        gain2 *= (coupled * np.float32(coupling ** 2))[None, :]
        env2 = field.real ** 2
        env2 += field.imag ** 2
        env2 *= gain2
        env2 += self._noise2
        return env2

    def _speckle(self, P_r: np.ndarray, P_c: np.ndarray, ey: np.ndarray) -> np.ndarray:
        """Sum over elevation sheets of the phantom's scatterer field, complex64 (rows, cols).

        The sample points are ``P_r[r] + P_c[c] + e_j ey``; their tile indices are rounded separately
        for the row part and the (sheet, column) part (an error of at most one voxel) so that each
        sheet costs a few integer operations per pixel and one gather.
        """
        hz, hy, hx = self.config.tile_spacing_m
        inv_h = np.array([1 / hx, 1 / hy, 1 / hz])
        R_TPh = _TILE_ROTATION.T
        u_r = ((P_r - self._tile_offset_Ph) @ R_TPh.T) * inv_h                          # (rows, 3)
        Q = P_c[None, :, :] + self._e_j[:, None, None] * ey[None, None, :]               # (sheets, cols, 3)
        u_q = (Q @ R_TPh.T) * inv_h
        i_r = np.rint(u_r).astype(np.int32) << self._shifts[None, :].astype(np.int32)
        i_q = np.rint(u_q).astype(np.int32) << self._shifts[None, None, :].astype(np.int32)
        rows, cols = P_r.shape[0], P_c.shape[0]
        out = np.zeros((rows, cols), dtype=np.complex64)
        out_f = out.view(np.float32)
        sheet = np.empty((rows, cols), dtype=np.complex64)
        sheet_f = sheet.view(np.float32)
        lin = np.empty((rows, cols), dtype=np.int64)
        ix = np.empty((rows, cols), dtype=np.int32)
        tmp = np.empty((rows, cols), dtype=np.int32)
        m = self._masks
        for j in range(self._e_j.size):
            np.add(i_r[:, 0, None], i_q[j, None, :, 0], out=ix)
            np.bitwise_and(ix, m[0], out=ix)
            np.add(i_r[:, 1, None], i_q[j, None, :, 1], out=tmp)
            np.bitwise_and(tmp, m[1], out=tmp)
            np.bitwise_or(ix, tmp, out=ix)
            np.add(i_r[:, 2, None], i_q[j, None, :, 2], out=tmp)
            np.bitwise_and(tmp, m[2], out=tmp)
            np.bitwise_or(ix, tmp, out=lin)
            np.take(self._tile_flat, lin, out=sheet)
            sheet_f *= self._w_jr[j]
            out_f += sheet_f
        return out

    def _sidelobe_clutter(self, field: np.ndarray, P_r: np.ndarray, P_c: np.ndarray,
                          ey: np.ndarray) -> np.ndarray:
        """Echoes received through the lateral side lobes: complex64 (rows, cols).

        The local echo intensity |field|^2 is convolved along each row with the side-lobe tail
        ``K(x) = (1 / a) (a / (pi x))^p`` for |x| >= a (a = lambda F#, the first null); the clutter is
        an independent speckle (the phantom's field 3 mm away) with that intensity.  The tail of a
        sinc^2 beam (p = 2) holds 2 / pi^2 = 20 % of the main lobe's energy.
        """
        from scipy.signal import fftconvolve

        g, p = self.geometry, self.preset
        a = p.wavelength_m * p.f_number
        lag = np.arange(-(g.cols - 1), g.cols) * g.dx
        kernel = np.zeros(lag.size)
        far = np.abs(lag) >= a
        kernel[far] = (a / (np.pi * np.abs(lag[far]))) ** p.sidelobe_power * g.dx / a
        intensity = field.real ** 2 + field.imag ** 2
        clutter2 = fftconvolve(intensity, kernel[None, :].astype(np.float32), mode="same", axes=1)
        other = self._speckle(P_r + np.array([0.0031, 0.0027, 0.0]), P_c, ey)
        other *= np.sqrt(np.maximum(clutter2, 0.0)).astype(np.float32)
        return other

    def _losses_and_echoes(self, labels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Per-pixel round-trip loss (dB, attenuation of the row plus transmission loss of an interface
        entered at that row) and the specular echoes before that loss, float32 (rows, cols) each.

        An interface between rows r - 1 and r with intensity reflection R sends back an echo of
        amplitude ``specular_gain sqrt(R) cos(incidence)^power`` and passes ``1 - R`` of the amplitude
        (round trip) to everything beneath.  The echo is stored divided by ``1 - R`` so that the
        accumulated loss down to row r, which includes that interface, leaves it as it was.
        """
        g, p = self.geometry, self.preset
        loss_db = self._alpha[labels]
        loss_db *= np.float32(2 * p.center_frequency_hz * 1e-6 * g.dz * 100)
        Z = self._impedance[labels]
        Z_prev = np.empty_like(Z)
        Z_prev[0] = self._impedance[self._couplant]  # the probe face couples through gel
        Z_prev[1:] = Z[:-1]
        spec = np.zeros_like(Z)
        rr, cc = np.nonzero(Z != Z_prev)
        if rr.size:
            z1, z2 = Z_prev[rr, cc], Z[rr, cc]
            refl = ((z2 - z1) / (z2 + z1)) ** 2
            keep = refl > 1e-7
            rr, cc, refl = rr[keep], cc[keep], refl[keep]
            trans = np.maximum(1.0 - refl, 1e-7)
            loss_db[rr, cc] -= np.float32(20.0) * np.log10(trans)
            # Interface normal from a 3 x 3 smoothed impedance map; weight cos(incidence)^power.
            Zs = ndimage.uniform_filter(Z, size=3, mode="nearest")
            up, down = np.maximum(rr - 1, 0), np.minimum(rr + 1, Z.shape[0] - 1)
            left, right = np.maximum(cc - 1, 0), np.minimum(cc + 1, Z.shape[1] - 1)
            dzz = (Zs[down, cc] - Zs[up, cc]) / np.float32(g.dz)
            dxx = (Zs[rr, right] - Zs[rr, left]) / np.float32(g.dx)
            cos2 = dzz * dzz / np.maximum(dzz * dzz + dxx * dxx, np.float32(1e-20))
            weight = np.power(cos2, np.float32(self.config.specular_angle_power / 2))
            spec[rr, cc] = np.float32(self.config.specular_gain) * np.sqrt(refl) * weight / trans
            if self._axial_sigma_px > 0.5:  # resolve the pulse on fine grids (peak-normalised)
                spec = ndimage.gaussian_filter1d(spec, self._axial_sigma_px, axis=0, mode="constant")
                spec *= np.float32(np.sqrt(2 * np.pi) * self._axial_sigma_px)
        return loss_db, spec

    def _blur(self, field: np.ndarray) -> None:
        """Lateral widening away from the focus: extra Gaussian blur along columns, in place."""
        if not self._lateral_bands:
            return
        pair = field.view(np.float32).reshape(field.shape[0], field.shape[1], 2)
        for sigma_px, rows in self._lateral_bands:
            lo, hi = rows[0], rows[-1] + 1
            if hi - lo == rows.size:
                pair[lo:hi] = ndimage.gaussian_filter1d(pair[lo:hi], sigma_px, axis=1, mode="nearest")
            else:
                pair[rows] = ndimage.gaussian_filter1d(pair[rows], sigma_px, axis=1, mode="nearest")

    # ------------------------------------------------------------------------------------ output
    def compress(self, envelope: np.ndarray, gain_db: float | None = None) -> np.ndarray:
        """Log compression of an envelope to uint8: ``255 / DR * (20 log10 env + gain - reference)``."""
        env = np.asarray(envelope, dtype=np.float32)
        return self.compress_intensity(env * env, gain_db)

    def image(self, X_PhI: np.ndarray, contact_force_N: float = 5.0) -> np.ndarray:
        """B-mode image, uint8 (rows, cols), for probe pose ``X_PhI`` (4, 4, metres) and contact force (N)."""
        if self._formation is not None:
            return self._formation.image(X_PhI, contact_force_N)
        return self.compress_intensity(self.envelope2(X_PhI, contact_force_N))

    def compress_intensity(self, envelope2: np.ndarray, gain_db: float | None = None) -> np.ndarray:
        """:meth:`compress` of a squared envelope (saves a square root)."""
        p = self.preset
        gain = p.gain_db if gain_db is None else float(gain_db)
        db = np.float32(10.0) * np.log10(np.maximum(envelope2, np.float32(1e-24)))
        db += np.float32(gain - p.reference_db)
        db *= np.float32(255.0 / p.dynamic_range_db)
        return np.clip(db, 0.0, 255.0).astype(np.uint8)

    def elevation_correlation(self, shift_m: float) -> np.ndarray:
        """Model prediction of the complex-field correlation per row (rows,) between two images whose
        poses differ by ``shift_m`` along y_I (elevation), in homogeneous tissue.

        With sheet weights w_j and the field's horizontal correlation exp(-d^2 / (4 sigma_h^2)),
        ``rho(d) = sum_jk w_j w_k exp(-(e_j - e_k - d)^2 / (4 sigma_h^2))``; the intensity correlation
        coefficient of fully developed speckle is ``|rho|^2``.
        """
        w = self._w_jr[:, :, 0].astype(float)
        lag = self._e_j[:, None] - self._e_j[None, :] - float(shift_m)
        rho = np.exp(-lag ** 2 / (4 * self._sigma_h ** 2))
        return np.einsum("jr,jk,kr->r", w, rho, w)

    def X_PhImage(self, X_PhI: np.ndarray) -> np.ndarray:
        """Pixel (col, row, 0, 1) -> Ph transform (4, 4), metres, of the image taken at ``X_PhI``."""
        return np.asarray(X_PhI, dtype=float) @ self.geometry.X_IImage()
