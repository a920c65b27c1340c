"""Checkpoint recipes (models/recipes/*.yaml, sonographer.models.recipe, scripts/make_checkpoint.py): every
shipped checkpoint has one, each loads and plans valid ``sonographer`` commands, the commands' training
settings equal what the shipped checkpoint records, runs resume, and bad recipes are refused.  A fake runner
stands in for ``sonographer``: nothing here records or trains."""

import json
import re
import shlex
from collections import Counter
from pathlib import Path

import pytest

from sonographer.errors import ConfigError
from sonographer.models.recipe import install_files, load_recipe, parse_recipe, plan

REPOSITORY = Path(__file__).resolve().parents[1]
RECIPES = REPOSITORY / "models" / "recipes"
CHECKPOINTS = REPOSITORY / "models" / "checkpoints"
RECIPE_FILES = sorted(RECIPES.glob("*.yaml"))
SHIPPED = sorted(p.stem for p in CHECKPOINTS.glob("*.pt"))


def parse_command(argv):
    """The real ``sonographer`` parser's namespace for one planned command (fails on an unknown flag)."""
    from sonographer.cli import build_parser

    assert argv[0] == "sonographer"
    return build_parser().parse_args(list(argv[1:]))


def demo_index(name: str) -> tuple[str, int]:
    """("kidney_random_7", 3) from the demonstration name "kidney_random_7_03"."""
    phantom, index = name.rsplit("_", 1)
    return phantom, int(index)


def test_every_shipped_checkpoint_has_a_recipe_and_every_recipe_a_shipped_checkpoint():
    assert len(SHIPPED) == 6
    assert [p.stem for p in RECIPE_FILES] == SHIPPED


@pytest.mark.parametrize("path", RECIPE_FILES, ids=lambda p: p.stem)
def test_a_shipped_recipe_loads_and_plans_valid_commands(path, tmp_path):
    recipe = load_recipe(path)
    assert recipe.checkpoint == path.stem
    steps = plan(recipe, tmp_path / "work")
    kinds = [s.kind for s in steps]
    n_sets, n_seeds = len(recipe.record.sets), len(recipe.train.seeds)
    assert kinds == ["record"] * n_sets + ["train"] * n_seeds + ["ensemble"] * (n_seeds > 1) + ["calibrate"]
    assert not any(s.done for s in steps) and not any("--overwrite" in s.argv for s in steps)
    for step in steps:
        args = parse_command(step.argv)
        assert callable(args.func)
    for demo, step in zip(recipe.record.sets, steps):
        args = parse_command(step.argv)
        assert (args.phantom, args.count, args.seed, args.off_target) == (demo.phantom, demo.count, demo.seed,
                                                                          demo.off_target)
        assert args.mode == "station" and (args.rows, args.cols) == (128, 128)
        assert Path(args.scenario).is_file() and Path(args.scenario).is_relative_to(RECIPES)
    folders = [demo.folder for demo in recipe.record.sets]
    for step in steps[n_sets:]:
        assert parse_command(step.argv).demos == folders if step.kind != "ensemble" else True
    assert install_files(recipe)[0] == (f"{path.stem}.pt", f"{path.stem}.pt")


def test_the_recipes_coupling_scenarios_load_and_differ_in_the_coupling_only():
    from sonographer.scenario import load_scenario

    dry = load_scenario(RECIPES / "scenarios" / "coupling_0p3mm.yaml")
    gel = load_scenario(RECIPES / "scenarios" / "coupling_3mm.yaml")
    assert (dry.imaging.contact_tolerance_mm, gel.imaging.contact_tolerance_mm) == (0.3, 3.0)
    dry.imaging.contact_tolerance_mm = 3.0
    assert dry == gel


def expected_train_config(args) -> dict:
    """The TrainConfig that ``sonographer train`` builds from the parsed flags (as sonographer.cli.train)."""
    from sonographer.models.train import TrainConfig

    kwargs = {"method": args.method, "seed": args.seed, "steps": args.steps, "augment": not args.no_augment}
    for flag, key in (("augment_gain", "augment_gain_p"), ("augment_contact_loss", "augment_contact_loss_p"),
                      ("label_scale_scatter", "label_scale_scatter")):
        if getattr(args, flag) is not None:
            kwargs[key] = getattr(args, flag)
    return TrainConfig(**kwargs).to_dict()


def per_phantom(names) -> Counter:
    return Counter(demo_index(n)[0] for n in names)


