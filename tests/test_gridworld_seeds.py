"""Multi-seed aggregation of grid-world reports (mean +- sample sd, order) and the --seeds command."""

import numpy as np
import pytest

from sonographer.cli import main
from sonographer.errors import SonographerError
from sonographer.gridworld.benchmark import BenchmarkConfig
from sonographer.gridworld.qlearning import QLearningConfig
from sonographer.gridworld.seeds import aggregate_reports, format_seeds_table, mean_sd, order_line, run_seeds


def _report(seed: int, gt: tuple[float, float], ptr: tuple[float, float], gpsr: tuple[float, float]) -> dict:
    rates = {"ground_truth": {"point": gt[0], "line": gt[1]}, "ptr": {"point": ptr[0], "line": ptr[1]},
             "gpsr": {"point": gpsr[0], "line": gpsr[1]}}
    fractions = {m: {k: v / 100.0 for k, v in d.items()} for m, d in rates.items()}
    return {"seed": seed, "success_rate": rates, "map_target_recovered": fractions,
            "map_target_recovered_on_demonstrated_cells": fractions, "map_argmax_on_target": fractions,
            "success_rate_max_goal": {m: {"line": d["line"]} for m, d in rates.items()},
            "ranking_final_loss": {"ptr": {"point": 0.2, "line": 0.3}, "gpsr": {"point": 0.1, "line": 0.1}},
            "target_cells_demonstrated": {"point": 1.0, "line": 0.8}}


def test_mean_and_sample_sd():
    stat = mean_sd([90.0, 100.0])
    assert stat["mean"] == 95.0 and stat["sd"] == pytest.approx(np.sqrt(50.0))  # ddof = 1: 7.07
    assert mean_sd([42.0]) == {"mean": 42.0, "sd": None, "values": [42.0]}


def test_aggregate_reports_and_order():
    reports = [_report(0, (100, 100), (40, 30), (70, 90)), _report(1, (98, 100), (60, 20), (80, 80)),
               _report(2, (99, 100), (50, 10), (60, 85))]
    agg = aggregate_reports(reports)
    assert agg["seeds"] == [0, 1, 2]
    assert agg["success_rate"]["ptr"]["point"]["mean"] == pytest.approx(50.0)
    assert agg["success_rate"]["ptr"]["point"]["sd"] == pytest.approx(10.0)
    assert agg["success_rate"]["gpsr"]["line"]["values"] == [90.0, 80.0, 85.0]
    assert agg["ranking_final_loss"]["ptr"]["line"]["mean"] == pytest.approx(0.3)
    assert agg["order"] == {"point": ["ground_truth", "gpsr", "ptr"], "line": ["ground_truth", "gpsr", "ptr"]}
    assert order_line(agg, "point") == "Ground truth > GPSR > PTR (published constants)"
    table = format_seeds_table(agg, 400)
    assert "50.0 +- 10.0%" in table and "47.0%" in table and "99.3%" in table
    assert "order (line): Ground truth > GPSR > PTR (published constants)" in table
    # Equal means print as a tie.
    tied = aggregate_reports([_report(0, (100, 100), (70, 30), (70, 90))])
    assert order_line(tied, "point").endswith("GPSR = PTR (published constants)") or \
        order_line(tied, "point").endswith("PTR (published constants) = GPSR")
    assert tied["success_rate"]["ptr"]["point"]["sd"] is None
    assert "70.0 +- -%" in format_seeds_table(tied, 400)


def test_run_seeds_rejects_bad_arguments():
    config = BenchmarkConfig(repetitions=1, starts=2, methods=("ground_truth",))
    with pytest.raises(SonographerError, match="distinct"):
        run_seeds(config, [1, 1])
    with pytest.raises(SonographerError, match="at least one seed"):
        run_seeds(config, [])
    with pytest.raises(SonographerError, match="processes"):
        run_seeds(config, [0, 1], processes=0)


def test_cli_seed_and_seeds_exclude_each_other(capsys):
    try:  # a usage error exits 2 (argparse's SystemExit, or main's return code)
        code = main(["gridworld", "--seed", "1", "--seeds", "0", "1"])
    except SystemExit as exit_info:
        code = exit_info.code
    assert code == 2
    assert "not allowed" in capsys.readouterr().err
    assert main(["gridworld", "--seeds", "3", "3", "--repetitions", "1"]) == 2
    err = capsys.readouterr().err
    assert "3 3" in err or "distinct" in err


@pytest.mark.slow
def test_processes_give_the_same_results_as_one_process():
    config = BenchmarkConfig(repetitions=2, starts=3, methods=("ground_truth",),
                             evaluation=QLearningConfig(episodes=40))
    one = run_seeds(config, [0, 1], processes=1)
    two = run_seeds(config, [0, 1], processes=2)
    for a, b in zip(one, two):
        assert a.seed == b.seed and a.success_rate == b.success_rate
        np.testing.assert_array_equal(a.kinds["line"].targets, b.kinds["line"].targets)
    assert not np.array_equal(one[0].kinds["line"].targets, one[1].kinds["line"].targets)
