"""Configuration dataclasses of the acquisition loop: the scenario sections ``scan``, ``planner`` and
``fine_search`` (see :mod:`sonographer.scenario`).  Light module (no numpy-heavy imports) so the
scenario loader can use it.  Units: mm and degrees in field names, as everywhere at the YAML edge.

No ``from __future__ import annotations`` here: ``yaml_load_typed`` reads the field types at run time.
"""

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from sonographer.errors import ConfigError

STRATEGIES = ("grid", "pattern", "golden")
# The phantom kinds (``Phantom.kind``) that ``fine_search.turn_margin_by_kind`` may name; a test checks
# that every built-in phantom's kind is here.
PHANTOM_KINDS = ("vessel", "kidney", "heart", "calibration")


@dataclass
class ScanConfig:
    """The sweep over the region of interest (YAML section ``scan``).

    Attributes:
        region_mm: three points ``[[x, y], [x, y], [x, y]]`` on the phantom's top surface, in the
            phantom frame Ph, mm, in order around the region (the second is the shared corner; paper
            eq. 13).  Empty: the top face shrunk by ``margin_mm`` on every side.
        margin_mm: margin of the automatic region, mm.
        overlap_mm: overlap ``eps0`` of neighbouring sweep lines, mm.
        speed_mm_s: probe speed along the sweep lines, mm/s.
        contact_force_n: desired contact force during the sweep, the approach and the fine search, N.
        hover_mm: height above the surface for moves between phases, mm.
        spacing_mm: voxel size of the compounded volume, mm.
        interpolation: compounding interpolation, "linear" or "nearest".
        compounding: "mean" (default), "maximum" or "latest".  Mean keeps the live images' grey-level
            statistics; with "maximum" the kidney model's coarse pose was 5.4 mm / 25 deg off (mean:
            0.6 mm / 0 deg) on the same kinematic sweep.
    """

    region_mm: list[list[float]] = field(default_factory=list)
    margin_mm: float = 30.0
    overlap_mm: float = 5.0
    speed_mm_s: float = 15.0
    contact_force_n: float = 5.0
    hover_mm: float = 15.0
    spacing_mm: float = 0.5
    interpolation: str = "linear"
    compounding: str = "mean"

    def validate(self) -> None:
        """Raises :class:`ConfigError` for impossible values."""
        if self.region_mm and (len(self.region_mm) != 3 or any(len(p) != 2 for p in self.region_mm)):
            raise ConfigError("scan.region_mm must be three [x, y] points in the phantom frame, mm")
        if self.region_mm and not np.all(np.isfinite(np.asarray(self.region_mm, float))):
            raise ConfigError("scan.region_mm holds a non-finite number")
        for name in ("speed_mm_s", "contact_force_n", "hover_mm", "spacing_mm"):
            if not (math.isfinite(getattr(self, name)) and getattr(self, name) > 0):
                raise ConfigError(f"scan.{name} must be positive, got {getattr(self, name)}")
        if not 0 <= self.overlap_mm:
            raise ConfigError(f"scan.overlap_mm must be >= 0, got {self.overlap_mm}")
        if self.contact_force_n >= 25.0:
            raise ConfigError(f"scan.contact_force_n = {self.contact_force_n} N reaches the 25 N safety limit")


