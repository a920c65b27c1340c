"""Scenario files: everything the acquisition station is built from, as typed dataclasses.

A scenario is a YAML file whose sections map onto the dataclasses below; any field left out keeps its
default and any unknown key is an error (a :class:`~sonographer.errors.ConfigError` naming the key).
The built-in scenarios live in ``sonographer/scenarios/*.yaml``; ``default.yaml`` is the default of
every command.  Units: SI, except fields named ``*_mm`` / ``*_deg`` at the edges.

Example (``sonographer/scenarios/default.yaml``)::

    plant: {time_step: 0.002}
    phantom: {name: vessel_seen, x_mm: 550, y_mm: 0, yaw_deg: 0}
    controller: {translational_stiffness: 1000, rotational_stiffness: 20}
"""


import dataclasses
import math
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import yaml

from sonographer.errors import ConfigError
from sonographer.planning.config import CoarsePlannerConfig, FineSearchConfig, ScanConfig


@dataclass
class PlantConfig:
    """Multibody plant and contact settings.

    Attributes:
        time_step: discrete plant period, s (also the controller's period).
        discrete_contact_approximation: Drake's discrete solver ("sap", "lagged", "similar", "tamsi").
        contact_model: "hydroelastic_with_fallback" (compliant phantom, rigid probe) or "point".
    """

    time_step: float = 0.002
    discrete_contact_approximation: str = "sap"
    contact_model: str = "hydroelastic_with_fallback"


@dataclass
class PhantomPlacement:
    """Which phantom lies on the table and where.

    Attributes:
        name: a phantom of ``sonographer.imaging.phantoms.list_phantoms()``; its size and material
            (gel or wax) come from the phantom library.
        x_mm, y_mm: position of the phantom frame Ph (centre of the block's top surface) on the table, in W.
        yaw_deg: rotation of the phantom about the vertical (z_W), degrees.
        hydroelastic_modulus_pa: overrides the material's hydroelastic modulus when > 0, Pa.
    """

    name: str = "vessel_seen"
    x_mm: float = 550.0
    y_mm: float = 0.0
    yaw_deg: float = 0.0
    hydroelastic_modulus_pa: float = 0.0


@dataclass
class ProbeMount:
    """How the probe holder sits on the iiwa flange.

    Attributes:
        yaw_deg: rotation of the holder (and of the probe's long axis x_I) about the flange axis z_F.
            The default 135 deg puts joint 7 at 0 deg when the probe points down with its long axis
            45 deg between world +x and +y in front of the robot (37 deg along +x, -37 deg along +y;
            see docs/station.md), far from the +-175 deg limit.
    """

    yaw_deg: float = 135.0


@dataclass
class ControllerConfig:
    """Gains and limits of the hybrid force/impedance controller (systems/hybrid_controller.py).

    Attributes:
        translational_stiffness: K_t, N/m (paper: 1000).
        rotational_stiffness: K_r, N m/rad (paper: 20).
        damping_ratio: zeta of the Cartesian damping D = zeta (Lambda^1/2 K^1/2 + K^1/2 Lambda^1/2).
        force_integral_gain: k_i of the force loop along z_I, 1/s (N of command per N s of error).
        force_rate_limit_n_per_s: the force reference moves toward the desired force at most this fast.
        approach_speed_mm_s: guarded-approach speed along z_I in force mode before contact, mm/s.
        contact_threshold_n: contact force that ends the guarded approach, N.
        safety_force_limit_n: a measured force above this latches the safety stop, N (paper: 25).
        hold_damping_per_s: joint damping D = c M used while stopped, 1/s.
        nullspace_stiffness: posture stiffness toward the initial joint configuration, N m/rad.
        nullspace_damping: posture damping, N m s/rad.
        joint_limit_margin_deg: joint-limit repulsion starts this far inside each limit, degrees.
        joint_limit_stiffness: repulsion stiffness, N m/rad.
        inertia_refresh_steps: M^-1, Lambda and the damping are recomputed every this many controller
            periods (1: every period) and held in between.
        max_speed_mm_s: Cartesian speed limit of the probe: the reference pose the controller tracks
            moves toward the commanded pose at most this fast, and a measured probe speed above 2 x
            this is braked, mm/s.
        max_angular_speed_deg_s: the reference's turning-speed limit, deg/s.
        contact_speed_limit_mm_s: while in contact, the largest speed of the probe into the tissue
            (along the pushing direction); it falls to 1 mm/s as the force nears the limit, mm/s.

    The allowed range of every field is in :data:`RANGES` (docs/station.md, "Safety envelope").
    """

    translational_stiffness: float = 1000.0
    rotational_stiffness: float = 20.0
    damping_ratio: float = 1.0
    force_integral_gain: float = 4.0
    force_rate_limit_n_per_s: float = 15.0
    approach_speed_mm_s: float = 6.0
    contact_threshold_n: float = 0.3
    safety_force_limit_n: float = 25.0
    hold_damping_per_s: float = 20.0
    nullspace_stiffness: float = 10.0
    nullspace_damping: float = 2.0
    joint_limit_margin_deg: float = 5.0
    joint_limit_stiffness: float = 100.0
    inertia_refresh_steps: int = 5
    max_speed_mm_s: float = 50.0
    max_angular_speed_deg_s: float = 45.0
    contact_speed_limit_mm_s: float = 10.0


