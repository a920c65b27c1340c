"""``sonographer gridworld``: the paper's Table 1 grid-world benchmark, ours beside the paper's.

Examples::

    sonographer gridworld
    sonographer gridworld --seed 3 --report gridworld.json --plot gridworld_maps.png
    sonographer gridworld --repetitions 5 --targets point      # a quick look
"""

from __future__ import annotations

import argparse
import sys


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
    parser.add_argument("--seed", type=int, default=0, help="seed of every random draw (default 0)")
    parser.add_argument("--report", default=None, metavar="PATH", help="write the JSON report here")
    parser.add_argument("--plot", default=None, metavar="PATH",
                        help="write the reward-map figure here (.png, .pdf or .svg)")
    parser.add_argument("--plot-target", type=int, default=0, metavar="N",
                        help="which of the random targets the figure shows (default 0)")
    parser.add_argument("--repetitions", type=int, default=20, metavar="N",
                        help="random targets per target kind (default 20, as the paper)")
    parser.add_argument("--starts", type=int, default=20, metavar="N",
                        help="random starts per target (default 20, as the paper)")
    parser.add_argument("--targets", nargs="+", choices=("point", "line"), default=["point", "line"],
                        help="target kinds (default: point line)")
    parser.add_argument("--goal-tolerance", type=float, default=0.0, metavar="F",
                        help="protocol: goal cells are within F (of the map's range) of its maximum "
                             "(default 0: the maximum itself; a sensitivity check, not the benchmark)")
    parser.add_argument("--encoder", choices=("onehot", "coordinates"), default="onehot",
                        help="cell encoder of the ranking learners (default onehot)")
    parser.add_argument("--ablation", action="store_true",
                        help="add two rows: each of the improvement's changes alone (pairing, score loss)")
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
    for path in (args.report, args.plot):
        if path is not None:
            check_output_path(path)
    if args.report and args.plot and os.path.abspath(args.report) == os.path.abspath(args.plot):
        raise SonographerError("--report and --plot name the same file; give two paths")
    if not 0 <= args.plot_target < args.repetitions:
        raise SonographerError(f"--plot-target must be in [0, {args.repetitions - 1}]; got {args.plot_target}")
    methods = METHODS + (ABLATIONS if args.ablation else ())
    config = BenchmarkConfig(repetitions=args.repetitions, starts=args.starts, targets=tuple(args.targets),
                             methods=methods, goal_tolerance=args.goal_tolerance,
                             ranking=RankingConfig(encoder=args.encoder))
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
