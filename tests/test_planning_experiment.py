"""Experiment runner: deterministic trials, equal results serial/parallel/Ray, statistics, figure."""

import math

import numpy as np
import pytest

from sonographer.errors import ConfigError, SonographerError
from sonographer.planning.experiment import (ExperimentConfig, make_trials, plot_errors, run_experiment,
                                             run_trials, summarize)
from sonographer.planning.fine_search import FineSearchConfig, run_fine_search


def closed_form_trial(spec):
    """A stand-in trial: fine search from the random start on a bump whose optimum moves with the seed."""
    rng = np.random.default_rng(spec.seed)
    optimum = np.array([*spec.start_offset_m, spec.start_yaw_rad, 0.0]) * 0.2 + rng.normal(0, 0.001, 4)

    def reward(offset):
        return float(np.exp(-np.sum(((offset - optimum) / np.array([0.01, 0.01, 0.2, 0.2])) ** 2)))

    search = run_fine_search(FineSearchConfig(strategy="pattern"), reward)
    e = search.best_offset - optimum
    return {"e_d_mm": float(np.hypot(e[0], e[1]) * 1e3), "e_r_deg": float(np.degrees(abs(e[2]))),
            "fine_moves": search.n_moves, "max_force_N": 5.0 + spec.phantom_yaw_deg / 10}


def failing_trial(spec):
    if spec.trial == 1:
        raise SonographerError("region off the phantom")
    return {"e_d_mm": 1.0, "e_r_deg": 2.0}


def test_trials_are_deterministic_and_complete():
    config = ExperimentConfig(anatomies=["vessel", "kidney"], rotations_deg=[0, 90], trials=3, seed=7)
    a, b = make_trials(config), make_trials(config)
    assert a == b and len(a) == 12
    assert len({s.seed for s in a}) == 12
    assert {(s.anatomy, s.phantom_yaw_deg) for s in a} == {("vessel", 0), ("vessel", 90), ("kidney", 0), ("kidney", 90)}
    assert all(abs(v) <= 0.020 for s in a for v in s.start_offset_m)
    assert all(abs(s.start_yaw_rad) <= math.radians(30) for s in a)
    assert make_trials(ExperimentConfig(seed=8, anatomies=["vessel", "kidney"], rotations_deg=[0, 90], trials=3)) != a


def test_parallel_processes_give_the_serial_results():
    specs = make_trials(ExperimentConfig(anatomies=["vessel"], rotations_deg=[0, 30], trials=2, seed=3))
    serial = run_trials(specs, closed_form_trial, processes=1, progress=False)
    parallel = run_trials(specs, closed_form_trial, processes=2, progress=False)
    strip = lambda rows: [{k: v for k, v in r.items() if k != "trial_wall_s"} for r in rows]
    assert strip(serial) == strip(parallel)
    assert all(r["fine_moves"] < 156 for r in serial)


def test_failed_trial_is_recorded_and_counts_as_failure():
    config = ExperimentConfig(anatomies=["heart"], rotations_deg=[0], trials=3)
    out = run_experiment(config, failing_trial, progress=False)
    rows = out["trials"]
    assert rows[1]["error"] == "SonographerError: region off the phantom"
    s = out["summary"]["anatomies"]["heart"]
    assert s["n"] == 3 and s["n_failed_to_run"] == 1
    assert s["success_rate"] == pytest.approx(2 / 3)


def test_summary_statistics_known_answers():
    config = ExperimentConfig(success_position_mm=2.0, success_rotation_deg=3.0, max_force_N=25.0)
    rows = [{"anatomy": "vessel", "phantom_yaw_deg": 0.0, "e_d_mm": 1.0, "e_r_deg": 1.0, "max_force_N": 6.0},
            {"anatomy": "vessel", "phantom_yaw_deg": 30.0, "e_d_mm": 3.0, "e_r_deg": 1.0, "max_force_N": 7.0},
            {"anatomy": "vessel", "phantom_yaw_deg": 30.0, "e_d_mm": 2.0, "e_r_deg": 4.0, "max_force_N": 8.0},
            {"anatomy": "vessel", "phantom_yaw_deg": 30.0, "e_d_mm": 0.5, "e_r_deg": 0.5, "max_force_N": 30.0}]
    s = summarize(rows, config)["anatomies"]["vessel"]
    assert s["e_d_mm"]["mean"] == pytest.approx(1.625)
    assert s["e_d_mm"]["std"] == pytest.approx(np.std([1.0, 3.0, 2.0, 0.5]))
    assert s["e_d_mm"]["worst"] == 3.0 and s["e_r_deg"]["worst"] == 4.0
    # Only the first row passes: too far, too rotated, and over the force limit.
    assert s["success_rate"] == pytest.approx(0.25)
    assert s["max_force_N"] == 30.0
    assert s["rotations"]["30"]["n"] == 3 and s["rotations"]["0"]["success_rate"] == 1.0