@dataclass
class ImagingConfig:
    """Live B-mode synthesis on the station (systems/us_image_synthesizer.py).

    Attributes:
        enabled: add the image synthesizer and export ``bmode_image`` / ``X_WImage``.
        preset: imaging preset name ("vascular", "exvivo").
        rows, cols: image size in pixels.
        period_s: image period, s (the paper's probe runs at 50 fps).
        gain_db: overrides the preset's gain when > 0, dB.
        seed: seed of the speckle.
        contact_tolerance_mm: a scan line stays coupled while its element is at most this far above the
            phantom's surface, mm (default 3: couplant gel bridging a gap of a few mm under a tilted face;
            0.3 is a dry contact on a stiff block, the coupling the one-phantom models were trained with;
            the B-mode model's ``contact_tolerance_m``).
    """

    enabled: bool = False
    preset: str = "vascular"
    rows: int = 128
    cols: int = 128
    period_s: float = 0.02
    gain_db: float = 0.0
    seed: int = 0
    contact_tolerance_mm: float = 3.0


@dataclass
class VisualizationConfig:
    """Meshcat settings.

    Attributes:
        publish_period_s: Meshcat publish (and recording) period, s.
        show_contact_forces: draw contact-force arrows.
        force_arrow_scale_m_per_n: arrow length per newton of contact force, m/N.
    """

    publish_period_s: float = 0.04
    show_contact_forces: bool = True
    force_arrow_scale_m_per_n: float = 0.01


