"""Scanner image formation: envelope on the acoustic grid, artifacts, then scan conversion.

Selected by a preset with scanner settings (``Preset.scanner``, e.g. ``scanner_vascular``); the
legacy formation of :mod:`sonographer.imaging.bmode` (envelope straight on the display pixels) stays
the default and its images are unchanged.  Per image:

1. **Acoustic grid.**  Two scan lines per element pitch across the footprint, depth samples every
   ``c / (2 B f0)`` (the complex envelope's Nyquist spacing; 0.13 mm at 7.6 MHz, B = 0.77) or finer.
2. **Speckle and partial volume.**  The phantom's scatterer tile (the same field as the legacy model,
   fixed in Ph) is gathered on ``elevation_sheets`` sheets across the elevation slice; each sheet is
   weighted by the depth-dependent elevation profile and by the echogenicity of the tissue *on that
   sheet*, so a structure thinner than the slice is partial-volumed.  Tile indices are packed with
   guard bits so that the periodic wrap of three axes costs one add and one mask per sample.
3. **Tissue structure** (:mod:`sonographer.imaging.tissue_structure`): smooth scatterer-density
   heterogeneity and boundary irregularities fixed in Ph, kidney pyramids and sinus fat, heart fibre
   texture; anechoic fluid gets faint blood echoes (``blood_echo_db``).
4. **Beam.**  Lateral resolution follows the transmit focus (extra blur away from it, per depth
   band); elevation follows the lens focus (sheet weights).
5. **Interfaces along each line.**  Specular echoes ``~ sqrt(R) cos(incidence)^n`` (bright only near
   normal incidence), transmission loss ``1 - R`` and attenuation accumulated down the line
   (shadowing, posterior enhancement under fluid), and an edge-shadow loss where a line meets a
   boundary near grazing incidence (refraction at the flanks of round structures).
6. **TGC** from the preset's slope with a default mismatch (``tgc_slope_error``) plus the user's slider
   curve; reverberation copies of the layer under the face and near-field clutter decaying with depth;
   partial contact loss at the footprint's ends at low force; electronic noise.
7. **Scan conversion** of the envelope amplitude to rows x cols by area-correct resampling
   (:mod:`sonographer.imaging.scan_conversion`), then log compression (the preset's gain and dynamic
   range), optional speckle-reduction filter and frame persistence.

Units: SI inside; display images uint8 (rows, cols), row 0 at the probe face.
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import replace

import numpy as np
from scipy import ndimage

from sonographer.geometry import ImageGeometry
from sonographer.imaging import artifacts
from sonographer.imaging.bmode import _TILE_ROTATION, BModeConfig, BModeSimulator, beam_bin
from sonographer.imaging.phantoms import Phantom
from sonographer.imaging.presets import Preset
from sonographer.imaging.scan_conversion import ScanConverter
from sonographer.imaging.scanner_settings import ScannerSettings
from sonographer.imaging.tissue_structure import SmoothField, organ_structure_db


def acoustic_geometry(preset: Preset, settings: ScannerSettings, width_m: float) -> ImageGeometry:
    """The acoustic grid of ``preset``: ``lines_per_element`` lines per element pitch across ``width_m``, depth samples
    every ``c / (2 B f0) / axial_samples_per_resolution`` (rows = samples, cols = lines)."""
    lines = max(2, int(round(width_m / settings.element_pitch_m * max(1, int(settings.lines_per_element)))))
    step = preset.speed_of_sound_m_s / (2 * preset.fractional_bandwidth * preset.center_frequency_hz)
    step /= max(settings.axial_samples_per_resolution, 1e-3)
    samples = max(2, int(np.ceil(preset.depth_m / step)))
    return ImageGeometry(width_m=width_m, depth_m=preset.depth_m, rows=samples, cols=lines)


class AcousticGridSimulator(BModeSimulator):
    """The scanner chain on the acoustic grid (rows = depth samples, cols = scan lines).

    Args:
        phantom: the phantom.
        preset: the preset's acoustics (its ``scanner`` field is ignored; pass ``settings``).
        settings: scanner settings.
        geometry: the acoustic grid (:func:`acoustic_geometry`).
        seed: speckle seed (as :class:`BModeSimulator`).
        config: numerical settings; the elevation sheets, specular and noise settings come from
            ``settings``.
    """

    CLUTTER_OFFSET_M = np.array([0.0031, 0.0027, 0.0])
    """Where near-field clutter takes its independent speckle from: the field this far away (Ph), m."""

    OFF_SHEET_STEP = 3
    """Off-centre elevation sheets evaluate their tissue labels every this many depth samples."""

    MAX_PADDED_TILES = 4
    """Guard-bit padded copies of direction tiles kept (16 MB each, 4 MB of it touched)."""

    def __init__(self, phantom: Phantom, preset: Preset, settings: ScannerSettings, geometry: ImageGeometry,
                 seed: int = 0, config: BModeConfig = BModeConfig()) -> None:
        config = replace(config, elevation_sheets=settings.elevation_sheets,
                         elevation_step_sigmas=settings.elevation_step_sigmas,
                         specular_gain=settings.specular_gain, specular_angle_power=settings.specular_angle_power,
                         noise_floor_db=settings.noise_floor_db)
        super().__init__(phantom, replace(preset, scanner=None), geometry=geometry, seed=seed, config=config)
        self.settings = settings
        s = settings
        blood = np.float32(10 ** (s.blood_echo_db / 20))
        self._echo_scanner = np.array([blood if (t.echogenicity_db is None and t.name != "air") else e
                                       for t, e in zip(self.phantom.tissues, self._echo[:-1])] + [0.0],
                                      dtype=np.float32)
        nz, ny, nx = config.tile_shape
        bx, by = int(np.log2(nx)), int(np.log2(ny))
        self._pack_shifts = (0, bx + 1, bx + by + 2)
        self._pack_masks = (nx - 1, ny - 1, nz - 1)
        self._pack_mask = np.int32((nx - 1) | ((ny - 1) << (bx + 1)) | ((nz - 1) << (bx + by + 2)))
        self._padded: OrderedDict[tuple[float, float, float], np.ndarray] = OrderedDict()
        self._smooth = SmoothField(self.phantom.texture.seed * 7919 + self.seed, s.heterogeneity_length_m)
        z = self._z_r
        self._tgc_scanner_db = (self._tgc_db * np.float32(1.0 + s.tgc_slope_error)
                                + artifacts.tgc_curve_db(z, self.geometry.depth_m, s.tgc_db)).astype(np.float32)
        # A wider beam spreads its energy, it does not lose it: undo the RMS drop of the extra blur.
        sigma_h = self._sigma_h
        for sigma_px, band in self._lateral_bands:
            sigma_t = np.hypot(sigma_h, sigma_px * self.geometry.dx)
            self._tgc_scanner_db[band] += np.float32(10 * np.log10(sigma_t / sigma_h))
        clutter = artifacts.near_field_amplitude(z, s.near_field_clutter_db, s.near_field_clutter_length_m)
        self._clutter_rows = int(np.count_nonzero(clutter > 10 ** (-45 / 20)))
        self._clutter2 = (clutter[:self._clutter_rows] ** 2)[:, None].astype(np.float32)
        self._reverb_samples = max(1, int(round(s.reverberation_depth_m / self.geometry.dz)))
        self._rough_samples = s.boundary_roughness_m / self.geometry.dz
        self._edge_lines = int(round(s.edge_contact_m / self.geometry.dx))
        self._normal_rows = max(1, int(round(self.geometry.dx / self.geometry.dz)))

    # ------------------------------------------------------------------------------------ speckle
    def _padded_tile(self, beam: tuple[float, float, float]) -> np.ndarray:
        """The direction tile laid out with a guard bit above each packed axis (complex64, flat)."""
        if beam in self._padded:
            self._padded.move_to_end(beam)
            return self._padded[beam]
        nz, ny, nx = self.config.tile_shape
        padded = np.zeros((nz, 2 * ny, 2 * nx), dtype=np.complex64)
        padded[:, :ny, :nx] = self._tile_for(beam).reshape(nz, ny, nx)
        self._padded[beam] = padded.reshape(-1)
        while len(self._padded) > self.MAX_PADDED_TILES:
            self._padded.popitem(last=False)
        return self._padded[beam]

    def _pack(self, u: np.ndarray) -> np.ndarray:
        """Packed tile indices (int32 (...)) of tile coordinates ``u`` (..., 3) in voxels (x, y, z)."""
        i = np.rint(u).astype(np.int32)
        out = np.zeros(i.shape[:-1], dtype=np.int32)
        for a in range(3):
            out |= (i[..., a] & self._pack_masks[a]) << self._pack_shifts[a]
        return out

    def _tile_coordinates(self, P_r: np.ndarray, P_c: np.ndarray, ey: np.ndarray):
        """Packed row part (rows,) and (sheet, line) part (sheets, lines) of the tile indices."""
        hz, hy, hx = self.config.tile_spacing_m
        inv_h = np.array([1 / hx, 1 / hy, 1 / hz])
        R_TPh = _TILE_ROTATION.T
        u_r = ((P_r - self._tile_offset_Ph) @ R_TPh.T) * inv_h
        Q = P_c[None, :, :] + self._e_j[:, None, None] * ey[None, None, :]
        return self._pack(u_r), self._pack((Q @ R_TPh.T) * inv_h)

    def _gather(self, tile: np.ndarray, pr: np.ndarray, pq: np.ndarray, out: np.ndarray,
                lin: np.ndarray) -> np.ndarray:
        """Tile values complex64 at packed indices ``pr[:, None] + pq[None, :]`` into ``out``."""
        np.add(pr[:, None], pq[None, :], out=lin)
        np.bitwise_and(lin, self._pack_mask, out=lin)
        return np.take(tile, lin, out=out)

    # ----------------------------------------------------------------------------------- tissues
    def _warp_index(self, shift: np.ndarray) -> np.ndarray:
        """Flat indices (int32 (rows, lines)) that displace an acoustic image along its lines by ``shift``
        samples (int (rows, lines)): the rough boundaries."""
        rows, lines = shift.shape
        r = np.clip(np.arange(rows, dtype=np.int32)[:, None] + shift, 0, rows - 1)
        r *= np.int32(lines)
        r += np.arange(lines, dtype=np.int32)[None, :]
        return r

    def _scanner_losses(self, labels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Per-sample round-trip loss (dB) and specular echo amplitude (before that loss), (rows, lines).

        As the legacy model (an interface with intensity reflection R echoes ``specular_gain sqrt(R)
        cos^n`` and passes ``1 - R`` round trip), plus the edge shadow: an interface met at incidence
        cosine below ``edge_shadow_cos`` (not the couplant or air) costs up to ``edge_shadow_db`` more
        to everything beneath it on that line.
        """
        g, p, s = self.geometry, self.preset, self.settings
        loss_db = self._alpha[labels]
        loss_db *= np.float32(2 * p.center_frequency_hz * 1e-6 * g.dz * 100)
        Z = self._impedance[labels]
        Z_prev = np.empty_like(Z)
        Z_prev[0] = self._impedance[self._couplant]
        Z_prev[1:] = Z[:-1]
        spec = np.zeros_like(Z)
        rr, cc = np.nonzero(Z != Z_prev)
        if rr.size == 0:
            return loss_db, spec
        z1, z2 = Z_prev[rr, cc], Z[rr, cc]
        refl = ((z2 - z1) / (z2 + z1)) ** 2
        keep = refl > 1e-7
        rr, cc, refl, z1, z2 = rr[keep], cc[keep], refl[keep], z1[keep], z2[keep]
        trans = np.maximum(1.0 - refl, 1e-7)
        loss_db[rr, cc] -= np.float32(20.0) * np.log10(trans)
        # Interface normal from the impedance map smoothed over about one line spacing in both directions
        # (the acoustic grid's samples are finer than its lines).
        h = self._normal_rows
        Zs = ndimage.uniform_filter(Z, size=(2 * h + 1, 3), mode="nearest")
        up, down = np.maximum(rr - h, 0), np.minimum(rr + h, Z.shape[0] - 1)
        left, right = np.maximum(cc - 1, 0), np.minimum(cc + 1, Z.shape[1] - 1)
        dzz = (Zs[down, cc] - Zs[up, cc]) / np.float32(h * g.dz)
        dxx = (Zs[rr, right] - Zs[rr, left]) / np.float32(g.dx)
        cos2 = dzz * dzz / np.maximum(dzz * dzz + dxx * dxx, np.float32(1e-20))
        weight = np.power(cos2, np.float32(s.specular_angle_power / 2))
        spec[rr, cc] = np.float32(s.specular_gain) * np.sqrt(refl) * weight / trans
        # Tissue-tissue interfaces with a defined normal, below the face (not air, the couplant film or a
        # hard reflector).
        soft = ((refl < 0.3) & (np.minimum(z1, z2) > 0.5) & (rr > 0)
                & (dzz * dzz + dxx * dxx > np.float32(1e-12) * np.maximum(dzz * dzz, 1.0)))
        cos = np.sqrt(cos2)
        edge = soft & (cos < s.edge_shadow_cos)
        if edge.any():
            # Refraction bends the beam's edge over about one beam width: spread over neighbouring lines.
            edge_db = np.zeros_like(loss_db)
            edge_db[rr[edge], cc[edge]] = np.float32(s.edge_shadow_db) * (1.0 - cos[edge] / np.float32(s.edge_shadow_cos))
            loss_db += ndimage.maximum_filter1d(edge_db, size=3, axis=1, mode="constant")
        return loss_db, spec

    # ------------------------------------------------------------------------------------- chain
    def acoustic_intensity(self, X_PhI: np.ndarray, contact_force_N: float = 5.0) -> np.ndarray:
        """Squared envelope on the acoustic grid after TGC, float32 (samples, lines); 0 dB tissue ~ 1."""
        X = self.check_pose(X_PhI)
        cfg, s = self.config, self.settings
        ey, ez = X[:3, 1], X[:3, 2]
        coupled = self._coupled_columns(X)
        coupling = float(np.clip(contact_force_N / cfg.full_coupling_force_N, 0.0, 1.0))
        coupled = artifacts.edge_contact_lines(coupled, contact_force_N, self._edge_lines, s.edge_contact_force_N)
        if coupling <= 0.0 or not coupled.any():
            return self._noise2.copy()
        P_r, P_c = self._plane_points(X)
        smooth = self._smooth.sample(P_r, P_c)                       # (2, rows, lines)
        warp = self._warp_index(np.rint(smooth[1] * np.float32(self._rough_samples)).astype(np.int32))
        labels = np.take(self._labels(X, P_r, P_c, coupled), warp)
        mod_db = smooth[0] * np.float32(s.heterogeneity_db)
        if s.organ_structure:
            extra = organ_structure_db(self.phantom, P_r, P_c, labels, smooth[0])
            if extra is not None:
                mod_db += extra
        modulation = np.power(np.float32(10.0), mod_db * np.float32(1 / 20))
        pr, pq = self._tile_coordinates(P_r, P_c, ey)
        tile = self._padded_tile(beam_bin(ez, cfg.beam_bin_deg))
        rows, lines = labels.shape
        field = np.zeros((rows, lines), dtype=np.complex64)
        sheet = np.empty((rows, lines), dtype=np.complex64)
        lin = np.empty((rows, lines), dtype=np.int32)
        centre = (self._e_j.size - 1) // 2
        for j in range(self._e_j.size):
            if j == centre or abs(self._e_j[j]) < 1e-12:
                lab = labels
            else:
                # Off-centre sheets: labels every OFF_SHEET_STEP samples (their weight is the smaller).
                k = self.OFF_SHEET_STEP
                coarse = self._labels(X, (P_r + self._e_j[j] * ey[None, :])[::k], P_c, coupled)
                lab = np.take(np.repeat(coarse, k, axis=0)[:rows], warp)
            weight = self._echo_scanner[lab]
            weight *= self._w_jr[j]
            self._gather(tile, pr, pq[j], sheet, lin)
            sheet *= weight
            field += sheet
        field *= modulation
        loss_db, spec = self._scanner_losses(labels)
        field += spec
        self._blur(field)
        if self.preset.sidelobe_power > 0:
            field += self._sidelobe_clutter(field, P_r, P_c, ey)
        total_db = np.cumsum(loss_db, axis=0)
        np.subtract(self._tgc_scanner_db[:, None], total_db, out=total_db)
        gain2 = np.exp(total_db * np.float32(np.log(10.0) / 10.0))
        line_gain = (coupled * np.float32(coupling ** 2))[None, :]
        gain2 *= line_gain
        env2 = field.real ** 2
        env2 += field.imag ** 2
        env2 *= gain2
        if s.reverberation_db > -120:
            artifacts.reverberate(env2, self._reverb_samples, s.reverberation_db)
        n = self._clutter_rows
        if n > 0:
            pr_clutter, _ = self._tile_coordinates(P_r[:n] + self.CLUTTER_OFFSET_M, P_c[:1], ey)
            self._gather(tile, pr_clutter, pq[0], sheet[:n], lin[:n])
            c2 = sheet[:n].real ** 2 + sheet[:n].imag ** 2
            c2 *= self._clutter2
            c2 *= line_gain
            env2[:n] += c2
        env2 += self._noise2
        return env2


