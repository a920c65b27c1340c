"""The reward CLI: bench mine's JSON, demos clean, train + reward evaluate, one-line errors."""

import json

import numpy as np

from reward_synthetic import make_demos
from sonographer.cli import main
from sonographer.geometry import ImageGeometry
from sonographer.models.datasets import load_demonstrations
from sonographer.tracked.sequence import TrackedSequence, write_sequence


def _write_demos(folder, demos):
    folder.mkdir(parents=True, exist_ok=True)
    for demo in demos:
        geometry = ImageGeometry(depth_m=0.02, rows=demo.frames.shape[1], cols=demo.frames.shape[2])
        seq = TrackedSequence.from_probe_poses(demo.frames, demo.X_RefI, geometry, demo.timestamps_s,
                                               demo.contact_force_N, metadata={"phantom": demo.phantom})
        write_sequence(seq, folder / f"{demo.name}.igs.mha")
    return folder


def test_bench_mine_report(tmp_path):
    report = tmp_path / "mine.json"
    assert main(["bench", "mine", "--dims", "1", "--rhos", "0", "0.5", "--steps", "50", "--report", str(report)]) == 0
    cases = json.loads(report.read_text())["cases"]
    assert [c["rho"] for c in cases] == [0.0, 0.5]
    for c in cases:
        assert set(c) == {"d", "rho", "true_mi", "estimate", "steps", "seconds"}
        assert c["steps"] == 50 and c["d"] == 1
    assert cases[1]["true_mi"] == -0.5 * np.log(1 - 0.25)


def test_clean_train_evaluate_round_trip(tmp_path, capsys):
    demos = make_demos(9, seed=5, off_target=(2,))
    folder = _write_demos(tmp_path / "demos", demos)
    clean = tmp_path / "clean.json"
    assert main(["demos", "clean", "--demos", str(folder), "--report", str(clean)]) == 0
    assert json.loads(clean.read_text())["rejected_names"] == ["synthetic_02"]
    ckpt, train_report = tmp_path / "m.pt", tmp_path / "train.json"
    assert main(["train", "--method", "gpsr", "--demos", str(folder), "--out", str(ckpt), "--steps", "40",
                 "--pretrain-steps", "20", "--image-size", "16", "16", "--channels", "4", "8", "--latent", "4",
                 "--report", str(train_report)]) == 0
    train = json.loads(train_report.read_text())
    assert "synthetic_02" not in train["train_demonstrations"] + train["validation_demonstrations"]
    assert len(train["validation_demonstrations"]) == 1
    report, plot = tmp_path / "eval.json", tmp_path / "eval.png"
    assert main(["reward", "evaluate", "--model", str(ckpt), "--demos", str(folder), "--report", str(report),
                 "--plot", str(plot)]) == 0
    ev = json.loads(report.read_text())
    assert {"spearman", "last_frame_reward", "per_phantom", "demonstrations"} <= set(ev)
    assert len(ev["demonstrations"]) == 9 and "synthetic" in ev["per_phantom"]
    assert ev["networks"] == 1 and ev["member_shift_rows"] is None
    assert plot.stat().st_size > 1000
    # Calibration refits on the training demonstrations and records their final probe tilt.
    cal, cal_report = tmp_path / "m.cal.pt", tmp_path / "cal.json"
    capsys.readouterr()
    assert main(["reward", "calibrate", "--model", str(ckpt), "--demos", str(folder), "--out", str(cal),
                 "--report", str(cal_report)]) == 0
    assert "experts' final tilt rx" in capsys.readouterr().out
    tilt = json.loads(cal_report.read_text())["tilt_prior"]
    assert tilt["demonstrations"] == train["train_demonstrations"] and tilt["rx_std_deg"] > 0
    assert main(["reward", "calibrate", "--model", str(ckpt), "--demos", str(folder), "--out", str(ckpt)]) == 2
    # Paired comparison: the first model's figures are evaluate's, the differences second minus first.
    cmp_report = tmp_path / "cmp.json"
    assert main(["reward", "compare", "--models", str(ckpt), str(cal), "--demos", str(folder),
                 "--report", str(cmp_report)]) == 0
    paired = json.loads(cmp_report.read_text())
    by_name = {r["name"]: r for r in ev["demonstrations"]}
    assert len(paired["demonstrations"]) == 9 and paired["overall"]["spearman"]["count"] == 9
    for r in paired["demonstrations"]:
        assert r["spearman"][0] == by_name[r["name"]]["spearman"]
        assert r["last_frame_reward"][2] == r["last_frame_reward"][1] - r["last_frame_reward"][0]
    assert main(["reward", "compare", "--models", str(ckpt), str(ckpt), "--demos", str(folder)]) == 2
    assert "same checkpoint twice" in capsys.readouterr().err
    # Bad inputs: one line, exit code 2.
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a checkpoint")
    capsys.readouterr()
    assert main(["reward", "evaluate", "--model", str(bad), "--demos", str(folder)]) == 2
    err = capsys.readouterr().err
    assert "corrupt" in err and len(err.strip().splitlines()) == 1
    assert main(["train", "--demos", str(folder), "--out", str(ckpt), "--steps", "40", "--image-size", "16", "16",
                 "--channels", "4", "8", "--latent", "4", "--method", "gpsr"]) == 2
    assert "finished checkpoint" in capsys.readouterr().err