@dataclass
class SensingConfig:
    """How the controller and the safety monitor sense the contact wrench (systems/force_sensing.py).

    Attributes:
        mode: "ideal" (the contact wrench itself, as computed by the plant: no noise, no filter, no
            delay beyond the plant's sampled output), "wrist_ft" (a wrist force/torque sensor: white
            noise, a constant bias drawn once per run, a first-order low-pass) or "joint_torque" (the
            external wrench estimated from the iiwa's joint-torque sensors as ``(J^T)^+ tau_ext``:
            torque-sensor noise, model error of the payload mass and of the inertia, a first-order
            low-pass, ``delay_periods`` periods of transport delay).
        seed: seed of the noise and the bias (a run with the same seed senses the same values).
        ft_force_noise_std_n, ft_torque_noise_std_nm: white noise of the wrist sensor per axis, N, N m.
        ft_bias_std_n, ft_torque_bias_std_nm: standard deviation of the constant bias per axis (drawn
            once from ``seed``, in the probe frame I), N, N m.
        ft_bandwidth_hz: cutoff of the wrist sensor's first-order low-pass, Hz.
        torque_noise_std_nm: white noise of each joint-torque sensor, N m.
        payload_mass_error_kg: the robot model's probe mass minus the true one, kg (appears as a
            vertical force ``error * g`` in the estimate).
        inertia_error_fraction: relative error of the model's mass matrix (``fraction * M qdd`` leaks
            into the external torque; ``qdd`` differenced from the last two velocity samples).
        estimate_damping: damping of the least-squares inverse of ``J^T`` (units of J), 0 = plain
            pseudo-inverse.
        estimate_bandwidth_hz: cutoff of the first-order low-pass on the estimated wrench, Hz.
        delay_periods: periods of transport delay of the estimate (controller periods; 0 = none).

    The defaults of the joint-torque mode (0.1 N m noise, 10 g payload error, 2 % inertia error, 20 Hz
    filter, 3 periods = 6 ms delay at 2 ms) are the documented defaults of docs/analysis.md, where the
    5 N press with them is measured.  The allowed range of every field is in :data:`RANGES`.
    """

    mode: str = "ideal"
    seed: int = 0
    ft_force_noise_std_n: float = 0.05
    ft_torque_noise_std_nm: float = 0.002
    ft_bias_std_n: float = 0.1
    ft_torque_bias_std_nm: float = 0.005
    ft_bandwidth_hz: float = 100.0
    torque_noise_std_nm: float = 0.1
    payload_mass_error_kg: float = 0.01
    inertia_error_fraction: float = 0.02
    estimate_damping: float = 0.001
    estimate_bandwidth_hz: float = 20.0
    delay_periods: int = 3


@dataclass
class Scenario:
    """A complete station description (see module docstring).

    Attributes:
        random_seed: seed of everything random in a run.
        plant: :class:`PlantConfig`.
        phantom: :class:`PhantomPlacement`.
        probe_mount: :class:`ProbeMount`.
        controller: :class:`ControllerConfig`.
        imaging: :class:`ImagingConfig`.
        visualization: :class:`VisualizationConfig`.
        scan: :class:`~sonographer.planning.config.ScanConfig` (the acquisition sweep).
        planner: :class:`~sonographer.planning.config.CoarsePlannerConfig` (coarse planner grid).
        fine_search: :class:`~sonographer.planning.config.FineSearchConfig` (live fine search).
        sensing: :class:`SensingConfig` (how the contact wrench is sensed; default ideal).
    """

    random_seed: int = 0
    plant: PlantConfig = field(default_factory=PlantConfig)
    phantom: PhantomPlacement = field(default_factory=PhantomPlacement)
    probe_mount: ProbeMount = field(default_factory=ProbeMount)
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    imaging: ImagingConfig = field(default_factory=ImagingConfig)
    visualization: VisualizationConfig = field(default_factory=VisualizationConfig)
    scan: ScanConfig = field(default_factory=ScanConfig)
    planner: CoarsePlannerConfig = field(default_factory=CoarsePlannerConfig)
    fine_search: FineSearchConfig = field(default_factory=FineSearchConfig)
    sensing: SensingConfig = field(default_factory=SensingConfig)


_SOLVERS = ("sap",)
"""Discrete solvers the envelope is verified with: SAP damps the phantom with its ``relaxation_time``; the
others ("lagged", "similar", "tamsi") ignore it and would need their own contact-damping figures."""
_CONTACT_MODELS = ("hydroelastic_with_fallback", "hydroelastic")
"""Contact models with the compliant hydroelastic phantom ("point" contact uses Drake's stiff default point
stiffness, whose first impact exceeded 25 N)."""
_CHOICES: dict[str, tuple[str, ...]] = {
    "plant.discrete_contact_approximation": _SOLVERS,
    "plant.contact_model": _CONTACT_MODELS,
    "scan.interpolation": ("linear", "nearest"),
    "scan.compounding": ("mean", "maximum", "latest"),
    "sensing.mode": ("ideal", "wrist_ft", "joint_torque"),
}


