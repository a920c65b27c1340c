"""Checkpoint recipes: one YAML file per shipped reward checkpoint (``models/recipes/<checkpoint>.yaml``) that
states everything that makes it, and the ordered ``sonographer`` commands that carry it out.

A recipe names the demonstration sets to record, the cleaning and selection, the training runs (one per
seed), the ensemble of those runs, the calibration and the output checkpoint.  Every key is checked when
it is loaded: an unknown key, a missing required key, a value of the wrong type or out of range raises a
one-line :class:`~sonographer.errors.ConfigError` naming the file and the key.  Format::

    checkpoint: mi_gpsr_vessel        # output stem: <out>/mi_gpsr_vessel.pt and its .json reports
    record:                           # settings shared by every set, then the sets
      mode: station                   # "station" (iiwa + live image synthesizer) or "kinematic"
      rows: 128                       # image size, pixels
      cols: 128
      scenario: scenarios/coupling_0p3mm.yaml   # required: a built-in scenario name, or a YAML path
                                                # relative to the recipe file
      fan_deg: []                     # [] (no fan) or [MIN, MAX]: the expert fans the probe, degrees
      sets:                           # required, at least one
        - {phantom: vessel_seen, count: 10, seed: 0, off_target: [9]}   # name (folder) defaults to phantom;
                                                                         # gain_db: 0 keeps the preset's gain
    train:
      method: mi-gpsr                 # required: ptr, gpsr or mi-gpsr
      steps: 4000                     # required
      seeds: [0]                      # required: one training run per seed, on every recorded set
      clean: true                     # final-pose cleaning per phantom ...
      significance: 0.05              # ... at this significance level
      select: 0                       # clean demonstrations drawn per phantom (0: all; the paper: 6)
      validation: 1                   # of which held out per phantom for validation
      image_size: [64, 64]            # network input, pixels
      channels: [16, 32, 64, 64]      # encoder widths
      pool_rows: false                # depth-invariant task encoder
      normalization: unit             # unit or standardize
      augment: true                   # the paper's augmentation
      augment_gain: 0                 # display-gain augmentation probability (0: off)
      augment_contact_loss: 0         # partial-contact-loss augmentation probability (0: off)
      label_scale_scatter: 0          # soft pair labels at F x the end-pose scatter (0: hard labels)
    ensemble:
      shift_rows: []                  # [] or one whole number of rows per seed (test-time depth shifts)
    calibrate:
      fraction: 0.1                   # nearest / farthest frame fraction mapped to 1 / 0

Defaults (shown above) are those of the ``sonographer`` commands; the planned commands spell every setting
out all the same (an augmentation or soft labelling at 0 by leaving its flag out).  Work-folder layout (every command runs in the work folder, so reports carry
relative paths)::

    demos/<set>/                 one recorded set; complete once its demos.json is written
    train/s<seed>.pt             one training run; train/s<seed>.train.json is written when it finishes
    ensemble.pt, ensemble.json   the seed ensemble, when there is more than one seed
    <checkpoint>.pt              the calibrated checkpoint; <checkpoint>.calibration.json its report

A step is done when all its outputs exist and none of its inputs is made by a step still to run, so an
interrupted run resumes where it stopped (an unfinished training run resumes from its own checkpoint).
The install step then copies ``<checkpoint>.pt``, ``<checkpoint>.calibration.json`` and, for a recipe of
one network, its training report as ``<checkpoint>.json`` into the output folder.
"""

# No ``from __future__ import annotations``: yaml_load_typed reads the dataclasses' field types as types.
import dataclasses
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import yaml

from sonographer.errors import ConfigError

METHODS = ("ptr", "gpsr", "mi-gpsr")
MODES = ("station", "kinematic")
NORMALIZATIONS = ("unit", "standardize")
MAX_SHIFT_FRACTION = 0.125  # as sonographer.models.checkpoint: a row shift is at most this fraction of the rows
_STEM = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")