def test_demos_record_fan_flag(tmp_path, capsys):
    out = tmp_path / "demos"
    base = ["demos", "record", "--phantom", "kidney_seen", "--count", "1", "--kinematic", "--rows", "32", "--cols", "32"]
    assert main(base + ["--fan-deg", "10", "5", "--out", str(out)]) == 2
    captured = capsys.readouterr()
    assert "--fan-deg 10 5" in captured.err + captured.out and not out.exists()
    assert main(base + ["--out", str(out)]) == 0
    fanless = load_demonstrations([out])[0]
    assert main(base + ["--fan-deg", "6", "14", "--out", str(tmp_path / "fan")]) == 0
    fan = load_demonstrations([tmp_path / "fan"])[0]
    # The fanning waypoints add frames and tilt the probe by at least 6 deg about its long axis.
    assert len(fan.frames) > len(fanless.frames)
    tilt = lambda demo: np.degrees(np.abs(np.arcsin(demo.X_RefI[:, 2, 1])))  # noqa: E731  (Ph: z up)
    assert tilt(fan).max() > 5.9 and tilt(fan).max() > tilt(fanless).max()


def test_train_focus_flags_recorded_and_bad_combinations_refused(tmp_path, capsys):
    folder = _write_demos(tmp_path / "demos", make_demos(3, seed=6) + make_demos(3, seed=7, phantom="other"))
    ckpt, report = tmp_path / "m.pt", tmp_path / "train.json"
    small = ["--steps", "4", "--image-size", "16", "16", "--channels", "4", "8", "--latent", "4", "--no-clean"]
    assert main(["train", "--demos", str(folder), "--out", str(ckpt), *small, "--focus-fraction", "0.5"]) == 2
    assert "--focus-phantom" in capsys.readouterr().err
    assert main(["train", "--demos", str(folder), "--out", str(ckpt), *small, "--focus-phantom", "nowhere"]) == 2
    assert "'nowhere' has no training demonstrations" in capsys.readouterr().err
    assert not ckpt.exists()
    assert main(["train", "--demos", str(folder), "--out", str(ckpt), *small, "--focus-phantom", "other",
                 "--report", str(report)]) == 0
    train = json.loads(report.read_text())["train"]
    assert (train["focus_phantom"], train["focus_fraction"]) == ("other", 0.5)  # the default fraction


def test_demos_record_refuses_to_overwrite_an_earlier_recording(tmp_path, capsys):
    out = tmp_path / "demos"
    base = ["demos", "record", "--phantom", "vessel_seen", "--count", "1", "--kinematic", "--rows", "32",
            "--cols", "32", "--out", str(out)]
    assert main(base + ["--seed", "1"]) == 0
    first = (out / "vessel_seen_00.igs.mha").read_bytes()
    capsys.readouterr()
    assert main(base + ["--seed", "2"]) == 2
    err = capsys.readouterr().err
    assert "already holds vessel_seen_00.igs.mha, demos.json" in err and "--overwrite" in err
    assert (out / "vessel_seen_00.igs.mha").read_bytes() == first  # the earlier recording is intact
    assert main(base + ["--seed", "2", "--overwrite"]) == 0
    assert (out / "vessel_seen_00.igs.mha").read_bytes() != first
