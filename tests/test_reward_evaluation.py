"""The evaluation's summary figures: means and their standard errors over demonstrations."""

import math

import numpy as np
import pytest

from sonographer.errors import SonographerError
from sonographer.models.evaluation import evaluate_demonstrations, mean_and_sem, paired_differences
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


def _evaluation(rows):
    return {"demonstrations": [{"name": n, "phantom": p, "spearman": s, "last_frame_reward": l} for n, p, s, l in rows]}


def test_paired_differences_hand_computed():
    first = _evaluation([("a0", "a", 0.80, 0.90), ("a1", "a", 0.70, 1.00), ("b0", "b", 0.50, 0.60)])
    second = _evaluation([("b0", "b", 0.40, 0.90), ("a1", "a", 0.75, 0.95), ("a0", "a", 0.90, 0.90)])  # any order
    paired = paired_differences(first, second)
    rows = {r["name"]: r for r in paired["demonstrations"]}
    assert rows["b0"]["spearman"] == pytest.approx([0.50, 0.40, -0.10])
    a = paired["per_phantom"]["a"]["spearman"]               # differences +0.10 and +0.05
    assert a["mean_difference"] == pytest.approx(0.075) and a["second_higher"] == 2 and a["count"] == 2
    assert a["sem"] == pytest.approx(np.std([0.10, 0.05], ddof=1) / math.sqrt(2))
    last = paired["overall"]["last_frame_reward"]            # 0, -0.05, +0.30
    assert last["mean_difference"] == pytest.approx(0.25 / 3) and last["second_higher"] == 1
    with pytest.raises(SonographerError, match="not on the same demonstrations"):
        paired_differences(first, _evaluation([("a0", "a", 0.8, 0.9)]))
    with pytest.raises(SonographerError, match="not on the same demonstrations"):  # a name twice in the second
        paired_differences(first, _evaluation([*[(r["name"], r["phantom"], 0.5, 0.5) for r in
                                                 first["demonstrations"]], ("a0", "a", 0.1, 0.1)]))