def test_summary_and_figure(tmp_path):
    config = ExperimentConfig(anatomies=["vessel", "kidney"], rotations_deg=[0, 60], trials=3, seed=1,
                              success_position_mm=0.3)
    out = run_experiment(config, closed_form_trial, progress=False)
    rows = out["trials"]
    s = out["summary"]
    pos = np.array([r["e_d_mm"] for r in rows])
    assert s["overall"]["e_d_mm"]["mean"] == pytest.approx(pos.mean())
    assert s["overall"]["e_d_mm"]["std"] == pytest.approx(pos.std())
    assert s["overall"]["e_d_mm"]["worst"] == pytest.approx(pos.max())
    assert s["overall"]["success_rate"] == pytest.approx(np.mean([p <= 0.3 for p in pos]))
    assert s["overall"]["max_force_N"] == pytest.approx(11.0)
    kid60 = s["anatomies"]["kidney"]["rotations"]["60"]
    assert kid60["n"] == 3
    assert kid60["e_d_mm"]["mean"] == pytest.approx(
        np.mean([r["e_d_mm"] for r in rows if r["anatomy"] == "kidney" and r["phantom_yaw_deg"] == 60]))
    png = plot_errors(rows, tmp_path / "errors.png", "test")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize("field, value", [("trials", 0), ("anatomies", []), ("processes", 0)])
def test_bad_experiment_config(field, value):
    with pytest.raises(ConfigError):
        make_trials(ExperimentConfig(**{field: value}))


@pytest.mark.slow
@pytest.mark.ray
def test_local_ray_instance_gives_the_serial_results():
    pytest.importorskip("ray")
    specs = make_trials(ExperimentConfig(anatomies=["vessel"], rotations_deg=[0, 90], trials=2, seed=5))
    serial = run_trials(specs, closed_form_trial, progress=False)
    on_ray = run_trials(specs, closed_form_trial, ray_address="local", progress=False)
    strip = lambda rows: [{k: v for k, v in r.items() if k != "trial_wall_s"} for r in rows]
    assert strip(on_ray) == strip(serial)


def test_trials_run_trial_major_and_stream_results():
    config = ExperimentConfig(anatomies=["vessel", "kidney"], rotations_deg=[0, 90], trials=3, seed=2)
    specs = make_trials(config)
    seen = []
    results = run_trials(specs, closed_form_trial, progress=False, on_result=seen.append)
    # Every group's trial 0 runs before any trial 1 (an experiment stopped early has every group) ...
    assert [r["trial"] for r in seen] == [0] * 4 + [1] * 4 + [2] * 4
    assert [(r["anatomy"], r["phantom_yaw_deg"]) for r in seen[:4]] == [("vessel", 0), ("vessel", 90),
                                                                        ("kidney", 0), ("kidney", 90)]
    # ... while the returned list stays in spec order with each spec's own seed, whatever the run order.
    assert [r["seed"] for r in results] == [s.seed for s in specs]
    assert sorted(map(id, seen)) == sorted(map(id, results))
    serial_in_spec_order = [closed_form_trial(s)["e_d_mm"] for s in specs]
    np.testing.assert_allclose([r["e_d_mm"] for r in results], serial_in_spec_order)