@pytest.mark.parametrize("path", RECIPE_FILES, ids=lambda p: p.stem)
def test_a_recipe_states_what_its_shipped_checkpoint_records(path, tmp_path):
    """Training flags, seeds, network, phantoms and their order, selection, cleaning, ensemble shifts and
    calibration of each recipe against the shipped file's own metadata and JSON reports."""
    from sonographer.models.checkpoint import load_checkpoint
    from sonographer.models.networks import NetworkConfig

    recipe = load_recipe(path)
    checkpoint = load_checkpoint(CHECKPOINTS / f"{recipe.checkpoint}.pt")
    steps = plan(recipe, tmp_path)
    trains = [parse_command(s.argv) for s in steps if s.kind == "train"]
    first = trains[0]

    expected = expected_train_config(first)
    recorded = {k: v for k, v in checkpoint.train.items() if k != "device"}
    assert recorded == {k: expected[k] for k in recorded}, "training settings differ from the shipped checkpoint"
    assert set(recorded) >= {"method", "steps", "seed", "augment"}
    network = NetworkConfig(image_size=tuple(first.image_size), channels=tuple(first.channels),
                            pool_rows=first.pool_rows, normalization=first.normalization)
    assert checkpoint.network.to_dict() == network.to_dict()
    assert checkpoint.calibration["fraction"] == recipe.calibrate.fraction

    seeds = [a.seed for a in trains]
    assert seeds == recipe.train.seeds
    if recipe.is_ensemble:
        members = checkpoint.info["members"]
        assert [m["seed"] for m in members] == seeds
        runs = [(m["train_demonstrations"], m["validation_demonstrations"]) for m in members]
    else:
        assert checkpoint.n_members == 1 and checkpoint.train["seed"] == seeds[0]
        runs = [(checkpoint.info["train_demonstrations"], checkpoint.info["validation_demonstrations"])]
    assert checkpoint.member_shift_rows == (recipe.ensemble.shift_rows or None)

    phantoms = [demo.phantom for demo in recipe.record.sets]
    held_out, trained = first.validation, first.select - first.validation
    for train_names, val_names in runs:
        assert per_phantom(train_names) == Counter({p: trained for p in phantoms})
        assert per_phantom(val_names) == Counter({p: held_out for p in phantoms})
    # The calibration lists the training demonstrations in the order of the folders it was given.
    calibration_names = checkpoint.calibration["demonstrations"]
    assert list(dict.fromkeys(demo_index(n)[0] for n in calibration_names)) == phantoms
    counts = {demo.phantom: demo.count for demo in recipe.record.sets}
    lapses = {demo.phantom: set(demo.off_target) for demo in recipe.record.sets}
    for train_names, val_names in runs + [(calibration_names, [])]:
        for phantom, index in map(demo_index, [*train_names, *val_names]):
            assert index < counts[phantom] and index not in lapses[phantom]

    if not recipe.is_ensemble:  # the shipped training report beside it
        report = json.loads((CHECKPOINTS / f"{recipe.checkpoint}.json").read_text())
        assert report["train"] == checkpoint.train and report["method"] == first.method
        [cleaning] = report["cleaning"]
        assert cleaning["phantom"] == phantoms[0] and cleaning["significance"] == first.significance
        assert len(cleaning["kept"]) == recipe.record.sets[0].count
        assert set(recipe.record.sets[0].off_target) <= set(cleaning["rejected"])


def test_a_recipe_that_drifts_from_its_shipped_checkpoint_fails_the_comparison(tmp_path):
    """The comparison above can fail: 3999 steps or another augmentation is not the shipped vessel model."""
    text = (RECIPES / "mi_gpsr_vessel_multi.yaml").read_text()
    from sonographer.models.checkpoint import load_checkpoint

    checkpoint = load_checkpoint(CHECKPOINTS / "mi_gpsr_vessel_multi.pt")
    recorded = {k: v for k, v in checkpoint.train.items() if k != "device"}
    for old, new in (("steps: 6000", "steps: 5999"), ("augment_gain: 0.5", "augment_gain: 0.25")):
        assert old in text
        recipe = parse_recipe(text.replace(old, new), "drifted", RECIPES)
        args = parse_command(next(s for s in plan(recipe, tmp_path) if s.kind == "train").argv)
        expected = expected_train_config(args)
        assert recorded != {k: expected[k] for k in recorded}


# ---- running: a fake sonographer -------------------------------------------------------------------------

class FakeSonographer:
    """Records each step it is asked to run and writes that step's outputs (unless ``fail_at`` or
    ``write`` say otherwise)."""

    def __init__(self, fail_at: int | None = None, status: int = 3, write: bool = True):
        self.calls, self.fail_at, self.status, self.write = [], fail_at, status, write

    def __call__(self, step, cwd: Path) -> int:
        self.calls.append(step)
        if self.fail_at is not None and len(self.calls) == self.fail_at:
            return self.status
        if self.write:
            for output in step.outputs:
                (cwd / output).parent.mkdir(parents=True, exist_ok=True)
                (cwd / output).write_text(f"{step.kind}: {shlex.join(step.argv)}\n")
        return 0