@dataclass(frozen=True)
class Range:
    """The allowed values of one numeric scenario field.

    Attributes:
        low, high: bounds, in the field's own unit.
        unit: the unit, for messages and the documentation table.
        low_open, high_open: exclude the bound.
        why: what the range protects (documentation and messages).
        also: one more allowed value outside [low, high] (e.g. 0 = "keep the default"), or None.
    """

    low: float
    high: float
    unit: str = ""
    low_open: bool = False
    high_open: bool = False
    why: str = ""
    also: float | None = None

    def contains(self, value: float) -> bool:
        """True when ``value`` (finite) lies in the range."""
        if self.also is not None and value == self.also:
            return True
        above = value > self.low if self.low_open else value >= self.low
        below = value < self.high if self.high_open else value <= self.high
        return above and below

    def text(self) -> str:
        """The range as ``[low, high] unit`` (``(`` / ``)`` for open bounds, ``or 0`` for the extra value)."""
        body = (f"{'(' if self.low_open else '['}{self.low:g}, {self.high:g}{')' if self.high_open else ']'}"
                f"{' ' + self.unit if self.unit else ''}")
        return body + (f" or {self.also:g}" if self.also is not None else "")


def _r(low: float, high: float, unit: str = "", why: str = "", *, lo: bool = False, hi: bool = False,
       also: float | None = None) -> Range:
    return Range(low, high, unit, lo, hi, why, also)


