"""The benchmark's protocol, determinism, report keys and the ``sonographer gridworld`` command."""

import json

import numpy as np
import pytest

from sonographer.cli import main
from sonographer.errors import SonographerError
from sonographer.gridworld.benchmark import (METHODS, PAPER_SUCCESS_RATE, BenchmarkConfig, format_table,
                                             run_benchmark)
from sonographer.gridworld.criteria import goal_mask, normalize_maps
from sonographer.gridworld.learners import RankingConfig
from sonographer.gridworld.maxent import MaxEntConfig
from sonographer.gridworld.qlearning import QLearningConfig

SMALL = BenchmarkConfig(repetitions=2, starts=5, maxent=MaxEntConfig(iterations=10),
                        ranking=RankingConfig(steps=40), evaluation=QLearningConfig(episodes=300))


def test_protocol_goal_is_the_map_maximum_and_invariant_to_monotone_transforms():
    maps = np.array([[0.1, 0.7, 0.7, 0.2], [3.0, -1.0, 2.0, 2.999]])
    np.testing.assert_array_equal(goal_mask(maps, 0.0), [[False, True, True, False], [True, False, False, False]])
    np.testing.assert_array_equal(goal_mask(np.exp(5 * maps), 0.0), goal_mask(maps, 0.0))
    np.testing.assert_array_equal(goal_mask(maps, 0.01)[1], [True, False, False, True])
    np.testing.assert_allclose(normalize_maps(maps)[0], [0.0, 1.0, 1.0, 1 / 6])
    np.testing.assert_array_equal(normalize_maps(np.ones((1, 3))), [[1.0, 1.0, 1.0]])


@pytest.fixture(scope="module")
def small_result():
    return run_benchmark(SMALL, seed=4, progress=False)


@pytest.mark.slow
def test_benchmark_is_deterministic_per_seed(small_result):
    again = run_benchmark(SMALL, seed=4, progress=False)
    assert again.success_rate == small_result.success_rate
    for kind in ("point", "line"):
        for method in METHODS:
            np.testing.assert_array_equal(again.kinds[kind].maps[method], small_result.kinds[kind].maps[method])
    other = run_benchmark(BenchmarkConfig(repetitions=2, starts=5, methods=("ground_truth",)), seed=5,
                          progress=False)
    assert not np.array_equal(other.kinds["point"].targets, small_result.kinds["point"].targets)


def test_report_has_every_method_and_kind(small_result):
    report = small_result.report()
    assert set(report["success_rate"]) == set(METHODS)
    for method in METHODS:
        assert set(report["success_rate"][method]) == {"point", "line"}
        for kind in ("point", "line"):
            assert 0.0 <= report["success_rate"][method][kind] <= 100.0
            assert len(report["success_rate_per_target"][method][kind]) == 2
    assert report["paper_success_rate"] == PAPER_SUCCESS_RATE
    assert report["trials_per_kind"] == 10
    json.dumps(report)  # plain JSON types only
    # The ground-truth map's goal is the target itself: the plain sparse task.
    gt = small_result.kinds["line"]
    np.testing.assert_array_equal(goal_mask(gt.maps["ground_truth"], 0.0), gt.targets)
    table = format_table(small_result)
    assert "99.3%" in table and "84.5%" in table and "Improved GPSR (ours)" in table


def test_config_rejects_unknown_names():
    with pytest.raises(SonographerError, match="unknown grid-world method"):
        BenchmarkConfig(methods=("ground_truth", "bc"))
    with pytest.raises(SonographerError, match="unknown target kind"):
        BenchmarkConfig(targets=("ring",))


@pytest.mark.slow
def test_cli_writes_report_and_figure(tmp_path, capsys):
    report, figure = tmp_path / "gw.json", tmp_path / "maps.png"
    code = main(["gridworld", "--seed", "1", "--repetitions", "1", "--starts", "4", "--no-progress",
                 "--report", str(report), "--plot", str(figure)])
    assert code == 0
    out = capsys.readouterr().out
    assert "Ground truth" in out and "paper" in out
    data = json.loads(report.read_text())
    assert set(data["success_rate"]) == set(METHODS)
    assert data["seed"] == 1 and data["wall_seconds"] > 0
    assert figure.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_cli_errors_are_one_line(tmp_path, capsys):
    assert main(["gridworld", "--repetitions", "2", "--plot-target", "5"]) == 2
    assert "plot-target" in capsys.readouterr().err
    assert main(["gridworld", "--report", str(tmp_path)]) == 2  # a folder, not a file


def test_pair_accuracy_by_hand():
    from sonographer.gridworld.benchmark import pair_accuracy
    from sonographer.gridworld.world import GridWorld

    world = GridWorld(size=4)
    coords = world.cell_coordinates()
    target = np.zeros(16, bool)
    target[0] = True
    cells = np.array([0, 1, 2, 5])  # distances 0, 1, 2, 2
    perfect = -np.abs(coords - coords[0]).sum(axis=1).astype(float)
    assert pair_accuracy(perfect, target, cells, coords) == 1.0
    assert pair_accuracy(-perfect, target, cells, coords) == 0.0
    flat = np.zeros(16)
    assert pair_accuracy(flat, target, cells, coords) == 0.5
    # Swapping the rewards of cells 1 and 2: of the 5 pairs at different distances, (0, 1), (0, 2) and
    # (0, 5) stay right, (1, 2) turns wrong and (1, 5) becomes a tie (half): 3.5 / 5.
    swapped = perfect.copy()
    swapped[[1, 2]] = swapped[[2, 1]]
    assert pair_accuracy(swapped, target, cells, coords) == pytest.approx(3.5 / 5)