@pytest.fixture
def make_checkpoint():
    """scripts/make_checkpoint.py as a module (scripts are not a package)."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("make_checkpoint", REPOSITORY / "scripts" / "make_checkpoint.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def run(make_checkpoint, recipe: Path, tmp_path: Path, runner, *extra: str) -> tuple[int, str]:
    import io

    out = io.StringIO()
    status = make_checkpoint.main([str(recipe), "--work", str(tmp_path / "work"), "--out", str(tmp_path / "out"),
                                   *extra], runner=runner, stdout=out)
    return status, out.getvalue()


def test_a_run_makes_every_step_in_order_then_installs_and_a_second_run_does_nothing(make_checkpoint, tmp_path):
    recipe_path = RECIPES / "mi_gpsr_heart_multi.yaml"
    fake = FakeSonographer()
    status, _ = run(make_checkpoint, recipe_path, tmp_path, fake)
    assert status == 0
    recipe = load_recipe(recipe_path)
    assert [s.argv for s in fake.calls] == [s.argv for s in plan(recipe, tmp_path / "nothing")]
    work, out = tmp_path / "work" / "mi_gpsr_heart_multi", tmp_path / "out"
    assert sorted(p.name for p in out.iterdir()) == ["mi_gpsr_heart_multi.calibration.json", "mi_gpsr_heart_multi.pt"]
    assert (out / "mi_gpsr_heart_multi.pt").read_bytes() == (work / "mi_gpsr_heart_multi.pt").read_bytes()

    again = FakeSonographer()
    status, printed = run(make_checkpoint, recipe_path, tmp_path, again)
    assert status == 0 and again.calls == [] and "already holds" in printed


def test_an_interrupted_run_resumes_from_the_first_missing_output(make_checkpoint, tmp_path):
    recipe_path = RECIPES / "mi_gpsr_vessel_multi.yaml"
    assert run(make_checkpoint, recipe_path, tmp_path, FakeSonographer())[0] == 0
    work = tmp_path / "work" / "mi_gpsr_vessel_multi"

    (work / "train" / "s2.train.json").unlink()  # a training run stopped before its report
    fake = FakeSonographer()
    assert run(make_checkpoint, recipe_path, tmp_path, fake)[0] == 0
    assert [(s.kind, s.argv[s.argv.index("--seed") + 1] if s.kind == "train" else "") for s in fake.calls] == [
        ("train", "2"), ("ensemble", ""), ("calibrate", "")]
    assert "--overwrite" in fake.calls[0].argv  # its checkpoint exists: resumed or replaced, never refused

    (work / "demos" / "vessel_random_3" / "demos.json").unlink()  # a recording stopped part way
    fake = FakeSonographer()
    assert run(make_checkpoint, recipe_path, tmp_path, fake)[0] == 0
    assert [s.kind for s in fake.calls] == ["record"] + ["train"] * 5 + ["ensemble", "calibrate"]
    assert fake.calls[0].argv[fake.calls[0].argv.index("--phantom") + 1] == "vessel_random_3"
    assert "--overwrite" in fake.calls[0].argv


def test_a_one_network_recipe_installs_its_training_report_beside_the_checkpoint(make_checkpoint, tmp_path):
    fake = FakeSonographer()
    assert run(make_checkpoint, RECIPES / "mi_gpsr_kidney.yaml", tmp_path, fake)[0] == 0
    assert [s.kind for s in fake.calls] == ["record", "train", "calibrate"]
    out = tmp_path / "out"
    assert sorted(p.name for p in out.iterdir()) == ["mi_gpsr_kidney.calibration.json", "mi_gpsr_kidney.json",
                                                     "mi_gpsr_kidney.pt"]
    assert (out / "mi_gpsr_kidney.json").read_text().startswith("train: sonographer train ")


def test_a_failed_step_stops_the_run_with_its_status_and_installs_nothing(make_checkpoint, tmp_path, capsys):
    fake = FakeSonographer(fail_at=2, status=3)
    status, _ = run(make_checkpoint, RECIPES / "mi_gpsr_heart.yaml", tmp_path, fake)
    assert status == 3 and len(fake.calls) == 2 and not (tmp_path / "out").exists()
    assert "step 2 (train) failed with exit status 3" in capsys.readouterr().err

    silent = FakeSonographer(write=False)  # exits 0 without writing its outputs
    status, _ = run(make_checkpoint, RECIPES / "mi_gpsr_heart.yaml", tmp_path / "fresh", silent)
    assert status == 1 and len(silent.calls) == 1
    assert "did not write demos/heart_seen/demos.json" in capsys.readouterr().err


def test_dry_run_prints_the_commands_and_touches_nothing(make_checkpoint, tmp_path):
    fake = FakeSonographer()
    status, printed = run(make_checkpoint, RECIPES / "mi_gpsr_kidney_multi.yaml", tmp_path, fake, "--dry-run")
    assert status == 0 and fake.calls == [] and not (tmp_path / "work").exists()
    commands = [line for line in printed.splitlines() if line.startswith("sonographer ")]
    assert len(commands) == 19 + 5 + 1 + 1
    assert commands[-2].startswith("sonographer reward ensemble") and "--shift-rows -2 -1 0 1 2" in commands[-2]
    assert sum(line.startswith("cp ") for line in printed.splitlines()) == 2


def test_all_plans_every_recipe(make_checkpoint, tmp_path):
    import io

    out = io.StringIO()
    assert make_checkpoint.main(["--all", "--dry-run", "--work", str(tmp_path)], runner=FakeSonographer(),
                                stdout=out) == 0
    assert re.findall(r"^# (\S+) \(", out.getvalue(), re.M) == SHIPPED


# ---- refusing bad recipes --------------------------------------------------------------------------------

MINIMAL = """checkpoint: tiny
record:
  scenario: default
  sets:
    - {phantom: vessel_seen, count: 4, seed: 0, off_target: [3]}
    - {phantom: vessel_random_1, count: 4, seed: 1}
