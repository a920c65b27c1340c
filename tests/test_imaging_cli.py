"""sonographer image / phantom / bench imaging: outputs, reports and one-line errors."""

import json

import cv2
import pytest

from sonographer.cli import main


def test_image_writes_png_and_report(tmp_path, capsys):
    out, report = tmp_path / "v.png", tmp_path / "v.json"
    rc = main(["image", "--phantom", "vessel_seen", "--pose", "0", "-12", "0", "0", "0", "90",
               "--rows", "128", "--cols", "128", "--out", str(out), "--report", str(report)])
    assert rc == 0
    img = cv2.imread(str(out), cv2.IMREAD_GRAYSCALE)
    assert img.shape == (128, 128)
    r = json.loads(report.read_text())
    assert r["phantom"] == "vessel_seen" and r["preset"] == "vascular" and r["gain_db"] == 66
    assert r["mean_grey"] == pytest.approx(img.mean())
    # The lumen of vessel 1 (36 mm of 50 mm) is dark at the centre column.
    assert img[int(0.036 / 0.05 * 128), 60:68].mean() < 5


@pytest.mark.parametrize("argv,needle", [
    (["--phantom", "liver", "--pose", "0", "0", "0", "0", "0", "0"], "unknown phantom 'liver'"),
    (["--phantom", "vessel_seen", "--preset", "x", "--pose", "0", "0", "0", "0", "0", "0"], "unknown preset"),
    (["--phantom", "vessel_seen", "--pose", "300", "0", "0", "0", "0", "0"], "outside phantom"),
    (["--phantom", "vessel_seen", "--pose", "0", "0", "0", "0", "0", "0", "--force", "-1"], "--force"),
    (["--phantom", "vessel_seen", "--pose", "0", "0", "0", "0", "0", "0", "--force", "nan"], "--force"),
    (["--phantom", "vessel_seen", "--pose", "0", "0", "0", "0", "0", "0", "--gain-db", "nan"], "--gain-db"),
    (["--phantom", "vessel_seen", "--pose", "0", "0", "0", "0", "0", "0", "--seed", "-1"], "--seed"),
    (["--phantom", "vessel_seen", "--pose", "0", "0", "0", "0", "0", "0", "--rows", "100000"], "--rows"),
])
def test_image_errors_are_one_line_exit_2(tmp_path, capsys, argv, needle):
    rc = main(["image", *argv, "--out", str(tmp_path / "x.png")])
    err = capsys.readouterr().err
    assert rc == 2 and needle in err and err.count("\n") == 1
    assert not (tmp_path / "x.png").exists()


def test_report_path_that_is_a_folder_is_a_one_line_error(tmp_path, capsys):
    folder = tmp_path / "reports"
    folder.mkdir()
    rc = main(["image", "--phantom", "vessel_seen", "--pose", "0", "0", "0", "0", "0", "0", "--rows", "16",
               "--cols", "16", "--out", str(tmp_path / "x.png"), "--report", str(folder)])
    err = capsys.readouterr().err
    assert rc == 2 and err.startswith("sonographer: error:") and str(folder) in err and err.count("\n") == 1
    assert folder.is_dir() and not list(folder.iterdir()) and not list(tmp_path.glob(".*.tmp"))
    # the atomic writer itself turns the failed rename into a one-line error and leaves no temporary file
    from sonographer.errors import SonographerError
    from sonographer.reporting import write_json_report

    with pytest.raises(SonographerError, match="cannot write"):
        write_json_report(folder, {"a": 1})
    assert folder.is_dir() and not list(tmp_path.glob(".*.tmp"))


def test_report_may_not_overwrite_the_image(tmp_path, capsys):
    out = tmp_path / "x.png"
    rc = main(["image", "--phantom", "vessel_seen", "--pose", "0", "0", "0", "0", "0", "0", "--out", str(out),
               "--report", str(out)])
    assert rc == 2 and "is also an input" in capsys.readouterr().err and not out.exists()


@pytest.mark.parametrize("flag", ["--scatterers-per-cell", "--receive-f-number"])
def test_validate_imaging_rejects_non_positive_settings(tmp_path, capsys, flag):
    rc = main(["validate-imaging", flag, "0", "--report", str(tmp_path / "v.json")])
    err = capsys.readouterr().err
    assert rc == 2 and flag in err and err.count("\n") == 1


def test_phantom_list_and_figure(tmp_path, capsys):
    assert main(["phantom", "--list"]) == 0
    listed = capsys.readouterr().out
    assert "kidney_unseen" in listed and "calibration_cyst" in listed
    out, report = tmp_path / "k.png", tmp_path / "k.json"
    assert main(["phantom", "--phantom", "kidney_seen", "--out", str(out), "--report", str(report)]) == 0
    assert cv2.imread(str(out)).shape[0] > 300
    r = json.loads(report.read_text())
    assert r["tissues"] == ["air", "wax", "cortex", "medulla", "sinus"] and r["target_kind"] == "point"


def test_bench_imaging_report_keys(tmp_path):
    report = tmp_path / "bench.json"
    assert main(["bench", "imaging", "--images", "5", "--slices", "4", "--report", str(report)]) == 0
    r = json.loads(report.read_text())
    for key in ("live_image_ms", "slice_ms_per_image", "speckle_snr", "speckle_fwhm_axial_mm",
                "speckle_fwhm_lateral_mm"):
        assert isinstance(r[key], float) and r[key] > 0
    assert abs(r["speckle_snr"] - 1.913) < 0.1
    assert set(r["speckle_by_preset"]) == {"vascular", "exvivo"}


def test_atomically_written_outputs_get_the_usual_file_mode(tmp_path):
    """mkstemp's temporary file is 0600; the finished output gets 0666 less the umask, like any file."""
    import os
    import stat

    from sonographer.reporting import write_json_report

    old = os.umask(0o022)
    try:
        path = write_json_report(tmp_path / "r.json", {"a": 1})
        assert stat.S_IMODE(path.stat().st_mode) == 0o644
        os.umask(0o077)
        path = write_json_report(tmp_path / "private.json", {"a": 1})
        assert stat.S_IMODE(path.stat().st_mode) == 0o600
    finally:
        os.umask(old)
