"""KidneyPhantom.sinus_margin_m and scripts/kidney_sinus_margins.py (the sixteenth protocol's selection)."""

import json

import numpy as np
import pytest

from conftest import load_script
from sonographer.imaging.phantoms import get_phantom

margins_script = load_script("kidney_sinus_margins")


@pytest.mark.parametrize("name,margin_mm", [("kidney_seen", (0.42 - 0.35) * 16.0),
                                            ("kidney_unseen", (0.38 - 0.35) * 15.0)])
def test_margin_of_the_built_in_kidneys_by_hand(name, margin_mm):
    assert get_phantom(name).sinus_margin_m * 1e3 == pytest.approx(margin_mm)


def test_margin_is_where_the_painted_sinus_ends_across_the_standard_plane():
    # paint the sinus along y_O through the organ's centre: its edge away from the hilum is at -margin
    kidney = get_phantom("kidney_unseen")
    y = np.linspace(-3e-3, 3e-3, 6001)
    zeros = np.zeros_like(y)
    parts = dict(kidney._parts_O((zeros, y, zeros)))
    edge = y[parts["sinus"]].min()
    assert edge == pytest.approx(-kidney.sinus_margin_m, abs=2e-6)


def test_selection_takes_the_first_seeds_at_or_below_the_threshold():
    margins = {3: 0.7, 4: 0.6, 5: 0.2, 6: 0.61, 7: 0.1}
    assert margins_script.select_small_margins(margins, 0.6, 2) == [4, 5]
    with pytest.raises(ValueError, match="only 3 seeds"):
        margins_script.select_small_margins(margins, 0.6, 4)


def test_protocol_selection_is_reproduced_and_bad_input_is_refused(tmp_path, capsys):
    report = tmp_path / "margins.json"
    assert margins_script.main(["--first", "50", "--last", "60", "--report", str(report)]) == 0
    out = json.loads(report.read_text())
    assert out["selected"] == [51, 52, 54, 55, 57, 58]          # docs/reports/reward/sixteenth/protocol.md
    assert all(out["sinus_margin_mm"][f"kidney_random_{k}"] <= 0.6 for k in out["selected"])
    assert out["sinus_margin_mm"]["kidney_random_53"] > 0.6
    assert "selected" in capsys.readouterr().out
    assert margins_script.main(["--first", "50", "--last", "60", "--report", str(report)]) == 2
    assert "exists" in capsys.readouterr().err
    assert margins_script.main(["--first", "10", "--last", "5"]) == 2
    assert "--first" in capsys.readouterr().err