class ScannerFormation:
    """The scanner formation of a :class:`BModeSimulator` whose preset has scanner settings.

    Holds an :class:`AcousticGridSimulator`, the scan converter to the simulator's display geometry,
    and the persistence state (the previous displayed frame, float32, or None; :meth:`reset` clears it).
    """

    def __init__(self, display: BModeSimulator) -> None:
        settings = display.preset.scanner
        g = display.geometry
        ag = acoustic_geometry(display.preset, settings, g.width_m)
        self.settings = settings
        self.display = display
        self.acoustic = AcousticGridSimulator(display.phantom, display.preset, settings, ag, seed=display.seed,
                                              config=display.config)
        self.convert = ScanConverter(ag.rows, ag.dz, ag.cols, ag.dx, g.rows, g.dz, g.cols, g.dx)
        self._previous: np.ndarray | None = None

    def reset(self) -> None:
        """Forgets the persisted frame (the next image starts a new sequence)."""
        self._previous = None

    def envelope2(self, X_PhI: np.ndarray, contact_force_N: float = 5.0) -> np.ndarray:
        """Squared envelope on the display grid, float32 (rows, cols): the acoustic envelope's amplitude
        scan-converted (area-correct), squared."""
        amp = np.sqrt(self.acoustic.acoustic_intensity(X_PhI, contact_force_N))
        out = self.convert(amp)
        return out * out

    def image(self, X_PhI: np.ndarray, contact_force_N: float = 5.0) -> np.ndarray:
        """Display image uint8 (rows, cols): compression, speckle filter, persistence."""
        img = self.display.compress_intensity(self.envelope2(X_PhI, contact_force_N))
        img = artifacts.speckle_filter(img, self.settings.speckle_filter)
        if self.settings.persistence > 0:
            self._previous = artifacts.persist(self._previous, img, self.settings.persistence)
            return np.clip(self._previous + 0.5, 0, 255).astype(np.uint8)
        return img


