"""Reward calibration: a monotonic map fitted on training demonstrations (known answer, ranking kept)."""

import numpy as np
import pytest

from reward_synthetic import make_demos
from sonographer.errors import DataError
from sonographer.models.evaluation import spearman
from sonographer.models.ranking import fit_global_distance, state_differences
from sonographer.models.scoring import apply_calibration, fit_calibration


def test_fit_and_apply_calibration_known_answer():
    demos = make_demos(3, seed=2)
    distance = fit_global_distance([state_differences(d.X_RefI) for d in demos])
    # A stand-in "network": raw reward = 0.2 + 0.6 (1 - D) of the frame with that image (looked up).
    table = {}
    for d in demos:
        D = distance(state_differences(d.X_RefI))
        for frame, dist in zip(d.frames, D):
            table[frame.tobytes()] = 0.2 + 0.6 * (1.0 - dist)
    raw = lambda images: np.array([table[im.tobytes()] for im in images])
    cal = fit_calibration(raw, demos, distance, fraction=0.1)
    assert 0.2 < cal["low"] < cal["high"] <= 0.8 + 1e-12
    r = raw(demos[0].frames)
    out = apply_calibration(r, cal)
    assert out.min() >= 0.0 and out.max() <= 1.0
    assert apply_calibration(np.array([cal["high"], cal["low"]]), cal).tolist() == [1.0, 0.0]
    assert spearman(out, r) == pytest.approx(1.0)  # monotonic: rankings unchanged where not clipped
    with pytest.raises(DataError, match="cannot calibrate"):
        fit_calibration(lambda images: 1.0 - raw(images), demos, distance)
