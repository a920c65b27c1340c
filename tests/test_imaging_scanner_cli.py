"""sonographer image --preset scanner_* --domain-seed S: output, report and one-line errors."""

import json

import cv2

from sonographer.cli import main


def test_image_with_a_domain_seed(tmp_path):
    out, report = tmp_path / "d.png", tmp_path / "d.json"
    rc = main(["image", "--phantom", "vessel_seen", "--pose", "0", "-12", "0", "0", "0", "90", "--preset",
               "scanner_vascular", "--domain-seed", "7", "--rows", "128", "--cols", "128", "--out", str(out),
               "--report", str(report)])
    assert rc == 0
    assert cv2.imread(str(out), cv2.IMREAD_GRAYSCALE).shape == (128, 128)
    r = json.loads(report.read_text())
    assert r["preset"] == "scanner_vascular_domain_7" and r["formation"] == "scanner" and r["domain_seed"] == 7


def test_domain_seed_needs_a_scanner_preset(tmp_path, capsys):
    for extra, needle in ((["--preset", "vascular", "--domain-seed", "1"], "needs a scanner preset"),
                          (["--preset", "scanner_vascular", "--domain-seed", "-3"], "--domain-seed")):
        rc = main(["image", "--phantom", "vessel_seen", "--pose", "0", "0", "0", "0", "0", "0", *extra,
                   "--out", str(tmp_path / "x.png")])
        err = capsys.readouterr().err
        assert rc == 2 and needle in err and err.count("\n") == 1
        assert not (tmp_path / "x.png").exists()
