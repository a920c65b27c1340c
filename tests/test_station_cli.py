"""``sonographer press`` / ``diagram`` / ``bench station``: reports, replays and one-line errors."""

import json
import subprocess
import sys

import pytest

from sonographer.cli import main

REQUIRED_KEYS = ["desired_force_N", "mean_force_N", "std_force_N", "max_force_N", "settle_time_s",
                 "lateral_error_mm", "tilt_error_deg", "safety_stopped", "sim_time_s", "wall_time_s",
                 "real_time_factor"]


def _one_line_error(capsys, argv, *needles):
    code = main(argv)
    err = capsys.readouterr().err.strip()
    assert code == 2
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1, err
    assert lines[0].startswith("sonographer: error:")
    for needle in needles:
        assert needle in lines[0], lines[0]
    return lines[0]


def test_negative_force_is_a_one_line_error(capsys):
    _one_line_error(capsys, ["press", "--force", "-1"], "--force", ">= 0")


def test_malformed_scenario_is_a_one_line_error(capsys, tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("phantom: [name: vessel_seen\n")
    _one_line_error(capsys, ["press", "--scenario", str(bad)], str(bad), "malformed YAML")


def test_unknown_key_is_a_one_line_error_naming_the_key(capsys, tmp_path):
    bad = tmp_path / "unknown.yaml"
    bad.write_text("phantom:\n  name: vessel_seen\n  yaw: 30\n")
    _one_line_error(capsys, ["press", "--scenario", str(bad)], "phantom.yaw", "unknown key")


def test_bad_value_is_a_one_line_error(capsys, tmp_path):
    bad = tmp_path / "value.yaml"
    bad.write_text("controller:\n  translational_stiffness: -5\n")
    _one_line_error(capsys, ["press", "--scenario", str(bad)], "controller.translational_stiffness")


def test_unreachable_pose_is_a_one_line_error(capsys, tmp_path):
    far = tmp_path / "far.yaml"
    far.write_text("phantom:\n  x_mm: 1500\n")
    _one_line_error(capsys, ["press", "--scenario", str(far)], "unreachable")


def test_unknown_phantom_is_a_one_line_error(capsys, tmp_path):
    bad = tmp_path / "phantom.yaml"
    bad.write_text("phantom:\n  name: liver\n")
    _one_line_error(capsys, ["press", "--scenario", str(bad)], "liver")


@pytest.mark.parametrize("text, key", [
    ("probe_mount: {yaw_deg: .nan}\n", "probe_mount.yaw_deg"),
    ("imaging: {period_s: .nan}\n", "imaging.period_s"),
    ("visualization: {publish_period_s: .nan}\n", "visualization.publish_period_s"),
    ("visualization: {force_arrow_scale_m_per_n: 0}\n", "visualization.force_arrow_scale_m_per_n"),
    ("imaging: {seed: -1}\n", "imaging.seed"),
    ("imaging: {contact_tolerance_mm: 0}\n", "imaging.contact_tolerance_mm"),
])
def test_non_finite_or_zero_scenario_values_are_one_line_errors(capsys, tmp_path, text, key):
    bad = tmp_path / "bad.yaml"
    bad.write_text(text)
    _one_line_error(capsys, ["press", "--scenario", str(bad)], key)


@pytest.mark.parametrize("flag", ["--probe-yaw-deg", "--x-mm", "--y-mm"])
def test_nan_press_point_or_yaw_is_a_one_line_error(capsys, flag):
    _one_line_error(capsys, ["press", flag, "nan"], flag, "finite")


def test_report_and_html_on_the_same_path_is_a_one_line_error(capsys, tmp_path):
    same = tmp_path / "run.out"
    _one_line_error(capsys, ["press", "--report", str(same), "--html", str(same)], "is also an input")
    assert not same.exists()


def test_press_point_off_the_phantom_is_a_one_line_error(capsys):
    _one_line_error(capsys, ["press", "--slide-mm", "200"], "leaves the phantom")


def test_console_command_exits_2_without_traceback(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("plant: {time_step: 0.5}\n")
    proc = subprocess.run([sys.executable, "-m", "sonographer", "press", "--scenario", str(bad)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    assert "plant.time_step" in proc.stderr and len(proc.stderr.strip().splitlines()) == 1


def test_press_report_keys_and_html_replay(tmp_path, capsys):
    report, html = tmp_path / "press.json", tmp_path / "press.html"
    code = main(["press", "--duration", "1.5", "--report", str(report), "--html", str(html)])
    assert code == 0
    data = json.loads(report.read_text())
    for key in REQUIRED_KEYS:
        assert key in data, key
    assert data["desired_force_N"] == 5.0 and data["safety_stopped"] is False
    assert data["real_time_factor"] == pytest.approx(data["sim_time_s"] / data["wall_time_s"])
    text = html.read_text()
    assert text.lstrip().lower().startswith("<!doctype html") or "<html" in text[:500].lower()
    assert len(text) > 100_000  # self-contained: three.js and the recorded scene are inline
    assert "press:" in capsys.readouterr().out


def test_bench_station_reports_median_real_time_factor(tmp_path):
    import statistics

    report = tmp_path / "bench.json"
    assert main(["bench", "station", "--runs", "3", "--duration", "0.3", "--report", str(report)]) == 0
    data = json.loads(report.read_text())
    factors = data["real_time_factors"]
    assert len(factors) == 3 and all(f > 0 for f in factors)
    assert data["real_time_factor"] == pytest.approx(statistics.median(factors))
    assert min(factors) <= data["real_time_factor"] <= max(factors)


def test_diagram_png_and_dot(tmp_path):
    import shutil

    dot = tmp_path / "station.dot"
    assert main(["diagram", "--out", str(dot)]) == 0
    text = dot.read_text()
    for port in ("X_WI_desired", "contact_force_desired", "wrench_measured", "safety_stopped"):
        assert port in text
    if shutil.which("dot") is None:
        pytest.skip("Graphviz dot not installed")
    png = tmp_path / "diagram.png"
    assert main(["diagram", "--out", str(png)]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