def test_report_from_partial_file(tmp_path, capsys):
    import json

    from sonographer.cli import main
    from sonographer.cli.experiment import experiment_from_partial

    config = ExperimentConfig(anatomies=["vessel_seen", "kidney_seen"], rotations_deg=[0, 30], trials=2, seed=1)
    specs = make_trials(config)
    partial = tmp_path / "e.partial.jsonl"
    done = run_trials(specs[:3], closed_form_trial, progress=False)  # stopped after three trials
    partial.write_text("".join(json.dumps(r) + "\n" for r in done[::-1]))
    out = experiment_from_partial(partial, config)
    assert [r["seed"] for r in out["trials"]] == [s.seed for s in specs[:3]]  # back in spec order
    assert out["summary"]["overall"]["n"] == 3
    assert out["summary"]["anatomies"]["vessel_seen"]["rotations"]["0"]["n"] == 2
    # Through the CLI: the report and the figure, nothing run.
    report = tmp_path / "e.json"
    assert main(["experiment", "--anatomies", "vessel_seen", "kidney_seen", "--rotations", "0", "30",
                 "--trials", "2", "--report", str(report), "--from-partial"]) == 0
    written = json.loads(report.read_text())
    assert written["from_partial"] and written["summary"]["overall"]["n"] == 3
    assert report.with_suffix(".png").is_file()
    # A missing or broken file is a one-line error.
    assert main(["experiment", "--report", str(tmp_path / "x.json"), "--from-partial"]) == 2
    assert "not found" in capsys.readouterr().err
    partial.write_text("{not json\n")
    assert main(["experiment", "--report", str(report), "--from-partial"]) == 2
    assert "line 1: not JSON" in capsys.readouterr().err
    # A new run never wipes the finished trials of an earlier one.
    partial.write_text("".join(json.dumps(r) + "\n" for r in done))
    before = partial.read_text()
    assert main(["experiment", "--anatomies", "vessel_seen", "--rotations", "0", "--trials", "1",
                 "--report", str(report)]) == 2
    assert "already holds finished trials" in capsys.readouterr().err
    assert partial.read_text() == before


def test_resume_runs_only_the_missing_trials(tmp_path, capsys):
    import json

    from sonographer.cli import main
    from sonographer.planning.experiment import match_finished

    config = ExperimentConfig(anatomies=["vessel", "kidney"], rotations_deg=[0, 30], trials=2, seed=4)
    specs = make_trials(config)
    full = run_experiment(config, closed_form_trial, progress=False)
    stopped = run_trials(specs[:3], closed_form_trial, progress=False)
    ran = []

    def counting_trial(spec):
        ran.append(spec.seed)
        return closed_form_trial(spec)

    resumed = run_experiment(config, counting_trial, progress=False, finished=stopped[::-1])
    assert resumed["resumed"] == 3 and sorted(ran) == sorted(s.seed for s in specs[3:])
    strip = lambda rows: [{k: v for k, v in r.items() if k != "trial_wall_s"} for r in rows]  # noqa: E731
    assert strip(resumed["trials"]) == strip(full["trials"])
    assert resumed["summary"]["overall"]["e_d_mm"] == full["summary"]["overall"]["e_d_mm"]
    # Trials of another experiment (another seed) or a trial given twice are refused.
    other = run_trials(make_trials(ExperimentConfig(anatomies=["vessel"], rotations_deg=[0], trials=1, seed=5)),
                       closed_form_trial, progress=False)
    with pytest.raises(SonographerError, match="is not a trial of this experiment"):
        match_finished(specs, other)
    with pytest.raises(SonographerError, match="appears twice"):
        match_finished(specs, stopped[:1] * 2)
    # The CLI refuses a resume with other settings than the lines record, before running anything.
    partial = tmp_path / "e.partial.jsonl"
    line = {**stopped[0], "anatomy": "vessel_seen",
            "run_settings": {"scenario": "default", "models": {}, "strategy": "grid"}}
    partial.write_text(json.dumps(line) + "\n")
    before = partial.read_text()
    args = ["experiment", "--anatomies", "vessel_seen", "--rotations", "0", "--trials", "1", "--seed", "4",
            "--report", str(tmp_path / "e.json"), "--resume"]
    assert main(args) == 2
    assert "give the same --scenario, --model and --strategy" in capsys.readouterr().err
    assert main(args + ["--from-partial"]) == 2
    assert "exclude each other" in capsys.readouterr().err
    assert main(args[:-1] + ["--partial", str(tmp_path / "none.jsonl"), "--resume"]) == 2
    assert "not found" in capsys.readouterr().err
    assert partial.read_text() == before
