"""CLI edges of scan / experiment / bench plan: bad input is one line and exit code 2; image-size rule."""

import numpy as np
import pytest

from sonographer.cli import main


def test_scan_with_missing_model_is_a_clear_error(capsys, tmp_path):
    assert main(["scan", "--model", str(tmp_path / "missing.pt"), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("sonographer: error:") and "missing.pt" in err[0]
    assert not (tmp_path / "out").exists()


def test_scan_refuses_a_model_and_the_multi_phantom_model_together(capsys, tmp_path):
    argv = ["scan", "--model", "a.pt", "--multi-phantom-model", "--out", str(tmp_path / "out")]
    assert main(argv) == 2
    assert "not both" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_multi_phantom_models_fill_in_the_kinds_without_an_explicit_model(tmp_path):
    from sonographer.cli.experiment import resolve_models
    from sonographer.models.scoring import default_checkpoint

    mine = tmp_path / "heart.pt"
    mine.write_bytes(b"")
    assert resolve_models([f"heart={mine}"]) == [("heart", str(mine))]
    models = dict(resolve_models([f"heart={mine}"], multi_phantom=True))
    assert models == {"heart": str(mine), "vessel": str(default_checkpoint("vessel", multi_phantom=True)),
                      "kidney": str(default_checkpoint("kidney", multi_phantom=True))}


def test_scan_with_bad_scenario_is_a_clear_error(capsys, tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("fine_search: {strategy: spiral}\n")
    assert main(["scan", "--scenario", str(bad)]) == 2
    assert "fine_search.strategy must be one of grid, pattern, golden" in capsys.readouterr().err


@pytest.mark.parametrize("argv, message", [
    (["experiment", "--model", "vessel"], "use ANATOMY=CKPT"),
    (["experiment", "--model", "vessel=/no/such.pt"], "not found"),
    (["experiment", "--anatomies", "liver"], "liver"),
    (["experiment", "--trials", "0"], "trials must be at least 1"),
])
def test_experiment_bad_input(capsys, argv, message, tmp_path):
    assert main(argv + ["--report", str(tmp_path / "e.json")]) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "e.json").exists()


class _Scorer:
    image_shape = (96, 64)


def test_live_image_size_follows_the_model_unless_the_scenario_sets_it(tmp_path):
    from sonographer.planning.scan_setup import explicit_imaging_size, match_live_image_size
    from sonographer.scenario import load_scenario

    plain = tmp_path / "plain.yaml"
    plain.write_text("phantom: {name: vessel_seen}\n")
    sized = tmp_path / "sized.yaml"
    sized.write_text("imaging: {rows: 128, cols: 128}\n")
    assert not explicit_imaging_size(plain) and explicit_imaging_size(sized)
    scenario = load_scenario(plain)
    match_live_image_size(scenario, _Scorer(), plain)
    assert (scenario.imaging.rows, scenario.imaging.cols) == (96, 64)
    scenario = load_scenario(sized)
    match_live_image_size(scenario, _Scorer(), sized)
    assert (scenario.imaging.rows, scenario.imaging.cols) == (128, 128)  # kept: the diagram will refuse it


def test_summary_formatting_handles_failed_runs():
    from sonographer.cli.scan import format_scan_summary

    text = format_scan_summary({"phantom": "kidney_seen", "anatomy": "kidney", "status": "failed",
                                "target_kind": "point", "e_d_mm": None, "e_r_deg": None,
                                "max_force_N": float(np.float64(25.3)), "sweep_frames": 10})
    assert "position error = n/a mm" in text and "max force 25.3 N" in text and "status failed" in text