@dataclass
class CoarsePlannerConfig:
    """The virtual-pose grid and smoothing of the coarse planner (YAML section ``planner``).

    Attributes:
        xy_step_mm: grid step in x and y, mm (paper: 3).
        rz_min_deg, rz_max_deg, rz_step_deg: R_z range [min, max) and step, degrees (paper: 0, 180, 5;
            180 itself is the plane of 0 mirrored, so it is left out).
        rx_min_deg, rx_max_deg, rx_step_deg: R_x range [min, max] and step, degrees (paper: -30, 30, 5).
        window: moving-window size in cells along (x, y, R_z, R_x); odd numbers; 1 = no smoothing.
        wrap_rz: continue the window across R_z = 0/180 with R_x mirrored (see planning/coarse.py).
        batch_size: images sliced and scored per batch.
        margin_mm: keep poses whose probe line lies inside M_v shrunk by this much (0 = paper's rule).
        full_image: also require the tilted image's deep edge to lie over M_v (the paper checks the
            probe line only; a plane tilted by R_x leaves the sweep's slab at depth and would be scored
            on empty voxels).
        slice_oversample: slice virtual images at this many pixels per network input pixel (each axis)
            and repeat them up to the model's image size, when the network resizes its input (the
            network area-averages anyway; 0 = always slice at the model's full image size).
        candidates: how many coarse candidates the fine-search supervisor checks with the live probe
            before its local search (1 = the paper: only the best smoothed pose).  The candidates are
            the best smoothed pose of each R_x tilt band (:func:`sonographer.planning.coarse.
            tilt_band_candidates`), best first: the organ reward models score planes through the
            organ's long axis alike whatever their tilt, and the smoothing window favours tilted ones.
        candidate_rx_band_deg: width of those tilt bands in |R_x|, degrees (bands centred on 0, 10,
            20, ... degrees).
        tilt_prior_weight: the largest penalty, in reward units, on a probe tilt R_x away from the
            experts' final tilt (learned from the reward model's training demonstrations and kept in its
            checkpoint; :mod:`sonographer.planning.tilt_prior`).  The coarse planner subtracts it from the
            smoothed field when it ranks cells and candidates, the fine search from every score it
            compares.  0 = off (the paper); a checkpoint without a tilt record also turns it off.
            Default 0.05, half the live reward's pose-to-pose speckle jitter (+-0.05-0.1): it decides
            between planes the reward scores alike, not against a clear preference.
    """

    xy_step_mm: float = 3.0
    rz_min_deg: float = 0.0
    rz_max_deg: float = 180.0
    rz_step_deg: float = 5.0
    rx_min_deg: float = -30.0
    rx_max_deg: float = 30.0
    rx_step_deg: float = 5.0
    window: list[int] = field(default_factory=lambda: [3, 3, 3, 3])
    wrap_rz: bool = True
    batch_size: int = 256
    margin_mm: float = 0.0
    full_image: bool = True
    slice_oversample: int = 2
    candidates: int = 4
    candidate_rx_band_deg: float = 10.0
    tilt_prior_weight: float = 0.05

    def validate(self) -> None:
        """Raises :class:`ConfigError` for impossible values."""
        if not self.xy_step_mm > 0 or not self.rz_step_deg > 0 or not self.rx_step_deg > 0:
            raise ConfigError("planner steps (xy_step_mm, rz_step_deg, rx_step_deg) must be positive")
        if not self.rz_max_deg > self.rz_min_deg or not self.rx_max_deg >= self.rx_min_deg:
            raise ConfigError("planner ranges need rz_max_deg > rz_min_deg and rx_max_deg >= rx_min_deg")
        if len(self.window) != 4 or any(int(w) < 1 or int(w) % 2 == 0 for w in self.window):
            raise ConfigError(f"planner window must be 4 odd positive cell counts, got {self.window}")
        if self.batch_size < 1:
            raise ConfigError("planner batch_size must be at least 1")
        if self.margin_mm < 0:
            raise ConfigError("planner margin_mm must be >= 0")
        if self.slice_oversample < 0:
            raise ConfigError("planner slice_oversample must be >= 0")
        if self.candidates < 1:
            raise ConfigError(f"planner candidates must be at least 1, got {self.candidates}")
        if not self.candidate_rx_band_deg > 0:
            raise ConfigError(f"planner candidate_rx_band_deg must be positive, got {self.candidate_rx_band_deg}")
        if not (math.isfinite(self.tilt_prior_weight) and self.tilt_prior_weight >= 0):
            raise ConfigError(f"planner tilt_prior_weight must be a number >= 0, got {self.tilt_prior_weight}")


def _check_kinds(name: str, by_kind: dict) -> None:
    """Raises :class:`ConfigError` when the per-kind map ``fine_search.<name>`` names an unknown kind."""
    for kind in by_kind:
        if kind not in PHANTOM_KINDS:
            raise ConfigError(f"fine_search.{name} names an unknown phantom kind '{kind}'; "
                              f"known: {', '.join(PHANTOM_KINDS)}")


