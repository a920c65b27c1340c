"""The evaluation's summary figures: means and their standard errors over demonstrations."""

import math

import numpy as np
import pytest

from sonographer.models.evaluation import evaluate_demonstrations, mean_and_sem
from reward_synthetic import make_demos


def test_mean_and_sem_hand_computed():
    mean, sem = mean_and_sem([0.8, 0.9, 1.0, float("nan")])  # NaN (a constant curve) is left out
    assert mean == pytest.approx(0.9)
    assert sem == pytest.approx(0.1 / math.sqrt(3))          # sample std 0.1 over three values
    assert math.isnan(mean_and_sem([0.7])[1])                # one demonstration: no standard error
    assert all(math.isnan(x) for x in mean_and_sem([]))


def test_per_phantom_and_overall_standard_errors_follow_the_demonstrations():
    demos = make_demos(3, seed=1, phantom="a") + make_demos(2, seed=2, phantom="b", gain=0.6)
    ev = evaluate_demonstrations(lambda images: images.mean(axis=(1, 2)) / 255.0, demos)
    rows = ev["demonstrations"]
    for phantom, count in (("a", 3), ("b", 2)):
        last = [r["last_frame_reward"] for r in rows if r["phantom"] == phantom]
        summary = ev["per_phantom"][phantom]
        assert summary["count"] == count
        assert summary["last_frame_reward_sem"] == pytest.approx(np.std(last, ddof=1) / math.sqrt(count))
        assert summary["last_frame_reward_sem"] > 0
    spearmans = [r["spearman"] for r in rows]
    assert ev["spearman"] == pytest.approx(np.mean(spearmans))
    assert ev["spearman_sem"] == pytest.approx(np.std(spearmans, ddof=1) / math.sqrt(5))