RANGES: dict[str, Range] = {
    "random_seed": _r(0, 2**32 - 1),
    "plant.time_step": _r(1e-4, 2e-3, "s", "the envelope is verified at 2 ms; a longer step delays the latch"),
    "phantom.x_mm": _r(-2000, 2000, "mm"),
    "phantom.y_mm": _r(-2000, 2000, "mm"),
    "phantom.yaw_deg": _r(-360, 360, "deg"),
    "phantom.hydroelastic_modulus_pa": _r(1e5, 2.5e6, "Pa", "softer lets the probe reach the rigid table; "
                                          "stiffer than wax makes the contact force rate too high", also=0.0),
    "probe_mount.yaw_deg": _r(-360, 360, "deg"),
    "controller.translational_stiffness": _r(10, 3000, "N/m", "stable at the 2 ms step with the arm's "
                                             "smallest operational-space mass"),
    "controller.rotational_stiffness": _r(1, 50, "N m/rad"),
    "controller.damping_ratio": _r(0.5, 2.0),
    "controller.force_integral_gain": _r(0, 20, "1/s"),
    "controller.force_rate_limit_n_per_s": _r(0, 30, "N/s", lo=True),
    "controller.approach_speed_mm_s": _r(0.5, 10, "mm/s", "contact impact of the guarded approach"),
    "controller.contact_threshold_n": _r(0.1, 2.0, "N"),
    "controller.safety_force_limit_n": _r(3, 25, "N", "the latch's limit can be lowered, never raised "
                                          "above 25 N"),
    "controller.hold_damping_per_s": _r(10, 30, "1/s", "the arm must stop, and the tissue must push the "
                                        "probe out within 0.5 s"),
    "controller.nullspace_stiffness": _r(0, 50, "N m/rad"),
    "controller.nullspace_damping": _r(0, 10, "N m s/rad"),
    "controller.joint_limit_margin_deg": _r(1, 6, "deg", "IK targets stay 6 deg inside the limits"),
    "controller.joint_limit_stiffness": _r(0, 500, "N m/rad"),
    "controller.inertia_refresh_steps": _r(1, 20, "periods"),
    "controller.max_speed_mm_s": _r(1, 50, "mm/s", "contact impact at the governor's speed"),
    "controller.max_angular_speed_deg_s": _r(1, 45, "deg/s", "the face's ends move at most 15 mm/s"),
    "controller.contact_speed_limit_mm_s": _r(1, 10, "mm/s", "the contact force's damping part grows with "
                                              "the speed: 20 mm/s into the stiffest phantom gave 35 N"),
    "imaging.rows": _r(8, 1024, "px"),
    "imaging.cols": _r(8, 1024, "px"),
    "imaging.period_s": _r(0.005, 1.0, "s"),
    "imaging.gain_db": _r(0, 120, "dB", "0 keeps the preset's gain"),
    "imaging.seed": _r(0, 2**32 - 1),
    "imaging.contact_tolerance_mm": _r(0, 20, "mm", lo=True),
    "visualization.publish_period_s": _r(0.001, 1.0, "s"),
    "visualization.force_arrow_scale_m_per_n": _r(0, 1.0, "m/N", lo=True),
    "scan.margin_mm": _r(0, 100, "mm"),
    "scan.overlap_mm": _r(0, 30, "mm"),
    "scan.speed_mm_s": _r(0, 50, "mm/s", "at most controller.max_speed_mm_s", lo=True),
    "scan.contact_force_n": _r(0, 25, "N", "below controller.safety_force_limit_n", lo=True, hi=True),
    "scan.hover_mm": _r(3, 100, "mm"),
    "scan.spacing_mm": _r(0.1, 5, "mm"),
    "planner.xy_step_mm": _r(0.5, 50, "mm"),
    "planner.rz_min_deg": _r(-360, 360, "deg"),
    "planner.rz_max_deg": _r(-360, 360, "deg"),
    "planner.rz_step_deg": _r(0.5, 90, "deg"),
    "planner.rx_min_deg": _r(-60, 60, "deg"),
    "planner.rx_max_deg": _r(-60, 60, "deg"),
    "planner.rx_step_deg": _r(0.5, 60, "deg"),
    "planner.batch_size": _r(1, 65536),
    "planner.margin_mm": _r(0, 100, "mm"),
    "planner.slice_oversample": _r(0, 8),
    "planner.candidates": _r(1, 64),
    "planner.candidate_rx_band_deg": _r(0, 120, "deg", lo=True),
    "planner.tilt_prior_weight": _r(0, 10),
    "fine_search.range_mm": _r(0, 30, "mm", lo=True),
    "fine_search.range_deg": _r(0, 45, "deg", lo=True),
    "fine_search.step_mm": _r(0, 20, "mm", lo=True),
    "fine_search.step_deg": _r(0, 30, "deg", lo=True),
    "fine_search.min_step_mm": _r(0, 20, "mm", lo=True),
    "fine_search.min_step_deg": _r(0, 30, "deg", lo=True),
    "fine_search.cycles": _r(1, 20),
    "fine_search.golden_tol_mm": _r(0, 10, "mm", lo=True),
    "fine_search.max_moves": _r(0, 100000),
    "fine_search.move_speed_mm_s": _r(0, 50, "mm/s", "at most controller.max_speed_mm_s", lo=True),
    "fine_search.turn_speed_deg_s": _r(0, 45, "deg/s", "at most controller.max_angular_speed_deg_s", lo=True),
    "fine_search.settle_s": _r(0, 10, "s"),
    "fine_search.correct_tol_mm": _r(0, 10, "mm", lo=True),
    "fine_search.max_corrections": _r(0, 20),
    "fine_search.coarse_prior_weight": _r(0, 100),
    "fine_search.turn_margin": _r(0, 10),
    "fine_search.candidate_tilt_sigmas": _r(0, 10),
    "sensing.seed": _r(0, 2**32 - 1),
    "sensing.ft_force_noise_std_n": _r(0, 0.5, "N"),
    "sensing.ft_torque_noise_std_nm": _r(0, 0.05, "N m"),
    "sensing.ft_bias_std_n": _r(0, 0.3, "N", "the latch sees the sensed force: a bias (drawn within +-2 "
                                "std) moves the true force at the trip by as much"),
    "sensing.ft_torque_bias_std_nm": _r(0, 0.05, "N m"),
    "sensing.ft_bandwidth_hz": _r(10, 1000, "Hz", "the filter's lag delays the latch"),
    "sensing.torque_noise_std_nm": _r(0, 0.5, "N m"),
    "sensing.payload_mass_error_kg": _r(-0.05, 0.05, "kg", "the latch sees the sensed force: the error "
                                        "moves the true force at the trip by error * 9.81 N"),
    "sensing.inertia_error_fraction": _r(0, 0.1),
    "sensing.estimate_damping": _r(0, 0.01, "", "more damping biases the estimate"),
    "sensing.estimate_bandwidth_hz": _r(10, 250, "Hz", "the filter's lag delays the latch; 250 Hz is the "
                                        "Nyquist rate at 2 ms"),
    "sensing.delay_periods": _r(0, 5, "periods", "the delay postpones the latch"),
}
"""Allowed range of every numeric scenario field, keyed ``section.field`` (docs/station.md has the table).
:func:`validate_scenario` refuses a value outside its range, a non-finite one, or one of the wrong type."""

