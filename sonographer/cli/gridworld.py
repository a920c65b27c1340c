"""``sonographer gridworld``: the paper's Table 1 grid-world benchmark, ours beside the paper's.

Examples::

    sonographer gridworld
    sonographer gridworld --seed 3 --report gridworld.json --plot gridworld_maps.png
    sonographer gridworld --seeds 0 1 2 3 4 --report gridworld5.json   # Table 1 as mean +- sd
    sonographer gridworld --repetitions 5 --targets point      # a quick look
"""

from __future__ import annotations

import argparse
import sys
from typing import TYPE_CHECKING

from sonographer.cli import _args

if TYPE_CHECKING:
    from sonographer.gridworld.benchmark import BenchmarkConfig


def register(subparsers) -> None:
    """Adds ``sonographer gridworld``."""
    parser = subparsers.add_parser(
        "gridworld", help="grid-world benchmark (paper Table 1): ME-IRL, PTR, GPSR and ours vs ground truth",
        description="For random point and 1 x 5 line targets in a 20 x 20 grid: sub-optimal demonstrations "
                    "from a briefly trained Q-learner, reward maps from ME-IRL, PTR, GPSR and our improved "
                    "GPSR (nearest-end pairing, score loss), Q-learning (500 episodes) on each map, success "
                    "of 20 random starts per target. "
                    "Prints the success rates beside the paper's and writes a JSON report and a figure of the "
                    "reward maps (like the paper's Fig. 9).")
    seeding = parser.add_mutually_exclusive_group()
    seeding.add_argument("--seed", type=_args.seed, default=0, help="seed of every random draw (default 0)")
    seeding.add_argument("--seeds", type=_args.seed, nargs="+", default=None, metavar="S",
                         help="run once per seed and print mean +- sd over the seeds")
    parser.add_argument("--processes", type=_args.IntRange(1, 256, "a process count"), default=1, metavar="N",
                        help="with --seeds: run the seeds in N worker processes (default 1)")
    parser.add_argument("--report", default=None, metavar="PATH", help="write the JSON report here")
    parser.add_argument("--plot", default=None, metavar="PATH",
                        help="write the reward-map figure here (.png, .pdf or .svg)")
    parser.add_argument("--plot-target", type=_args.non_negative_int, default=0, metavar="N",
                        help="which of the random targets the figure shows (default 0)")
    parser.add_argument("--repetitions", type=_args.IntRange(1, 10000, "a count"), default=20, metavar="N",
                        help="random targets per target kind (default 20, as the paper)")
    parser.add_argument("--starts", type=_args.IntRange(1, 10000, "a count"), default=20, metavar="N",
                        help="random starts per target (default 20, as the paper)")
    parser.add_argument("--targets", nargs="+", choices=("point", "line"), default=["point", "line"],
                        help="target kinds (default: point line)")
    parser.add_argument("--goal-tolerance", type=_args.FiniteFloat(0.0, 1.0, high_open=True), default=0.0, metavar="F",
                        help="protocol: widen the goal (the map's |target| best cells) by F of the map's "
                             "range (default 0; a sensitivity check, not the benchmark)")
    parser.add_argument("--encoder", choices=("onehot", "coordinates"), default="onehot",
                        help="cell encoder of the ranking learners (default onehot)")
    parser.add_argument("--ablation", action="store_true",
                        help="add three rows: each of the improvement's changes alone (pairing, score loss) "
                             "and PTR with k_re = 1 on the [0, 1] reward")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.set_defaults(func=run_gridworld_command)


def run_gridworld_command(args: argparse.Namespace) -> int:
    """Runs the benchmark, prints the table, writes the report and the figure."""
    import os
    import time

    import torch

    from sonographer.errors import SonographerError
    from sonographer.gridworld.benchmark import ABLATIONS, METHODS, BenchmarkConfig, format_table, run_benchmark
    from sonographer.gridworld.learners import RankingConfig
    from sonographer.reporting import check_output_path, write_json_report

    torch.set_num_threads(1)
    for flag, path, suffixes in (("--report", args.report, (".json",)), ("--plot", args.plot, (".png", ".pdf", ".svg"))):
        if path is not None:
            check_output_path(path, suffixes=suffixes, flag=flag)
    if args.report and args.plot and os.path.abspath(args.report) == os.path.abspath(args.plot):
        raise SonographerError("--report and --plot name the same file; give two paths")
    if args.seeds is not None and len(set(args.seeds)) != len(args.seeds):
        raise SonographerError(f"--seeds {' '.join(map(str, args.seeds))} names a seed twice; give each seed once")
    if not 0 <= args.plot_target < args.repetitions:
        raise SonographerError(f"--plot-target must be in [0, {args.repetitions - 1}]; got {args.plot_target}")
    methods = METHODS + (ABLATIONS if args.ablation else ())
    config = BenchmarkConfig(repetitions=args.repetitions, starts=args.starts, targets=tuple(args.targets),
                             methods=methods, goal_tolerance=args.goal_tolerance,
                             ranking=RankingConfig(encoder=args.encoder))
    if args.seeds is not None:
        return _run_seeds(args, config)
    start = time.perf_counter()
    cpu = time.process_time()
    result = run_benchmark(config, seed=args.seed, progress=not args.no_progress and sys.stderr.isatty())
    wall, cpu = time.perf_counter() - start, time.process_time() - cpu
    print(format_table(result))
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"wall {wall:.1f} s, CPU {cpu:.1f} s, load average {load:.2f}")
    if args.report:
        report = result.report()
        report["wall_seconds"] = wall
        report["cpu_seconds"] = cpu
        report["load_average_1min"] = load
        write_json_report(args.report, report)
        print(f"report: {args.report}")
    if args.plot:
        from sonographer.gridworld.plotting import plot_reward_maps

        plot_reward_maps(result, args.plot, repetition=args.plot_target)
        print(f"figure: {args.plot}")
    return 0


def _run_seeds(args: argparse.Namespace, config: BenchmarkConfig) -> int:
    """``--seeds``: one run per seed, the mean +- sd table, a report with every seed's report."""
    import os
    import time

    from sonographer.gridworld.seeds import aggregate_reports, format_seeds_table, run_seeds
    from sonographer.reporting import write_json_report

    start = time.perf_counter()
    cpu = time.process_time()
    results = run_seeds(config, args.seeds, processes=args.processes,
                        progress=not args.no_progress and sys.stderr.isatty())
    wall, cpu = time.perf_counter() - start, time.process_time() - cpu  # CPU of this process only
    reports = [r.report() for r in results]
    aggregate = aggregate_reports(reports)
    print(format_seeds_table(aggregate, config.repetitions * config.starts))
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"wall {wall:.1f} s, CPU {cpu:.1f} s (main process), {args.processes} process(es), "
          f"load average {load:.2f}")
    if args.report:
        write_json_report(args.report, {"aggregate": aggregate, "per_seed": reports, "wall_seconds": wall,
                                        "cpu_seconds_main_process": cpu, "processes": args.processes,
                                        "load_average_1min": load})
        print(f"report: {args.report}")
    if args.plot:
        from sonographer.gridworld.plotting import plot_reward_maps

        plot_reward_maps(results[0], args.plot, repetition=args.plot_target)
        print(f"figure: {args.plot} (seed {results[0].seed})")
    return 0