@dataclass
class DemoSet:
    """One demonstration set (``sonographer demos record``).

    Attributes:
        phantom: built-in phantom name or ``<kind>_random_<seed>``.
        count: number of demonstrations.
        seed: base seed of the scripted expert.
        name: folder name under ``demos/`` ("" = the phantom's name).
        off_target: indices of demonstrations that end off target (lapses that cleaning should reject).
        gain_db: display gain, dB (0 keeps the preset's gain).
    """

    phantom: str = ""
    count: int = 0
    seed: int = 0
    name: str = ""
    off_target: list[int] = field(default_factory=list)
    gain_db: float = 0.0

    @property
    def folder(self) -> str:
        """The set's folder, relative to the work folder."""
        return f"demos/{self.name or self.phantom}"


@dataclass
class RecordSettings:
    """Recording settings shared by every set, and the sets.

    Attributes:
        mode: "station" (the simulated iiwa with the live image synthesizer) or "kinematic".
        rows, cols: image size, pixels.
        scenario: built-in scenario name or YAML file (a path relative to the recipe; made absolute on load).
        fan_deg: [] or [MIN, MAX]: range of the expert's fanning tilts about the probe's long axis, degrees.
        sets: the :class:`DemoSet` list, recorded in order; every set is a training set.
    """

    mode: str = "station"
    rows: int = 128
    cols: int = 128
    scenario: str = ""
    fan_deg: list[float] = field(default_factory=list)
    sets: list[DemoSet] = field(default_factory=list)


@dataclass
class TrainSettings:
    """The training runs (``sonographer train``), one per seed, on every recorded set.

    Attributes: as the module docstring's ``train`` section; probabilities in [0, 1], sizes in pixels.
    """

    method: str = "mi-gpsr"
    steps: int = 0
    seeds: list[int] = field(default_factory=list)
    clean: bool = True
    significance: float = 0.05
    select: int = 0
    validation: int = 1
    image_size: list[int] = field(default_factory=lambda: [64, 64])
    channels: list[int] = field(default_factory=lambda: [16, 32, 64, 64])
    pool_rows: bool = False
    normalization: str = "unit"
    augment: bool = True
    augment_gain: float = 0.0
    augment_contact_loss: float = 0.0
    label_scale_scatter: float = 0.0


@dataclass
class EnsembleSettings:
    """How the seeds' networks are combined (``sonographer reward ensemble``).

    Attributes:
        shift_rows: [] (plain mean) or one whole number of rows per seed: that network scores the image
            shifted up by it (down when negative).
    """

    shift_rows: list[int] = field(default_factory=list)


@dataclass
class CalibrateSettings:
    """The monotonic reward calibration (``sonographer reward calibrate``) on the training demonstrations.

    Attributes:
        fraction: fraction of nearest / farthest frames whose median raw reward maps to 1 / 0.
    """

    fraction: float = 0.1


@dataclass
class Recipe:
    """A checkpoint recipe (see the module docstring)."""

    checkpoint: str = ""
    record: RecordSettings = field(default_factory=RecordSettings)
    train: TrainSettings = field(default_factory=TrainSettings)
    ensemble: EnsembleSettings = field(default_factory=EnsembleSettings)
    calibrate: CalibrateSettings = field(default_factory=CalibrateSettings)

    @property
    def is_ensemble(self) -> bool:
        """True when the checkpoint averages several networks (more than one seed)."""
        return len(self.train.seeds) > 1


_REQUIRED = {Recipe: ("checkpoint", "record", "train"), RecordSettings: ("scenario", "sets"),
             DemoSet: ("phantom", "count", "seed"), TrainSettings: ("method", "steps", "seeds")}
_NESTED = {(Recipe, "record"): RecordSettings, (Recipe, "train"): TrainSettings,
           (Recipe, "ensemble"): EnsembleSettings, (Recipe, "calibrate"): CalibrateSettings}
_LISTS = {(RecordSettings, "sets"): DemoSet}


