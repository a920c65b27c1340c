"""The grid-world benchmark over several seeds: runs (optionally in parallel) and mean +- sd tables.

Each seed is a complete, independent run of :func:`.benchmark.run_benchmark` (its own targets,
demonstrations, networks, Q-learning and starts).  A figure's spread over seeds is the sample
standard deviation (``ddof = 1``) of the per-seed figures; with one seed it is undefined (``None`` in
the report, ``-`` in the table).
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from sonographer.errors import SonographerError
from sonographer.gridworld.benchmark import (METHOD_LABELS, PAPER_SUCCESS_RATE, BenchmarkConfig, BenchmarkResult,
                                             run_benchmark)

AGGREGATED_KEYS: tuple[str, ...] = ("success_rate", "map_target_recovered",
                                    "map_target_recovered_on_demonstrated_cells", "map_argmax_on_target",
                                    "success_rate_max_goal", "ranking_final_loss")
"""Report figures (``[method][kind]``) averaged over seeds."""


def _run_one(config: BenchmarkConfig, seed: int) -> BenchmarkResult:
    """One seed in a worker process: single-threaded torch, no progress bar."""
    import torch

    torch.set_num_threads(1)
    return run_benchmark(config, seed=seed, progress=False)


def run_seeds(config: BenchmarkConfig, seeds: Sequence[int], processes: int = 1,
              progress: bool = False) -> list[BenchmarkResult]:
    """Runs the benchmark once per seed; returns the results in the order of ``seeds``.

    ``processes > 1`` runs seeds in that many worker processes (spawned, one torch thread each); the
    results equal the one-process results, seed for seed.
    """
    seeds = [int(s) for s in seeds]
    if not seeds:
        raise SonographerError("give at least one seed")
    if len(set(seeds)) != len(seeds):
        raise SonographerError(f"seeds repeat: {seeds}; give distinct seeds")
    if processes < 1:
        raise SonographerError(f"--processes must be at least 1; got {processes}")
    if processes == 1 or len(seeds) == 1:
        return [run_benchmark(config, seed=s, progress=progress) for s in seeds]
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    with ProcessPoolExecutor(max_workers=min(processes, len(seeds)),
                             mp_context=multiprocessing.get_context("spawn")) as pool:
        return list(pool.map(_run_one, [config] * len(seeds), seeds))


def mean_sd(values: Sequence[float]) -> dict:
    """``{"mean", "sd", "values"}`` of per-seed figures; ``sd`` is the sample sd, ``None`` for one value."""
    values = [float(v) for v in values]
    sd = float(np.std(values, ddof=1)) if len(values) > 1 else None
    return {"mean": float(np.mean(values)), "sd": sd, "values": values}


def aggregate_reports(reports: Sequence[dict]) -> dict:
    """Mean +- sd over seeds of every :data:`AGGREGATED_KEYS` figure, plus the order of the methods.

    Args:
        reports: per seed, :meth:`BenchmarkResult.report` (all with the same methods and kinds).

    Returns:
        ``{key: {method: {kind: {"mean", "sd", "values"}}}}`` for every key, ``"seeds"``, and
        ``"order"``: per kind, the methods from the highest to the lowest mean success rate.
    """
    if not reports:
        raise SonographerError("no reports to aggregate")
    out: dict = {"seeds": [r["seed"] for r in reports]}
    for key in AGGREGATED_KEYS:
        first = reports[0][key]
        out[key] = {m: {k: mean_sd([r[key][m][k] for r in reports]) for k in first[m]} for m in first}
    rates = out["success_rate"]
    kinds = list(next(iter(rates.values())))
    out["order"] = {k: sorted(rates, key=lambda m: -rates[m][k]["mean"]) for k in kinds}
    kinds_demonstrated = reports[0]["target_cells_demonstrated"]
    out["target_cells_demonstrated"] = {k: mean_sd([r["target_cells_demonstrated"][k] for r in reports])
                                        for k in kinds_demonstrated}
    out["paper_success_rate"] = PAPER_SUCCESS_RATE
    return out


def _cell(stat: dict | None, width: int, unit: str = "%") -> str:
    if stat is None:
        return f"{'-':>{width}}"
    sd = "-" if stat["sd"] is None else f"{stat['sd']:.1f}"
    return f"{stat['mean']:.1f} +- {sd}{unit}".rjust(width)


def order_line(aggregate: dict, kind: str) -> str:
    """``"Ground truth > GPSR > ..."`` for ``kind``, by mean success rate (labels without padding)."""
    rates = aggregate["success_rate"]
    names = aggregate["order"][kind]
    parts = [METHOD_LABELS[names[0]].strip()]
    for previous, name in zip(names, names[1:]):
        sign = "=" if rates[name][kind]["mean"] == rates[previous][kind]["mean"] else ">"
        parts.append(f"{sign} {METHOD_LABELS[name].strip()}")
    return " ".join(parts)


def format_seeds_table(aggregate: dict, trials_per_kind: int) -> str:
    """Table 1 over seeds (mean +- sd, the paper's figure beside ours), map criteria and the order."""
    rates = aggregate["success_rate"]
    kinds = list(next(iter(rates.values())))
    seeds = aggregate["seeds"]
    header = f"{'method':<34}" + "".join(f"{k + ' ours':>18}{k + ' paper':>12}" for k in kinds)
    lines = [f"Success rate, mean +- sd over {len(seeds)} seeds ({', '.join(map(str, seeds))}), "
             f"{trials_per_kind} trials per target kind and seed:", header, "-" * len(header)]
    for method in rates:
        row = f"{METHOD_LABELS[method]:<34}"
        for k in kinds:
            paper = PAPER_SUCCESS_RATE.get(method, {}).get(k)
            row += _cell(rates[method][k], 18) + (f"{paper:>11.1f}%" if paper is not None else f"{'-':>12}")
        lines.append(row)
    recovered, argmax = aggregate["map_target_recovered"], aggregate["map_argmax_on_target"]
    shown = aggregate["map_target_recovered_on_demonstrated_cells"]
    max_goal = aggregate["success_rate_max_goal"]
    line_kinds = [k for k in kinds if k in next(iter(max_goal.values()), {})]
    header = (f"{'method':<34}" + "".join(f"{'recovered ' + k:>20}" for k in kinds)
              + "".join(f"{'rec. demo. ' + k:>20}" for k in kinds)
              + "".join(f"{'max on ' + k:>20}" for k in kinds)
              + "".join(f"{k + ' max-goal':>20}" for k in line_kinds))
    covered = aggregate["target_cells_demonstrated"]
    lines += ["", "Map criteria, % of targets. recovered: every target cell above every other cell; rec. demo.: "
              "the same among the cells the demonstrations visited;", "max on: the map's maximum on a target "
              "cell (point-style); max-goal: line success rate with the point-style goal (the map's maximum "
              "alone).", "Target cells some demonstration visited: " + ", ".join(
                  f"{k} {_cell(_percent(covered[k]), 0).strip()}" for k in kinds) + ".", header, "-" * len(header)]
    for method in rates:
        row = f"{METHOD_LABELS[method]:<34}"
        row += "".join(_cell(_percent(recovered[method][k]), 20) for k in kinds)
        row += "".join(_cell(_percent(shown[method][k]), 20) for k in kinds)
        row += "".join(_cell(_percent(argmax[method][k]), 20) for k in kinds)
        row += "".join(_cell(max_goal[method][k], 20) for k in line_kinds)
        lines.append(row)
    lines.append("")
    lines += [f"order ({k}): {order_line(aggregate, k)}" for k in kinds]
    return "\n".join(lines)


def _percent(stat: dict) -> dict:
    """A fraction's mean +- sd as percent."""
    return {"mean": 100.0 * stat["mean"], "sd": None if stat["sd"] is None else 100.0 * stat["sd"],
            "values": [100.0 * v for v in stat["values"]]}
