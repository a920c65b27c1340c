"""KidneyPhantom.sinus_margin_m and sonographer sinus-margins (sonographer.imaging.sinus_margins)."""

import json

import numpy as np
import pytest

from sonographer.cli import main
from sonographer.errors import SonographerError
from sonographer.imaging.phantoms import get_phantom
from sonographer.imaging.sinus_margins import select_small_margins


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
    assert select_small_margins(margins, 0.6, 2) == [4, 5]
    with pytest.raises(SonographerError, match="only 3 seeds"):
        select_small_margins(margins, 0.6, 4)


def test_the_command_reports_margins_and_its_selection(tmp_path, capsys):
    report = tmp_path / "margins.json"
    assert main(["sinus-margins", "--first", "50", "--last", "53", "--max-mm", "0.6", "--report", str(report)]) == 0
    out = json.loads(report.read_text())
    margins = out["sinus_margin_mm"]
    assert sorted(margins) == [f"kidney_random_{k}" for k in range(50, 54)]
    assert out["selected"] == [k for k in range(50, 54) if margins[f"kidney_random_{k}"] <= 0.6]
    assert margins["kidney_random_50"] == pytest.approx(
        get_phantom("kidney_random_50").sinus_margin_m * 1e3)
    assert "selected" in capsys.readouterr().out
    assert main(["sinus-margins", "--first", "10", "--last", "5"]) == 2
    assert "first <= last" in capsys.readouterr().err
    assert main(["sinus-margins", "--first", "50", "--last", "51", "--max-mm", "-1", "--count", "1"]) == 2
    assert "only 0 seeds" in capsys.readouterr().err