def _check_keys(data: Any, schema: type, where: str, source: str) -> None:
    """ConfigError for the first unknown or missing key of ``data`` against ``schema`` (recursively)."""
    label = where or "the top level"
    if not isinstance(data, dict):
        raise ConfigError(f"{source}: {label} must be a mapping, got {type(data).__name__}")
    known = [f.name for f in dataclasses.fields(schema)]
    for key, value in data.items():
        name = f"{where}.{key}" if where else str(key)
        if key not in known:
            raise ConfigError(f"{source}: unknown key {name!r} (known here: {', '.join(known)})")
        if (schema, key) in _NESTED:
            _check_keys(value if value is not None else {}, _NESTED[schema, key], name, source)
        elif (schema, key) in _LISTS:
            if not isinstance(value, list):
                raise ConfigError(f"{source}: {name} must be a list, got {type(value).__name__}")
            for k, item in enumerate(value):
                _check_keys(item, _LISTS[schema, key], f"{name}[{k}]", source)
    for key in _REQUIRED.get(schema, ()):
        if key not in data:
            raise ConfigError(f"{source}: {label} needs the key {key!r}")


def parse_recipe(text: str, source: str = "recipe", base: Path | None = None) -> Recipe:
    """A validated :class:`Recipe` from YAML ``text``; scenario paths are resolved against ``base`` (the
    recipe's folder; default: the working directory).  ConfigError (one line, naming ``source``) otherwise."""
    from pydrake.common.yaml import yaml_load_typed

    try:
        raw = yaml.safe_load(text)
    except yaml.YAMLError as error:
        mark = getattr(error, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        raise ConfigError(f"{source} is malformed YAML{where}: "
                          f"{getattr(error, 'problem', None) or 'invalid YAML'}") from None
    _check_keys(raw if raw is not None else {}, Recipe, "", source)
    try:
        recipe = yaml_load_typed(schema=Recipe, data=text, defaults=Recipe())
    except (RuntimeError, ValueError, TypeError, AssertionError) as error:
        message = str(error).strip().splitlines()[0] if str(error).strip() else type(error).__name__
        raise ConfigError(f"{source} has a bad value: {message}") from None
    return validate_recipe(recipe, source, base)


def load_recipe(path: str | Path) -> Recipe:
    """Loads and validates the recipe file ``path`` (see :func:`parse_recipe`)."""
    path = Path(path)
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as error:
        raise ConfigError(f"cannot read recipe {path}: {error.strerror or error}") from None
    return parse_recipe(text, str(path), path.resolve().parent)


def _known_phantom(name: str) -> bool:
    from sonographer.imaging.phantoms import list_phantoms
    from sonographer.imaging.random_phantoms import parse_random_phantom_name

    return name in list_phantoms(include_calibration=True) or parse_random_phantom_name(name) is not None


def _resolve_scenario(scenario: str, source: str, base: Path | None) -> str:
    """An absolute path for a scenario file (relative to ``base``), or the built-in name unchanged."""
    from sonographer.scenario import builtin_scenarios

    if scenario.endswith((".yaml", ".yml")):
        path = Path(scenario) if Path(scenario).is_absolute() else (base or Path.cwd()) / scenario
        if not path.is_file():
            raise ConfigError(f"{source}: record.scenario file {scenario} not found (paths are relative to "
                              "the recipe)")
        return str(path.resolve())
    if scenario not in builtin_scenarios():
        raise ConfigError(f"{source}: record.scenario {scenario!r} is neither a .yaml file nor a built-in "
                          f"scenario ({', '.join(builtin_scenarios())})")
    return scenario


def validate_recipe(recipe: Recipe, source: str = "recipe", base: Path | None = None) -> Recipe:
    """Checks value ranges and cross-references; resolves scenario paths.  Returns ``recipe``."""
    def bad(key: str, why: str) -> ConfigError:
        return ConfigError(f"{source}: {key} {why}")

    def probability(key: str, value: float) -> None:
        if not (math.isfinite(value) and 0.0 <= value <= 1.0):
            raise bad(key, f"= {value} must be a probability in [0, 1]")

    if not _STEM.match(recipe.checkpoint) or recipe.checkpoint.endswith(".pt"):
        raise bad("checkpoint", f"= {recipe.checkpoint!r} must be a file stem (letters, digits, _ . -; no .pt)")
    rec, tr = recipe.record, recipe.train
    if rec.mode not in MODES:
        raise bad("record.mode", f"= {rec.mode!r} must be one of {', '.join(MODES)}")
    if rec.rows < 8 or rec.cols < 8:
        raise bad("record.rows/cols", "must be at least 8 pixels")
    if rec.fan_deg and not (len(rec.fan_deg) == 2 and 0.0 <= rec.fan_deg[0] <= rec.fan_deg[1] <= 30.0):
        raise bad("record.fan_deg", f"= {rec.fan_deg} must be [] or [MIN, MAX] with 0 <= MIN <= MAX <= 30 degrees")
    rec.scenario = _resolve_scenario(rec.scenario, source, base)
    if not rec.sets:
        raise bad("record.sets", "must name at least one demonstration set")
    folders = set()
    for k, s in enumerate(rec.sets):
        where = f"record.sets[{k}]"
        if not _known_phantom(s.phantom):
            raise bad(f"{where}.phantom", f"= {s.phantom!r} is not a built-in or <kind>_random_<seed> phantom")
        if s.name and not _STEM.match(s.name):
            raise bad(f"{where}.name", f"= {s.name!r} must be a folder name (letters, digits, _ . -)")
        if s.count < 1:
            raise bad(f"{where}.count", f"= {s.count} must be at least 1")
        if s.seed < 0:
            raise bad(f"{where}.seed", f"= {s.seed} must be >= 0")
        if any(not 0 <= i < s.count for i in s.off_target) or len(set(s.off_target)) != len(s.off_target):
            raise bad(f"{where}.off_target", f"= {s.off_target} must be distinct indices in [0, {s.count})")
        if not (math.isfinite(s.gain_db) and s.gain_db >= 0.0):
            raise bad(f"{where}.gain_db", f"= {s.gain_db} must be >= 0 dB (0 keeps the preset's gain)")
        if s.folder in folders:
            raise bad(f"{where}", f"records into {s.folder} twice; give the sets distinct names")
        folders.add(s.folder)
    if tr.method not in METHODS:
        raise bad("train.method", f"= {tr.method!r} must be one of {', '.join(METHODS)}")
    if tr.steps < 1:
        raise bad("train.steps", f"= {tr.steps} must be at least 1")
    if not tr.seeds or min(tr.seeds) < 0 or len(set(tr.seeds)) != len(tr.seeds):
        raise bad("train.seeds", f"= {tr.seeds} must be one or more distinct seeds >= 0")
    if not 0.0 < tr.significance < 1.0:
        raise bad("train.significance", f"= {tr.significance} must be in (0, 1)")
    if tr.select < 0 or tr.validation < 0:
        raise bad("train.select/validation", "must be >= 0")
    if tr.select and tr.validation >= tr.select:
        raise bad("train.validation", f"= {tr.validation} must be below train.select = {tr.select}")
    if tr.select and any(tr.select > s.count for s in rec.sets):
        raise bad("train.select", f"= {tr.select} exceeds the count of a recorded set")
    if not tr.channels or min(tr.channels) < 1:
        raise bad("train.channels", f"= {tr.channels} must be one or more positive widths")
    factor = 2 ** len(tr.channels)
    if len(tr.image_size) != 2 or any(v <= 0 or v % factor for v in tr.image_size):
        raise bad("train.image_size", f"= {tr.image_size} must be two positive multiples of {factor}")
    if tr.normalization not in NORMALIZATIONS:
        raise bad("train.normalization", f"= {tr.normalization!r} must be one of {', '.join(NORMALIZATIONS)}")
    probability("train.augment_gain", tr.augment_gain)
    probability("train.augment_contact_loss", tr.augment_contact_loss)
    if not (math.isfinite(tr.label_scale_scatter) and tr.label_scale_scatter >= 0.0):
        raise bad("train.label_scale_scatter", f"= {tr.label_scale_scatter} must be >= 0 (0: hard labels)")
    shifts = recipe.ensemble.shift_rows
    if shifts:
        if len(shifts) != len(tr.seeds) or len(tr.seeds) < 2:
            raise bad("ensemble.shift_rows", f"= {shifts} needs one shift per seed and two or more seeds "
                                             f"(train.seeds has {len(tr.seeds)})")
        limit = int(MAX_SHIFT_FRACTION * rec.rows)
        if any(abs(v) > limit for v in shifts):
            raise bad("ensemble.shift_rows", f"= {shifts} exceed +-{limit} rows ({MAX_SHIFT_FRACTION:g} of "
                                             f"{rec.rows} rows)")
    if not 0.0 < recipe.calibrate.fraction <= 0.5:
        raise bad("calibrate.fraction", f"= {recipe.calibrate.fraction} must be in (0, 0.5]")
    return recipe


@dataclass(frozen=True)
class Step:
    """One ``sonographer`` command of a recipe.

    Attributes:
        kind: "record", "train", "ensemble" or "calibrate".
        argv: the command, starting with ``sonographer``; paths relative to the work folder.
        outputs: files it writes (relative to the work folder); all present means done.
        inputs: work-folder files it reads.
        done: its outputs exist and no input is made by a step still to run.
    """

    kind: str
    argv: tuple[str, ...]
    outputs: tuple[str, ...]
    inputs: tuple[str, ...]
    done: bool = False


def _num(value: float) -> str:
    """A number as a command-line word: whole numbers without a decimal point, others exactly."""
    value = float(value)
    return str(int(value)) if value.is_integer() else repr(value)


def _record_argv(settings: RecordSettings, demo: DemoSet, overwrite: bool) -> tuple[str, ...]:
    argv = ["sonographer", "demos", "record", "--phantom", demo.phantom, "--count", str(demo.count),
            "--seed", str(demo.seed)]
    if demo.off_target:
        argv += ["--off-target", *map(str, demo.off_target)]
    if demo.gain_db:
        argv += ["--gain-db", _num(demo.gain_db)]
    argv += ["--rows", str(settings.rows), "--cols", str(settings.cols), f"--{settings.mode}"]
    if settings.fan_deg:
        argv += ["--fan-deg", *map(_num, settings.fan_deg)]
    argv += ["--scenario", settings.scenario, "--out", demo.folder]
    return tuple(argv + (["--overwrite"] if overwrite else []))


def _train_argv(train: TrainSettings, folders: list[str], seed: int, out: str, report: str,
                overwrite: bool) -> tuple[str, ...]:
    argv = ["sonographer", "train", "--method", train.method, "--demos", *folders, "--out", out, "--report", report,
            "--select", str(train.select), "--validation", str(train.validation), "--steps", str(train.steps),
            "--image-size", *map(str, train.image_size), "--channels", *map(str, train.channels)]
    if train.pool_rows:
        argv.append("--pool-rows")
    argv += ["--normalization", train.normalization]
    argv += ["--significance", _num(train.significance)] if train.clean else ["--no-clean"]
    if not train.augment:
        argv.append("--no-augment")
    for flag, value in (("--augment-gain", train.augment_gain), ("--augment-contact-loss", train.augment_contact_loss),
                        ("--label-scale-scatter", train.label_scale_scatter)):
        if value:
            argv += [flag, _num(value)]
    argv += ["--seed", str(seed)]
    return tuple(argv + (["--overwrite"] if overwrite else []))


def run_paths(seed: int) -> tuple[str, str]:
    """(checkpoint, report) of the training run with ``seed``, relative to the work folder."""
    return f"train/s{seed}.pt", f"train/s{seed}.train.json"


def plan(recipe: Recipe, work: str | Path, exists: Callable[[Path], bool] | None = None) -> list[Step]:
    """The recipe's ``sonographer`` commands in order, each marked done or not for the work folder ``work``.

    ``exists(path)`` tells whether a file or folder exists (default :meth:`pathlib.Path.exists`); nothing
    is written.  A step still to run gets ``--overwrite`` where its output already exists (a record step's
    folder holds an incomplete recording, a training run's checkpoint is unfinished or lacks its report):
    replacing it is then the point, and an unfinished training run resumes from it all the same."""
    work = Path(work)
    exists = exists or Path.exists
    here = lambda rel: exists(work / rel)  # noqa: E731
    steps: list[Step] = []
    pending: set[str] = set()

    def add(kind: str, make_argv: Callable[[bool], tuple[str, ...]], outputs: tuple[str, ...],
            inputs: tuple[str, ...], replaces: str = "") -> None:
        """Appends one step; ``make_argv(overwrite)`` builds its command, ``replaces`` is the output
        that needs ``--overwrite`` when it exists and the step runs."""
        done = all(here(o) for o in outputs) and not pending.intersection(inputs)
        if not done:
            pending.update(outputs)
        steps.append(Step(kind, make_argv(not done and bool(replaces) and here(replaces)), outputs, inputs, done))

    folders = [demo.folder for demo in recipe.record.sets]
    for demo in recipe.record.sets:
        add("record", lambda overwrite: _record_argv(recipe.record, demo, overwrite),
            (f"{demo.folder}/demos.json",), (), replaces=demo.folder)
    markers = tuple(f"{f}/demos.json" for f in folders)
    models = []
    for seed in recipe.train.seeds:
        out, report = run_paths(seed)
        add("train", lambda overwrite: _train_argv(recipe.train, folders, seed, out, report, overwrite),
            (out, report), markers, replaces=out)
        models.append(out)
    model = models[0]
    if recipe.is_ensemble:
        argv = ["sonographer", "reward", "ensemble", "--models", *models, "--out", "ensemble.pt"]
        if recipe.ensemble.shift_rows:
            argv += ["--shift-rows", *map(str, recipe.ensemble.shift_rows)]
        argv += ["--report", "ensemble.json"]
        add("ensemble", lambda _: tuple(argv), ("ensemble.pt", "ensemble.json"), tuple(models))
        model = "ensemble.pt"
    name = recipe.checkpoint
    calibrate = ("sonographer", "reward", "calibrate", "--model", model, "--demos", *folders, "--out", f"{name}.pt",
                 "--fraction", _num(recipe.calibrate.fraction), "--report", f"{name}.calibration.json")
    add("calibrate", lambda _: calibrate, (f"{name}.pt", f"{name}.calibration.json"), (model, *markers))
    return steps


def install_files(recipe: Recipe) -> list[tuple[str, str]]:
    """(work-folder file, file name in the output folder) pairs that the install step copies: the
    calibrated checkpoint, its calibration report and, for one network, its training report."""
    name = recipe.checkpoint
    pairs = [(f"{name}.pt", f"{name}.pt"), (f"{name}.calibration.json", f"{name}.calibration.json")]
    if not recipe.is_ensemble:
        pairs.append((run_paths(recipe.train.seeds[0])[1], f"{name}.json"))
    return pairs


def installed(recipe: Recipe, work: str | Path, out_dir: str | Path) -> bool:
    """True when every install file in ``out_dir`` has the same bytes as its work-folder source."""
    for source, target in install_files(recipe):
        src, dst = Path(work) / source, Path(out_dir) / target
        if not (src.is_file() and dst.is_file() and src.stat().st_size == dst.stat().st_size
                and src.read_bytes() == dst.read_bytes()):
            return False
    return True