train:
  method: mi-gpsr
  steps: 10
  seeds: [0, 1]
  select: 3
ensemble:
  shift_rows: [-1, 1]
"""


def test_the_minimal_recipe_is_valid():
    recipe = parse_recipe(MINIMAL, "tiny.yaml")
    assert recipe.is_ensemble and recipe.record.sets[1].folder == "demos/vessel_random_1"


@pytest.mark.parametrize("old, new, message", [
    ("checkpoint: tiny", "checkpoint: tiny\ncolour: blue", "unknown key 'colour'"),
    ("seed: 1}", "seed: 1, sed: 2}", "unknown key 'record.sets[1].sed'"),
    ("  steps: 10", "  stepz: 10", "unknown key 'train.stepz'"),
    ("  steps: 10\n", "", "train needs the key 'steps'"),
    ("  scenario: default\n", "", "record needs the key 'scenario'"),
    ("count: 4, seed: 0", "count: four, seed: 0", "bad value"),
    ("method: mi-gpsr", "method: mi-gspr", "train.method"),
    ("vessel_random_1", "vessel_rnadom_1", "record.sets[1].phantom"),
    ("off_target: [3]", "off_target: [4]", "record.sets[0].off_target"),
    ("shift_rows: [-1, 1]", "shift_rows: [-1, 0, 1]", "ensemble.shift_rows"),
    ("shift_rows: [-1, 1]", "shift_rows: [-1, 20]", "exceed +-16 rows"),
    ("scenario: default", "scenario: missing.yaml", "record.scenario file missing.yaml not found"),
    ("scenario: default", "scenario: nowhere", "record.scenario 'nowhere'"),
    ("select: 3", "select: 5", "train.select"),
    ("select: 3", "select: 3\n  validation: 3", "train.validation"),
    ("seeds: [0, 1]", "seeds: [1, 1]", "train.seeds"),
    ("checkpoint: tiny", "checkpoint: tiny.pt", "checkpoint"),
    ("seed: 1}", "seed: 1}\n    - {phantom: vessel_seen, count: 4, seed: 5}", "twice"),
    ("  sets:", "  fan_deg: [6]\n  sets:", "record.fan_deg"),
    ("  select: 3", "  select: 3\n  augment_gain: 1.5", "train.augment_gain"),
    ("  select: 3", "  select: 3\n  image_size: [60, 64]", "train.image_size"),
    ("checkpoint: tiny", "checkpoint: [tiny", "malformed YAML"),
])
def test_a_bad_recipe_is_refused_with_a_one_line_config_error(old, new, message):
    assert old in MINIMAL
    with pytest.raises(ConfigError) as error:
        parse_recipe(MINIMAL.replace(old, new, 1), "tiny.yaml")
    assert message in str(error.value) and str(error.value).startswith("tiny.yaml")
    assert "\n" not in str(error.value)


def test_the_script_reports_a_bad_recipe_in_one_line_and_exits_2(make_checkpoint, tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text(MINIMAL.replace("method: mi-gpsr", "method: nope"))
    status, _ = run(make_checkpoint, bad, tmp_path, FakeSonographer())
    err = capsys.readouterr().err.strip()
    assert status == 2 and err.startswith("make_checkpoint: error: ") and "train.method" in err
    assert len(err.splitlines()) == 1
    assert run(make_checkpoint, tmp_path / "absent.yaml", tmp_path, FakeSonographer())[0] == 2
