"""The scan runner's parts that need no simulation: report conversions, progress text, the scorer cache
of the experiment trials, the coarse planner's progress callback, and the compounding core's imports."""

import math
import subprocess
import sys

import numpy as np
import pytest


def test_vector_and_offset_reports_are_in_mm_and_degrees():
    from sonographer.planning.scan_run import offset_report, vector_report

    r = vector_report(np.array([0.5, -0.01, 0.002, math.radians(5), 0.0, math.radians(-90)]))
    assert r == pytest.approx({"x_mm": 500.0, "y_mm": -10.0, "z_mm": 2.0, "rx_deg": 5.0, "ry_deg": 0.0,
                               "rz_deg": -90.0})
    assert offset_report(None) is None
    o = offset_report(np.array([0.001, 0.002, math.radians(3), math.radians(-4)]))
    assert o == pytest.approx({"dx_mm": 1.0, "dy_mm": 2.0, "drz_deg": 3.0, "drx_deg": -4.0})


def test_coarse_progress_text_estimates_the_time_left():
    from sonographer.planning.scan_run import coarse_progress_text

    assert coarse_progress_text(0, 40, 0.0) == "coarse plan 0/40 batches"
    assert coarse_progress_text(10, 40, 5.0) == "coarse plan 10/40 batches, 15 s left"
    assert coarse_progress_text(40, 40, 20.0) == "coarse plan 40/40 batches, 0 s left"


def test_scan_progress_shows_the_phase_then_the_coarse_plan():
    from sonographer.planning.scan_run import ScanProgress

    bar = ScanProgress(enabled=False)
    bar.phase("sweep")
    assert bar.text == "scan [sweep]"
    bar.phase("plan")
    bar.coarse(0, 8)
    assert bar.text == "scan [coarse plan 0/8 batches]"
    bar.coarse(8, 8)
    assert bar.text.startswith("scan [coarse plan 8/8 batches, 0 s left")
    bar.close()


def test_phase_log_lines():
    from sonographer.planning.scan_run import phase_log_lines

    lines = phase_log_lines([(0.0, 1.5, "sweep"), (42.25, 60.0, "plan")])
    assert len(lines) == 2 and lines[1].split() == ["sim", "42.25", "s", "wall", "60.0", "s", "plan"]


def test_coarse_planner_reports_its_batches_to_a_callback():
    from sonographer.planning.coarse import PoseGrid, plan_coarse
    from sonographer.planning.config import CoarsePlannerConfig

    grid = PoseGrid(np.linspace(-0.01, 0.01, 5), np.linspace(-0.01, 0.01, 4), np.radians([0.0, 30.0, 60.0]),
                    np.radians([-10.0, 0.0, 10.0]), 0.0, np.ones((5, 4, 3, 3), bool))
    config = CoarsePlannerConfig(batch_size=32)
    calls = []
    result = plan_coarse(grid, lambda X: -np.linalg.norm(X[:, :2, 3], axis=1), config,
                         progress=lambda done, total: calls.append((done, total)))
    n_batches = math.ceil(grid.valid.sum() / 32)
    assert calls == [(k, n_batches) for k in range(n_batches + 1)]
    assert result.n_images == grid.valid.sum()


class _Scorer:
    image_shape = (64, 64)


def test_scorer_cache_is_explicit_and_keyed_by_checkpoint():
    from sonographer.planning.scan_trial import ScanTrialSettings, ScorerCache

    mine = _Scorer()
    cache = ScorerCache({"mine.pt": mine})
    settings = ScanTrialSettings(models=(("kidney", "mine.pt"),))
    assert cache.for_kind("kidney", settings) is mine
    assert cache.get("mine.pt") is mine and len(cache) == 1
    assert len(ScorerCache()) == 0  # a new cache holds nothing: no state shared between caches


def test_scan_trial_module_holds_no_scorer_cache():
    import sonographer.planning.scan_trial as trial

    held = [name for name, value in vars(trial).items()
            if not name.startswith("__") and isinstance(value, (dict, list, trial.ScorerCache))]
    assert held == []


def test_compounding_core_does_not_import_the_plus_xml_module():
    code = ("import sys, sonographer.tracked.compounding as c; "
            "assert 'sonographer.tracked.plus_config' not in sys.modules, sorted(sys.modules)")
    subprocess.run([sys.executable, "-c", code], check=True)


def test_plus_reader_turns_xml_into_the_cores_plain_config(tmp_path):
    from sonographer.tracked.compounding_config import CompoundingConfig, HoleFillingElement
    from sonographer.tracked.plus_config import config_from_plus, plus_settings, read_plus_config, write_plus_config

    config = CompoundingConfig(spacing_m=(4e-4, 4e-4, 4e-4), interpolation="nearest", compounding="mean",
                               hole_filling=(HoleFillingElement(type="STICK", stick_length_limit=5),))
    path = write_plus_config(tmp_path / "PlusDeviceSet.xml", {("Image", "Probe"): np.eye(4)}, plus_settings(config))
    back = config_from_plus(read_plus_config(path))
    assert type(back) is CompoundingConfig and back == config