def all_effects_preset(name: str = "scanner_vascular") -> Preset:
    """The scanner preset ``name`` with every optional effect switched on (speckle filter 0.5,
    persistence 0.3), as timed by ``sonographer bench imaging``."""
    from sonographer.imaging.presets import get_preset

    p = get_preset(name)
    return replace(p, scanner=replace(p.scanner, speckle_filter=0.5, persistence=0.3))


def time_scanner_images(rows: int, cols: int, images: int = 30, seed: int = 0) -> dict[str, float]:
    """Median wall and CPU time (ms) of scanner-formation images of ``vessel_seen`` (all effects on) at
    random poses, rows x cols, one thread; the first image (tile builds) is not timed."""
    import statistics
    import time

    from sonographer.geometry import probe_pose_from_vector

    preset = all_effects_preset()
    sim = BModeSimulator("vessel_seen", preset, geometry=preset.geometry(rows, cols), seed=seed)
    rng = np.random.default_rng(seed)
    poses = [probe_pose_from_vector(rng.uniform(-0.03, 0.03), rng.uniform(-0.03, 0.03), rng.uniform(-0.002, 0.0),
                                    rng.uniform(-0.03, 0.03), rng.uniform(-0.03, 0.03), rng.uniform(-np.pi, np.pi))
             for _ in range(max(1, images))]
    sim.image(poses[0])
    wall, cpu = [], []
    for X in poses:
        t0, c0 = time.perf_counter(), time.process_time()
        sim.image(X, 5.0)
        wall.append((time.perf_counter() - t0) * 1e3)
        cpu.append((time.process_time() - c0) * 1e3)
    return {"wall_ms": statistics.median(wall), "cpu_ms": statistics.median(cpu)}