PLANNER_MAX_ANGLES = 20000
"""The coarse planner's grid may hold at most this many (R_z, R_x) cells (its memory grows with it)."""


def builtin_scenarios() -> list[str]:
    """Names of the built-in scenarios (files in ``sonographer/scenarios``), without ``.yaml``."""
    folder = resources.files("sonographer.scenarios")
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".yaml"))


def resolve_scenario_path(name_or_path: str | Path | None) -> Path:
    """Returns the file of a built-in scenario name (e.g. ``"default"``) or of a path."""
    if name_or_path is None:
        name_or_path = "default"
    candidate = Path(name_or_path)
    if candidate.suffix in (".yaml", ".yml") or candidate.exists():
        if not candidate.is_file():
            raise ConfigError(f"scenario file {candidate} not found" if not candidate.exists()
                              else f"scenario {candidate} is not a file; give a .yaml file")
        return candidate
    builtin = Path(str(resources.files("sonographer.scenarios"))) / f"{name_or_path}.yaml"
    if not builtin.is_file():
        raise ConfigError(f"unknown scenario {name_or_path!r}: give a .yaml path or one of "
                          f"{', '.join(builtin_scenarios())}")
    return builtin


def _check_keys(data: Any, schema: type, where: str, path: Path) -> None:
    """Raises ConfigError for the first key of ``data`` that ``schema`` does not know."""
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: section {where or 'top level'} must be a mapping, got {type(data).__name__}")
    fields = {f.name: f for f in dataclasses.fields(schema)}
    for key, value in data.items():
        name = f"{where}.{key}" if where else str(key)
        if key not in fields:
            raise ConfigError(f"{path}: unknown key {name!r} (known here: {', '.join(fields)})")
        sub = _SECTION_TYPES.get(fields[key].name) if not where else None
        if sub is not None:
            _check_keys(value if value is not None else {}, sub, name, path)
        else:
            _check_raw_type(name, fields[key].type, value, path)


def _check_raw_type(name: str, annotation: Any, value: Any, path: Path) -> None:
    """Raises ConfigError naming the key when a scalar field's YAML value has the wrong type (Drake's typed
    loader would report it without the key).  PyYAML reads ``1e6`` (no dot) as a string; it is a number."""
    kind = annotation if isinstance(annotation, type) else {"int": int, "float": float, "bool": bool,
                                                            "str": str}.get(str(annotation))
    if kind is float:
        if isinstance(value, str):
            try:
                float(value)
                return
            except ValueError:
                pass
        ok = _is_number(value)
    elif kind is int:
        ok = isinstance(value, int) and not isinstance(value, bool)
    elif kind is bool:
        ok = isinstance(value, bool)
    elif kind is str:
        ok = isinstance(value, str)
    else:
        return
    if not ok:
        want = {float: "a number", int: "an integer", bool: "true or false", str: "a string"}[kind]
        raise ConfigError(f"{path}: {name} = {value!r} must be {want}")