@dataclass
class FineSearchConfig:
    """The fine search with the live probe (YAML section ``fine_search``).

    Attributes:
        strategy: "grid" (paper), "pattern" or "golden" (fewer moves).
        range_mm: half-width of the box in x and y, mm (paper: 10).
        range_deg: half-width of the box in R_z and R_x, degrees (paper: 10).
        step_mm: grid step and the pattern search's first step in x and y, mm (paper: 5).
        step_deg: grid step and the pattern search's first step in R_z and R_x, degrees (paper: 5).
        min_step_mm: pattern search stops below this translational step, mm.
        min_step_deg: pattern search stops below this rotational step, degrees.
        cycles: golden-section passes over the four axes.
        golden_tol_mm: golden-section bracket width at which an axis search stops, mm (and the same
            number in degrees for the angles).
        max_moves: hard cap on robot moves (0 = no cap).
        move_speed_mm_s: peak probe speed between search poses (smooth-step profile), mm/s.
        turn_speed_deg_s: peak turning speed between search poses, deg/s (faster turns of a tilted probe
            in contact lost contact and then slammed into the 25 N stop in the yawed-phantom trials).
        settle_s: wait after each move before the image is scored, s.
        correct_tol_mm: after a move has settled, a probe-face centre further than this from the
            target across the force axis z_I is corrected: the command is shifted by the measured error
            and the probe settles again (the normal force of a tilted probe pushes it sideways through
            the pose stiffness: about 3 mm at a 30 degree tilt and 5 N, which moved the imaging plane by
            as much across the vessel), mm.
        max_corrections: at most this many corrections per pose (0 = no correction); the correction is
            kept for the next pose of the same search.
        coarse_prior_weight: the search maximises the live reward plus this weight times the coarse
            planner's smoothed reward field (from the compounded volume) interpolated at the search
            pose's R_z and R_x (at the search centre's x, y: the field is smoothed over millimetres, the
            live image resolves position better); 0 = the live reward alone, as the paper.
        coarse_prior_position: read the prior at the search pose's own x, y as well, so that it also
            weighs shifts (the field then pulls the position towards the smoothed optimum).  This is the
            setting for phantom kinds that ``coarse_prior_position_by_kind`` does not name.
        coarse_prior_position_by_kind: ``coarse_prior_position`` per phantom kind, which
            :meth:`for_kind` applies (merged with the defaults like ``turn_margin_by_kind``).  Default:
            on for the kidney, whose learned live reward is flat within about 0.01 over 2-3 mm, where
            the compounded volume's smoothed field is not: in a 60-trial run without it the kidney's
            chosen coarse candidates were 1.38 mm from the standard pose on average and the live search
            moved them to 2.35 mm.  Off for the vessel (a position prior moved its plane 1-2 mm off the
            centreline) and the heart (its live search improved on the
            candidates' position: 2.6 -> 1.98 mm).
        turn_margin: a pose that differs from the incumbent best in R_z or R_x replaces it only if its
            score is higher by more than this (reward units; the candidate check compares live rewards
            in coarse-rank order the same way); 0 = any improvement, as the paper.  See
            :mod:`sonographer.planning.fine_search`.  This is the margin for phantom kinds that
            ``turn_margin_by_kind`` does not name.
        turn_margin_by_kind: the turn margin per phantom kind ("vessel", "kidney", "heart"), which
            :meth:`for_kind` applies.  A scenario's entries merge with these defaults (Drake's
            ``yaml_load_typed`` keeps map defaults): set a kind to 0 to turn its margin off.  Default:
            0.2 for the organs, whose learned rewards hardly change over a few degrees about the long
            axis, and none for the vessel (0 then): in the first four vessel trials of the 60-trial
            experiment a margin of 0.2 raised e_d from 0.52 / 0.10 / 0.83 / 1.98 mm to 1.63 / 2.40 /
            2.14 / 1.98 mm.
        candidate_tilt_sigmas: the live candidate check's incumbent (the candidate the others must beat
            by the turn margin) is the best-ranked coarse candidate whose tilt R_x lies within this many
            scales of the experts' final tilt (the reward checkpoint's tilt prior; with the shipped models
            +-15 deg), not simply the coarse best; 0 = the coarse best always.  Default 3: at the
            gel-coupled default a coarse best tilted 25-30 deg about an unseen organ's long axis images,
            and the margin kept it over upright candidates (docs/planning.md); no recorded seen-phantom
            trial changes.
    """

    strategy: str = "pattern"
    range_mm: float = 10.0
    range_deg: float = 10.0
    step_mm: float = 5.0
    step_deg: float = 5.0
    min_step_mm: float = 1.0
    min_step_deg: float = 1.0
    cycles: int = 2
    golden_tol_mm: float = 1.0
    max_moves: int = 0
    move_speed_mm_s: float = 10.0
    turn_speed_deg_s: float = 5.0
    settle_s: float = 0.4
    correct_tol_mm: float = 0.4
    max_corrections: int = 3
    coarse_prior_weight: float = 2.0
    turn_margin: float = 0.0
    turn_margin_by_kind: dict[str, float] = field(default_factory=lambda: {"kidney": 0.2, "heart": 0.2})
    coarse_prior_position: bool = False
    coarse_prior_position_by_kind: dict[str, bool] = field(default_factory=lambda: {"kidney": True})
    candidate_tilt_sigmas: float = 3.0

    def validate(self) -> None:
        """Raises :class:`ConfigError` for an unknown strategy or non-positive sizes."""
        if self.strategy not in STRATEGIES:
            raise ConfigError(f"fine_search.strategy must be one of {', '.join(STRATEGIES)}, got '{self.strategy}'")
        for name in ("range_mm", "range_deg", "step_mm", "step_deg", "min_step_mm", "min_step_deg",
                     "golden_tol_mm", "move_speed_mm_s", "turn_speed_deg_s"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"fine_search.{name} must be positive, got {getattr(self, name)}")
        if self.cycles < 1:
            raise ConfigError(f"fine_search.cycles must be at least 1, got {self.cycles}")
        if self.max_moves < 0:
            raise ConfigError(f"fine_search.max_moves must be >= 0, got {self.max_moves}")
        if self.settle_s < 0:
            raise ConfigError(f"fine_search.settle_s must be >= 0, got {self.settle_s}")
        if not self.correct_tol_mm > 0:
            raise ConfigError(f"fine_search.correct_tol_mm must be positive, got {self.correct_tol_mm}")
        if not (math.isfinite(self.coarse_prior_weight) and self.coarse_prior_weight >= 0):
            raise ConfigError(f"fine_search.coarse_prior_weight must be >= 0, got {self.coarse_prior_weight}")
        if not (math.isfinite(self.turn_margin) and self.turn_margin >= 0):
            raise ConfigError(f"fine_search.turn_margin must be >= 0, got {self.turn_margin}")
        _check_kinds("turn_margin_by_kind", self.turn_margin_by_kind)
        _check_kinds("coarse_prior_position_by_kind", self.coarse_prior_position_by_kind)
        for kind, margin in self.turn_margin_by_kind.items():
            if not (isinstance(margin, (int, float)) and math.isfinite(margin) and margin >= 0):
                raise ConfigError(f"fine_search.turn_margin_by_kind.{kind} must be a number >= 0, got {margin}")
        if not isinstance(self.coarse_prior_position, bool):
            raise ConfigError(f"fine_search.coarse_prior_position must be true or false, got {self.coarse_prior_position!r}")
        for kind, flag in self.coarse_prior_position_by_kind.items():
            if not isinstance(flag, bool):
                raise ConfigError(f"fine_search.coarse_prior_position_by_kind.{kind} must be true or false, "
                                  f"got {flag!r}")
        if self.max_corrections < 0:
            raise ConfigError(f"fine_search.max_corrections must be >= 0, got {self.max_corrections}")
        if not (isinstance(self.candidate_tilt_sigmas, (int, float)) and math.isfinite(self.candidate_tilt_sigmas)
                and self.candidate_tilt_sigmas >= 0):
            raise ConfigError(f"fine_search.candidate_tilt_sigmas must be a number >= 0 (0: off), got "
                              f"{self.candidate_tilt_sigmas!r}")

    def for_kind(self, kind: str) -> "FineSearchConfig":
        """This config for a phantom of ``kind`` (:attr:`sonographer.imaging.phantoms.Phantom.kind`): a
        copy whose ``turn_margin`` is ``turn_margin_by_kind[kind]`` and whose ``coarse_prior_position``
        is ``coarse_prior_position_by_kind[kind]`` where those maps name ``kind``; this config itself
        when neither does."""
        changes: dict = {}
        if kind in self.turn_margin_by_kind:
            changes["turn_margin"] = float(self.turn_margin_by_kind[kind])
        if kind in self.coarse_prior_position_by_kind:
            changes["coarse_prior_position"] = bool(self.coarse_prior_position_by_kind[kind])
        return dataclasses.replace(self, **changes) if changes else self

    def scale(self) -> np.ndarray:
        """(4,) SI size of one unit of the normalised search space (one grid step): m, m, rad, rad."""
        return np.array([self.step_mm * 1e-3, self.step_mm * 1e-3,
                         math.radians(self.step_deg), math.radians(self.step_deg)])

    def half_range_units(self) -> np.ndarray:
        """(4,) half-width of the box in grid steps."""
        return np.array([self.range_mm / self.step_mm] * 2 + [self.range_deg / self.step_deg] * 2)
