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
            0.3, the default until the thirteenth session, is a dry contact on a stiff block; the B-mode
            model's ``contact_tolerance_m``).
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


_SOLVERS = ("sap", "lagged", "similar", "tamsi")
_CONTACT_MODELS = ("hydroelastic_with_fallback", "hydroelastic", "point")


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


_SECTION_TYPES = {"plant": PlantConfig, "phantom": PhantomPlacement, "probe_mount": ProbeMount,
                  "controller": ControllerConfig, "imaging": ImagingConfig,
                  "visualization": VisualizationConfig, "scan": ScanConfig, "planner": CoarsePlannerConfig,
                  "fine_search": FineSearchConfig}


def validate_scenario(scenario: Scenario, source: str = "scenario") -> Scenario:
    """Checks value ranges; raises ConfigError naming the field.  Returns ``scenario``."""
    def bad(key: str, why: str) -> ConfigError:
        return ConfigError(f"{source}: {key} {why}")

    p, c, im, v = scenario.plant, scenario.controller, scenario.imaging, scenario.visualization
    if not 1e-4 <= p.time_step <= 1e-2:
        raise bad("plant.time_step", f"= {p.time_step} must be in [1e-4, 1e-2] s")
    if p.discrete_contact_approximation not in _SOLVERS:
        raise bad("plant.discrete_contact_approximation", f"= {p.discrete_contact_approximation!r} must be one of {_SOLVERS}")
    if p.contact_model not in _CONTACT_MODELS:
        raise bad("plant.contact_model", f"= {p.contact_model!r} must be one of {_CONTACT_MODELS}")
    for key in ("x_mm", "y_mm", "yaw_deg", "hydroelastic_modulus_pa"):
        if not math.isfinite(getattr(scenario.phantom, key)):
            raise bad(f"phantom.{key}", "must be finite")
    if scenario.phantom.hydroelastic_modulus_pa < 0:
        raise bad("phantom.hydroelastic_modulus_pa", "must be >= 0 (0 keeps the material's modulus)")
    positive = ("translational_stiffness", "rotational_stiffness", "damping_ratio", "force_rate_limit_n_per_s",
                "approach_speed_mm_s", "contact_threshold_n", "safety_force_limit_n", "hold_damping_per_s",
                "joint_limit_margin_deg")
    for key in positive:
        value = getattr(c, key)
        if not (math.isfinite(value) and value > 0):
            raise bad(f"controller.{key}", f"= {value} must be a positive number")
    for key in ("force_integral_gain", "nullspace_stiffness", "nullspace_damping", "joint_limit_stiffness"):
        value = getattr(c, key)
        if not (math.isfinite(value) and value >= 0):
            raise bad(f"controller.{key}", f"= {value} must be >= 0")
    if not 1 <= c.inertia_refresh_steps <= 50:
        raise bad("controller.inertia_refresh_steps", f"= {c.inertia_refresh_steps} must be in [1, 50]")
    if im.rows < 8 or im.cols < 8:
        raise bad("imaging.rows/cols", "must be at least 8 pixels")
    if scenario.random_seed < 0 or im.seed < 0:
        raise bad("random_seed / imaging.seed", "must be >= 0")
    if not math.isfinite(scenario.probe_mount.yaw_deg):
        raise bad("probe_mount.yaw_deg", "must be finite")
    if not (math.isfinite(im.period_s) and im.period_s > 0):
        raise bad("imaging.period_s", f"= {im.period_s} must be a positive number")
    if not math.isfinite(im.gain_db):
        raise bad("imaging.gain_db", "must be finite (0 keeps the preset's gain)")
    if not (math.isfinite(im.contact_tolerance_mm) and 0 < im.contact_tolerance_mm <= 20):
        raise bad("imaging.contact_tolerance_mm", f"= {im.contact_tolerance_mm} must be in (0, 20] mm")
    for key in ("publish_period_s", "force_arrow_scale_m_per_n"):
        value = getattr(v, key)
        if not (math.isfinite(value) and value > 0):
            raise bad(f"visualization.{key}", f"= {value} must be a positive number")
    for section in (scenario.scan, scenario.planner, scenario.fine_search):
        try:
            section.validate()
        except ConfigError as error:
            raise ConfigError(f"{source}: {error}") from None
    return scenario


def load_scenario(path: str | Path | None = None) -> Scenario:
    """Loads a scenario YAML (a path or a built-in name; None: ``default``) into a :class:`Scenario`.

    Raises:
        ConfigError: the file is missing, is not valid YAML, has an unknown key, a value of the wrong
            type or out of range.  The one-line message names the file and the key.
    """
    from pydrake.common.yaml import yaml_load_typed

    file = resolve_scenario_path(path)
    try:
        text = file.read_text()
    except (OSError, UnicodeDecodeError) as error:
        raise ConfigError(f"cannot read scenario {file}: {error}") from None
    try:
        raw = yaml.safe_load(text)
    except yaml.YAMLError as error:
        mark = getattr(error, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(error, "problem", None) or "invalid YAML"
        raise ConfigError(f"scenario {file} is malformed YAML{where}: {problem}") from None
    if raw is None:
        raw = {}
    _check_keys(raw, Scenario, "", file)
    try:
        scenario = yaml_load_typed(schema=Scenario, data=text, defaults=Scenario())
    except (RuntimeError, ValueError, TypeError, AssertionError) as error:
        message = str(error).strip().splitlines()[0] if str(error).strip() else type(error).__name__
        raise ConfigError(f"scenario {file} has a bad value: {message}") from None
    return validate_scenario(scenario, str(file))