_SECTION_TYPES = {"plant": PlantConfig, "phantom": PhantomPlacement, "probe_mount": ProbeMount,
                  "controller": ControllerConfig, "imaging": ImagingConfig,
                  "visualization": VisualizationConfig, "scan": ScanConfig, "planner": CoarsePlannerConfig,
                  "fine_search": FineSearchConfig, "sensing": SensingConfig}


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _scalar_fields(scenario: Scenario):
    """Yields ``(key, field type, value)`` for every scalar field of the scenario and its sections."""
    hints = {"int": int, "float": float, "bool": bool, "str": str}
    for name, section, schema in [("", scenario, Scenario)] + [
            (key, getattr(scenario, key), cls) for key, cls in _SECTION_TYPES.items()]:
        for f in dataclasses.fields(schema):
            kind = f.type if isinstance(f.type, type) else hints.get(str(f.type))
            if kind in (int, float, bool, str):
                yield (f"{name}.{f.name}" if name else f.name), kind, getattr(section, f.name)


def validate_scenario(scenario: Scenario, source: str = "scenario") -> Scenario:
    """Checks the type, finiteness and range of every field (:data:`RANGES`) and the choices; raises a
    one-line ConfigError naming the key, the value and the allowed range.  Returns ``scenario``."""
    def bad(key: str, why: str) -> ConfigError:
        return ConfigError(f"{source}: {key} {why}")

    for key, kind, value in _scalar_fields(scenario):
        if kind is bool:
            if not isinstance(value, bool):
                raise bad(key, f"= {value!r} must be true or false")
            continue
        if kind is str:
            if not isinstance(value, str):
                raise bad(key, f"= {value!r} must be a string")
            if key in _CHOICES and value not in _CHOICES[key]:
                raise bad(key, f"= {value!r} must be one of {', '.join(_CHOICES[key])}")
            continue
        if not _is_number(value) or (kind is int and not isinstance(value, int)):
            raise bad(key, f"= {value!r} must be {'an integer' if kind is int else 'a number'}")
        if not math.isfinite(value):
            raise bad(key, f"= {value} must be a finite number")
        allowed = RANGES.get(key)
        if allowed is not None and not allowed.contains(value):
            note = f" ({allowed.why})" if allowed.why else ""
            raise bad(key, f"= {value:g} is outside the allowed range {allowed.text()}{note}")
    _check_cross_fields(scenario, bad)
    for section in (scenario.scan, scenario.planner, scenario.fine_search):
        try:
            section.validate()
        except ConfigError as error:
            raise ConfigError(f"{source}: {error}") from None
    return scenario


def _check_cross_fields(scenario: Scenario, bad) -> None:
    """Checks between fields and of the list/map fields (ConfigError through ``bad``)."""
    c, scan, planner, fine = scenario.controller, scenario.scan, scenario.planner, scenario.fine_search
    if c.contact_threshold_n >= c.safety_force_limit_n:
        raise bad("controller.contact_threshold_n", f"= {c.contact_threshold_n:g} must be below "
                  f"controller.safety_force_limit_n ({c.safety_force_limit_n:g} N)")
    if scan.contact_force_n >= c.safety_force_limit_n:
        raise bad("scan.contact_force_n", f"= {scan.contact_force_n:g} N must be below "
                  f"controller.safety_force_limit_n ({c.safety_force_limit_n:g} N)")
    for key, value, limit in (("scan.speed_mm_s", scan.speed_mm_s, c.max_speed_mm_s),
                              ("fine_search.move_speed_mm_s", fine.move_speed_mm_s, c.max_speed_mm_s),
                              ("fine_search.turn_speed_deg_s", fine.turn_speed_deg_s, c.max_angular_speed_deg_s)):
        if value > limit:
            raise bad(key, f"= {value:g} exceeds the controller's limit {limit:g} "
                      f"({'controller.max_angular_speed_deg_s' if 'turn' in key else 'controller.max_speed_mm_s'})")
    for point in scan.region_mm:
        if not all(_is_number(v) and math.isfinite(v) and abs(v) <= 1000 for v in point):
            raise bad("scan.region_mm", f"= {scan.region_mm} must hold finite [x, y] points within +-1000 mm")
    if not all(isinstance(w, int) and not isinstance(w, bool) and 1 <= w <= 31 for w in planner.window):
        raise bad("planner.window", f"= {planner.window} must be 4 odd cell counts in [1, 31]")
    if planner.rz_step_deg > 0 and planner.rx_step_deg > 0:
        cells = (math.ceil((planner.rz_max_deg - planner.rz_min_deg) / planner.rz_step_deg)
                 * (math.floor((planner.rx_max_deg - planner.rx_min_deg) / planner.rx_step_deg) + 1))
        if cells > PLANNER_MAX_ANGLES:
            raise bad("planner.rz_*/rx_*", f"make {cells} (R_z, R_x) cells, more than {PLANNER_MAX_ANGLES}; "
                      "use larger steps or smaller ranges")
    for kind, margin in fine.turn_margin_by_kind.items():
        if not (_is_number(margin) and math.isfinite(margin) and 0 <= margin <= 10):
            raise bad(f"fine_search.turn_margin_by_kind.{kind}", f"= {margin!r} is outside the allowed range [0, 10]")
    if fine.min_step_mm > fine.step_mm or fine.min_step_deg > fine.step_deg:
        raise bad("fine_search.min_step_mm/min_step_deg", "must not exceed step_mm/step_deg")


