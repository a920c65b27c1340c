"""Bad input a careless user might give is refused before work starts, and no input is ever lost.

Each refused case asserts exit code 2, exactly one line on stderr that starts with ``sonographer`` (the
command's own error line; argparse's usage errors are one line too), no traceback, and that no input file
changed (sha256 of every file before and after).  Inputs are short kinematic recordings
(:func:`conftest.record_quick_demos`) and small synthetic checkpoints.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import stat
from pathlib import Path

import pytest
import torch

from conftest import record_quick_demos
from sonographer.cli import main
from sonographer.errors import DataError, SonographerError
from sonographer.models.checkpoint import Checkpoint, load_checkpoint, save_checkpoint
from sonographer.models.networks import NetworkConfig, build_model

NET = NetworkConfig(image_size=(16, 16), channels=(4, 8), latent_dim=4, reward_hidden=(8,))
SMALL_TRAIN = ["--steps", "4", "--image-size", "16", "16", "--channels", "4", "8", "--latent", "4", "--no-clean",
               "--device", "cpu"]


# ------------------------------------------------------------------------------------------ helpers
def run(argv: list[str], capsys) -> tuple[int, str]:
    """(exit code, stderr) of ``sonographer argv`` run in this process (argparse's exit included)."""
    capsys.readouterr()
    try:
        code = main(argv)
    except SystemExit as exit_:
        code = exit_.code
    return code, capsys.readouterr().err


def assert_refused(result: tuple[int, str], needle: str | None = None) -> str:
    """Exit code 2, one line on stderr starting ``sonographer`` (holding ``needle``), no traceback."""
    code, err = result
    lines = [line for line in err.splitlines() if line.strip()]
    assert code == 2, (code, err)
    assert "Traceback" not in err, err
    assert len(lines) == 1 and lines[0].startswith("sonographer") and "error" in lines[0], err
    if needle is not None:
        assert needle in lines[0], err
    return lines[0]


def snapshot(*roots: Path) -> dict[str, str]:
    """sha256 of every file under ``roots`` (files or folders), by path."""
    hashes = {}
    for root in roots:
        files = [root] if root.is_file() else sorted(p for p in root.rglob("*") if p.is_file())
        for path in files:
            hashes[str(path)] = hashlib.sha256(path.read_bytes()).hexdigest()
    return hashes


@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    """A folder D of two short vessel recordings (32 x 32) and a small finished checkpoint for them."""
    base = tmp_path_factory.mktemp("inputs")
    demos = record_quick_demos(base / "D", "vessel_seen", 1, rows=32, cols=32)
    torch.manual_seed(0)
    ckpt = base / "ck.pt"
    save_checkpoint(ckpt, Checkpoint("mi-gpsr", NET, (32, 32), build_model("mi-gpsr", NET).state_dict(),
                                     train={"seed": 0},
                                     info={"train_demonstrations": ["vessel_seen_00", "vessel_seen_01"]}))
    return base, demos, ckpt


@pytest.fixture
def untouched(inputs):
    """Asserts after the test that no file of the inputs changed."""
    base = inputs[0]
    before = snapshot(base)
    yield inputs
    assert snapshot(base) == before


# ----------------------------------------------------------------------------------- data loss
def test_train_report_naming_a_recording_inside_the_demos_folder_is_refused(untouched, tmp_path, capsys):
    _, demos, _ = untouched
    line = assert_refused(run(["train", "--method", "ptr", "--demos", str(demos), "--out", str(tmp_path / "ck.pt"),
                               "--report", str(demos / "vessel_seen_01.igs.mha"), *SMALL_TRAIN], capsys),
                          "inside the input folder")
    assert "--report" in line and not (tmp_path / "ck.pt").exists()


def test_demos_clean_report_naming_a_recording_is_refused(untouched, capsys):
    _, demos, _ = untouched
    assert_refused(run(["demos", "clean", "--demos", str(demos), "--report", str(demos / "vessel_seen_01.igs.mha")],
                       capsys), "inside the input folder")


def test_reward_evaluate_report_naming_a_recording_is_refused(untouched, capsys):
    _, demos, ckpt = untouched
    assert_refused(run(["reward", "evaluate", "--model", str(ckpt), "--demos", str(demos),
                        "--report", str(demos / "vessel_seen_00.igs.mha")], capsys), "inside the input folder")


def test_reward_calibrate_out_naming_a_recording_or_the_model_is_refused(untouched, capsys):
    _, demos, ckpt = untouched
    assert_refused(run(["reward", "calibrate", "--model", str(ckpt), "--demos", str(demos),
                        "--out", str(demos / "demos.json")], capsys), "inside the input folder")
    assert_refused(run(["reward", "calibrate", "--model", str(ckpt), "--demos", str(demos), "--out", str(ckpt)],
                       capsys), "is also an input")


def test_output_checks_run_before_work(tmp_path):
    from sonographer.reporting import check_output_path

    afile = tmp_path / "a.json"
    afile.write_text("{}")
    with pytest.raises(SonographerError, match="is a file, so no folder"):
        check_output_path(afile / "sub" / "r.json")
    with pytest.raises(SonographerError, match="is a folder"):
        check_output_path(tmp_path)
    with pytest.raises(SonographerError, match=r"ending in \.json"):
        check_output_path(tmp_path / "r.txt", suffixes=(".json",), flag="--report")
    link = tmp_path / "link.json"
    link.symlink_to(afile)
    with pytest.raises(SonographerError, match="is also an input"):
        check_output_path(link, [afile])
    assert check_output_path(tmp_path / "new" / "r.json", [tmp_path / "a.json"], suffixes=(".json",)).name == "r.json"


def _record(folder: Path, seed: int, count: int, overwrite: bool = False):
    from sonographer.demos.expert import ExpertConfig
    from sonographer.demos.recording import RecordConfig, record_demonstrations

    config = RecordConfig("vessel_seen", count=count, seed=seed, rows=32, cols=32, mode="kinematic",
                          expert=ExpertConfig(rate_hz=5.0, hold_s=0.4))
    return record_demonstrations(config, folder, show_progress=False, overwrite=overwrite)


def test_overwrite_with_fewer_demonstrations_leaves_only_the_new_recording(tmp_path):
    out = tmp_path / "demos"
    _record(out, 1, 3)
    assert len(list(out.glob("*.igs.mha"))) == 3
    _record(out, 2, 1, overwrite=True)
    assert sorted(p.name for p in out.iterdir()) == ["demos.json", "vessel_seen_00.igs.mha"]
    assert [d["file"] for d in json.loads((out / "demos.json").read_text())["demonstrations"]] == \
        ["vessel_seen_00.igs.mha"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["demos"]  # no hidden sibling left behind


def test_overwrite_refuses_a_folder_with_other_files(tmp_path):
    out = tmp_path / "demos"
    _record(out, 1, 3)
    (out / "notes.txt").write_text("mine")
    with pytest.raises(SonographerError, match="notes.txt, which are not a recording"):
        _record(out, 2, 1, overwrite=True)
    assert (out / "notes.txt").read_text() == "mine" and len(list(out.glob("*.igs.mha"))) == 3


@pytest.mark.parametrize("point", ["second file", "listing", "exchange", "fallback swap"])
def test_an_interrupt_during_overwrite_leaves_the_old_or_the_new_recording(tmp_path, capsys, monkeypatch, point):
    import sonographer.demos.recording as recording
    import sonographer.reporting as reporting
    import sonographer.tracked.sequence as sequence

    out = tmp_path / "demos"
    _record(out, 1, 3)
    old = snapshot(out)
    calls = []

    def interrupt_on(module, name, nth=1):
        original = getattr(module, name)

        def step(*args, **kwargs):
            calls.append(name)
            if calls.count(name) == nth:
                raise KeyboardInterrupt
            return original(*args, **kwargs)
        monkeypatch.setattr(module, name, step)

    if point == "second file":
        interrupt_on(sequence, "write_sequence", 2)
    elif point == "listing":
        interrupt_on(reporting, "write_json_report")
    elif point == "exchange":
        original = recording.exchange_folders

        def exchange_then_interrupt(a, b):  # the signal arrives right after the exchange
            if not original(a, b):
                pytest.skip("no atomic folder exchange on this system")
            raise KeyboardInterrupt
        monkeypatch.setattr(recording, "exchange_folders", exchange_then_interrupt)
    else:  # no atomic exchange: two renames; the interrupt hits the second one
        monkeypatch.setattr(recording, "exchange_folders", lambda a, b: False)
        real_rename = os.rename

        def rename(src, dst):
            if Path(src).name.startswith(".demos.recording-"):
                raise KeyboardInterrupt
            return real_rename(src, dst)
        monkeypatch.setattr(recording.os, "rename", rename)
    with pytest.raises(KeyboardInterrupt):
        _record(out, 2, 3, overwrite=True)
    monkeypatch.undo()
    now = snapshot(out)
    if point == "exchange":
        assert now != old and len(now) == 4  # the new recording, complete
    else:
        assert now == old
    assert sorted(p.name for p in tmp_path.iterdir()) == ["demos"]  # no half-made sibling folder left
    code, err = run(["demos", "clean", "--demos", str(out)], capsys)
    assert code == 0, err


def _default_sigint() -> None:
    """In the child, before exec: SIGINT back to its default action.  The test run itself may have SIGINT
    ignored (a shell starts background jobs that way), and an ignored signal stays ignored across exec,
    so the child would never see the interrupt this test sends."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_DFL)


def test_a_real_sigint_during_recording_leaves_the_old_recording(tmp_path):
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / "demos"
    _record(out, 1, 3)
    old = snapshot(out)
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    proc = subprocess.Popen([sys.executable, "-m", "sonographer", "demos", "record", "--phantom", "vessel_seen",
                             "--count", "50", "--kinematic", "--rows", "64", "--cols", "64", "--seed", "5",
                             "--overwrite", "--out", str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            env=env, preexec_fn=_default_sigint)
    deadline = time.time() + 120
    while time.time() < deadline and not any(p.name.startswith(".demos.recording-") for p in tmp_path.iterdir()):
        time.sleep(0.05)
    time.sleep(0.5)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130 and b"Traceback" not in err, err
    assert snapshot(out) == old
    assert sorted(p.name for p in tmp_path.iterdir()) == ["demos"]


# ------------------------------------------------------------------------------ tracebacks before
def test_demos_record_negative_seed(tmp_path, capsys):
    assert_refused(run(["demos", "record", "--phantom", "vessel_seen", "--kinematic", "--seed", "-1",
                        "--out", str(tmp_path / "d")], capsys), "--seed")
    assert not (tmp_path / "d").exists()


def test_demos_record_huge_images(tmp_path, capsys):
    base = ["demos", "record", "--phantom", "vessel_seen", "--kinematic", "--count", "1", "--out", str(tmp_path / "d")]
    assert_refused(run(base + ["--rows", "100000", "--cols", "100000"], capsys), "--rows")
    assert_refused(run(base + ["--rows", "4096", "--cols", "4096"], capsys), "GiB of memory")
    assert not (tmp_path / "d").exists()


def test_demos_record_into_a_read_only_folder(tmp_path, capsys, monkeypatch):
    folder = tmp_path / "ro"
    folder.mkdir()
    folder.chmod(stat.S_IRUSR | stat.S_IXUSR)
    if os.geteuid() == 0:  # root may write anywhere: judge by the mode bits as for any other user
        real_access = os.access
        monkeypatch.setattr(os, "access", lambda p, mode, **kw: real_access(p, mode, **kw) and not (
            mode & os.W_OK and not os.stat(p).st_mode & stat.S_IWUSR))
    try:
        assert_refused(run(["demos", "record", "--phantom", "vessel_seen", "--kinematic", "--count", "1",
                            "--out", str(folder / "d")], capsys), "not writable")
    finally:
        folder.chmod(0o755)
    assert list(folder.iterdir()) == []


@pytest.mark.parametrize("flags, needle", [(["--lr", "nan"], "--lr"), (["--lr", "1e30"], "--lr"),
                                           (["--channels", "-4", "0"], "--channels"),
                                           (["--seed", "-3"], "--seed")])
def test_train_bad_numbers(untouched, tmp_path, capsys, flags, needle):
    _, demos, _ = untouched
    assert_refused(run(["train", "--demos", str(demos), "--out", str(tmp_path / "m.pt"), *SMALL_TRAIN, *flags],
                       capsys), needle)
    assert not (tmp_path / "m.pt").exists()


def test_reward_evaluate_negative_frames(untouched, capsys):
    _, demos, ckpt = untouched
    assert_refused(run(["reward", "evaluate", "--model", str(ckpt), "--demos", str(demos), "--frames", "-5"], capsys),
                   "--frames")


def test_bench_reward_zero_batch(untouched, capsys):
    assert_refused(run(["bench", "reward", "--model", str(untouched[2]), "--batch", "0"], capsys), "--batch")


@pytest.mark.parametrize("flags, needle", [(["--rhos", "1.5"], "--rhos"), (["--steps", "-1"], "--steps"),
                                           (["--dims", "0"], "--dims")])
def test_bench_mine_bad_values(tmp_path, capsys, flags, needle):
    assert_refused(run(["bench", "mine", *flags, "--report", str(tmp_path / "m.json")], capsys), needle)
    assert not (tmp_path / "m.json").exists()


def test_mine_bench_config_refuses_bad_settings():
    from sonographer.errors import ConfigError
    from sonographer.models.mine import MineBenchConfig, run_mine_bench

    with pytest.raises(ConfigError, match="steps"):
        MineBenchConfig(steps=-1)
    with pytest.raises(ConfigError, match=r"\(-1, 1\)"):
        run_mine_bench(dims=(1,), rhos=(1.0,), config=MineBenchConfig(steps=1), show_progress=False)


# ---------------------------------------------------------------------- bad values accepted before
def test_diverging_training_is_never_written_as_finished(tmp_path):
    from reward_synthetic import make_demos
    from sonographer.models.train import TrainConfig, TrainingDiverged, train_reward

    demos = make_demos(3, rows=32, cols=32)
    out = tmp_path / "m.pt"
    with pytest.raises(TrainingDiverged, match="diverged"):
        train_reward(demos[:2], demos[2:], out, NET, TrainConfig(method="mi-gpsr", lr=1e30, steps=6, val_every=3,
                                                                 checkpoint_every=3), show_progress=False)
    assert not out.exists()


def test_checkpoints_with_non_finite_weights_are_neither_written_nor_loaded(tmp_path, untouched, capsys):
    from sonographer.models.checkpoint import weights_checksum

    state = build_model("mi-gpsr", NET).state_dict()
    state[next(iter(state))] = torch.full_like(state[next(iter(state))], float("nan"))
    with pytest.raises(DataError, match="NaN or infinite"):
        save_checkpoint(tmp_path / "nan.pt", Checkpoint("mi-gpsr", NET, (32, 32), state))
    assert not (tmp_path / "nan.pt").exists()
    # A file made some other way, even with a matching checksum, is refused at load.
    payload = torch.load(untouched[2], weights_only=True)
    payload["model_state"] = state
    payload["weights_sha256"] = weights_checksum([state])
    torch.save(payload, tmp_path / "nan.pt")
    assert_refused(run(["reward", "evaluate", "--model", str(tmp_path / "nan.pt"), "--demos", str(untouched[1])],
                       capsys), "NaN or infinite")


def test_a_sign_flipped_checkpoint_is_refused(untouched, tmp_path, capsys):
    _, demos, ckpt = untouched
    payload = torch.load(ckpt, weights_only=True)
    payload["model_state"] = {k: -v if v.is_floating_point() else v for k, v in payload["model_state"].items()}
    buffer = io.BytesIO()
    torch.save(payload, buffer)
    flipped = tmp_path / "flipped.pt"
    flipped.write_bytes(buffer.getvalue())
    for argv in (["reward", "evaluate", "--model", str(flipped), "--demos", str(demos)],
                 ["reward", "calibrate", "--model", str(flipped), "--demos", str(demos),
                  "--out", str(tmp_path / "cal.pt")]):
        assert_refused(run(argv, capsys), "do not match their checksum")
    assert not (tmp_path / "cal.pt").exists()
    del payload["weights_sha256"]  # a checksum removed is refused too
    torch.save(payload, flipped)
    with pytest.raises(DataError, match="no weights checksum"):
        load_checkpoint(flipped)


def test_the_shipped_checkpoints_carry_a_valid_checksum():
    from sonographer.models.scoring import DEFAULT_CHECKPOINTS, default_checkpoint

    paths = {default_checkpoint(a, multi) for a in DEFAULT_CHECKPOINTS for multi in (False, True)}
    assert len(paths) == 6
    for path in paths:
        assert torch.load(path, weights_only=True).get("weights_sha256")
        load_checkpoint(path)


def test_resuming_with_other_hyperparameters_is_refused(untouched, tmp_path, capsys):
    from sonographer.models.datasets import load_demonstrations
    from sonographer.models.train import TrainConfig, split_demonstrations, train_reward

    _, demos, _ = untouched
    out = tmp_path / "m.pt"
    train, val = split_demonstrations(load_demonstrations([demos]), 1, seed=0)
    config = TrainConfig(method="ptr", steps=4, seed=0, device="cpu")
    cli_net = NetworkConfig(image_size=(16, 16), channels=(4, 8), latent_dim=4)  # what SMALL_TRAIN asks for
    train_reward(train, val, out, cli_net, config, show_progress=False, stop_after=2)
    unfinished = snapshot(out)
    argv = ["train", "--method", "ptr", "--demos", str(demos), "--out", str(out), *SMALL_TRAIN]
    line = assert_refused(run(argv + ["--lr", "0.001", "--seed", "3"], capsys), "other settings")
    assert "lr 0.0005 -> 0.001" in line and "seed 0 -> 3" in line
    assert snapshot(out) == unfinished
    code, err = run(argv, capsys)  # the same settings resume (the device may differ)
    assert code == 0, err
    assert load_checkpoint(out).training_state is None


def test_duplicate_demonstration_folders_are_refused(untouched, tmp_path, capsys):
    _, demos, _ = untouched
    link = tmp_path / "link"
    link.symlink_to(demos)
    spellings = [[str(demos), str(demos)], [str(demos), str(demos) + "/"], [str(demos), str(link)],
                 [str(demos), str(demos / "vessel_seen_00.igs.mha")]]
    for pair in spellings:
        assert_refused(run(["train", "--demos", *pair, "--out", str(tmp_path / "m.pt"), *SMALL_TRAIN], capsys),
                       "--demos")
    assert_refused(run(["demos", "clean", "--demos", str(demos), str(link)], capsys), "give each input once")
    assert not (tmp_path / "m.pt").exists()


@pytest.mark.parametrize("flags, needle", [
    (["--pose", "0", "0", "0", "0", "0", "0", "--gain-db", "1e9"], "--gain-db"),
    (["--pose", "0", "0", "1e6", "0", "0", "0"], "outside phantom"),  # 1 km above the phantom
    (["--pose", "0", "0", "0", "0", "0", "1e9"], "yaw"),
    (["--pose", "0", "0", "0", "95", "0", "0"], "point down"),
    (["--pose", "0", "0", "nan", "0", "0", "0"], "--pose"),
])
def test_image_bad_values(tmp_path, capsys, flags, needle):
    assert_refused(run(["image", "--phantom", "vessel_seen", *flags, "--rows", "16", "--cols", "16",
                        "--out", str(tmp_path / "x.png")], capsys), needle)
    assert not (tmp_path / "x.png").exists()


def test_demos_record_nan_gain(tmp_path, capsys):
    assert_refused(run(["demos", "record", "--phantom", "vessel_seen", "--kinematic", "--gain-db", "nan",
                        "--out", str(tmp_path / "d")], capsys), "--gain-db")
    assert not (tmp_path / "d").exists()


# ------------------------------------------------------------------------------- misleading messages
def test_gridworld_zero_repetitions_names_the_flag(capsys):
    line = assert_refused(run(["gridworld", "--repetitions", "0"], capsys), "--repetitions")
    assert "--plot-target" not in line


def test_calibrate_fraction_out_of_range_names_the_flag(untouched, tmp_path, capsys):
    _, demos, ckpt = untouched
    line = assert_refused(run(["reward", "calibrate", "--model", str(ckpt), "--demos", str(demos),
                               "--out", str(tmp_path / "c.pt"), "--fraction", "5"], capsys), "--fraction")
    assert "learn" not in line and not (tmp_path / "c.pt").exists()