class _UniqueKeyLoader(yaml.SafeLoader):
    """PyYAML's safe loader refusing a key given twice in one mapping (plain YAML keeps the last silently)."""


def _construct_unique_mapping(loader: _UniqueKeyLoader, node: yaml.MappingNode, deep: bool = False) -> dict:
    loader.flatten_mapping(node)
    seen: dict = {}
    for key_node, _ in node.value:
        key = loader.construct_object(key_node, deep=deep)
        if key in seen:
            raise _DuplicateKey(key, seen[key], key_node.start_mark.line + 1)
        seen[key] = key_node.start_mark.line + 1
    return loader.construct_mapping(node, deep=deep)


class _DuplicateKey(Exception):
    def __init__(self, key: Any, first_line: int, second_line: int):
        super().__init__(key)
        self.key, self.first_line, self.second_line = key, first_line, second_line


_UniqueKeyLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_unique_mapping)


def load_scenario(path: str | Path | None = None) -> Scenario:
    """Loads a scenario YAML (a path or a built-in name; None: ``default``) into a :class:`Scenario`.

    Raises:
        ConfigError: the file is missing, empty, not a mapping, not valid YAML, has a key twice, an
            unknown key, a value of the wrong type, not finite or out of range (:data:`RANGES`).  The
            one-line message names the file and the key.
    """
    from pydrake.common.yaml import yaml_load_typed

    file = resolve_scenario_path(path)
    try:
        text = file.read_text()
    except (OSError, UnicodeDecodeError) as error:
        raise ConfigError(f"cannot read scenario {file}: {error}") from None
    try:
        raw = yaml.load(text, Loader=_UniqueKeyLoader)
    except _DuplicateKey as error:
        raise ConfigError(f"scenario {file} gives the key {error.key!r} twice (lines {error.first_line} and "
                          f"{error.second_line}); YAML would silently keep the last: remove one") from None
    except yaml.YAMLError as error:
        mark = getattr(error, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(error, "problem", None) or "invalid YAML"
        raise ConfigError(f"scenario {file} is malformed YAML{where}: {problem}") from None
    if raw is None:
        raise ConfigError(f"scenario {file} is empty: give at least one section ({', '.join(_SECTION_TYPES)}) "
                          "or use the built-in 'default'")
    if not isinstance(raw, dict):
        raise ConfigError(f"scenario {file} must be a mapping of sections ({', '.join(_SECTION_TYPES)}), "
                          f"got a {type(raw).__name__}")
    _check_keys(raw, Scenario, "", file)
    for key, value in raw.items():
        if key in _SECTION_TYPES and value is None:
            raise ConfigError(f"scenario {file}: section {key!r} is empty; give its keys or leave it out")
    try:
        scenario = yaml_load_typed(schema=Scenario, data=text, defaults=Scenario())
    except (RuntimeError, ValueError, TypeError, AssertionError) as error:
        message = str(error).strip().splitlines()[0] if str(error).strip() else type(error).__name__
        raise ConfigError(f"scenario {file} has a bad value: {message}") from None
    return validate_scenario(scenario, str(file))
