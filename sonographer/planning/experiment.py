"""Experiment runner: anatomies x phantom rotations x N trials, in parallel processes or on Ray.

Paper, "Results": each phantom rotated by 0, 30, 60 and 90 degrees about a point on the table, ten
independent navigations per rotation, errors summarised as mean +- std and worst case.  Here a trial is
any picklable function ``trial_fn(spec: TrialSpec) -> dict`` (the full Drake scan in
``sonographer experiment``; closed forms in tests) returning at least ``e_d_mm`` and
``e_r_deg`` (and, where it has them, ``max_force_N``, ``fine_moves``, ``n_coarse_images``,
``coarse_plan_s``).  Each trial has its own seed and random start pose, drawn from the experiment seed
with ``numpy.random.SeedSequence`` so that equal seeds give equal trials whatever the worker count.

Parallelism: ``processes > 1`` runs trials in a ``spawn`` process pool (safe with Drake and torch);
``ray_address`` (the optional ``ray`` extra) sends them to a Ray cluster instead (``"local"`` starts a
local Ray instance).  A trial that raises is recorded as failed with its error message, not lost.
"""

from __future__ import annotations

import math
import multiprocessing
import os
import sys
import time
import traceback
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from sonographer.errors import ConfigError, DataError, SonographerError


@dataclass
class ExperimentConfig:
    """An experiment (YAML or CLI flags).

    Attributes:
        anatomies: phantom names (``sonographer.imaging.phantoms.list_phantoms()``).
        rotations_deg: phantom yaw rotations about its placement point, degrees (paper: 0, 30, 60, 90).
        trials: trials per anatomy and rotation (paper: 10).
        seed: experiment seed; every trial's seed and start pose derive from it.
        start_offset_mm: the probe's start pose is drawn uniformly within +- this in x and y, mm.
        start_yaw_deg: ... and within +- this about the vertical, degrees.
        processes: worker processes (1 = run in this process).
        ray_address: a Ray cluster address ("local" for a local instance); None = no Ray.
        success_position_mm: a trial succeeds when its position error is at most this, mm ...
        success_rotation_deg: ... and its rotation error at most this, degrees (the issue's worst case).
        max_force_N: ... and no force above this was measured (paper's safety limit).
    """

    anatomies: list[str] = field(default_factory=lambda: ["vessel", "kidney", "heart"])
    rotations_deg: list[float] = field(default_factory=lambda: [0.0, 30.0, 60.0, 90.0])
    trials: int = 5
    seed: int = 0
    start_offset_mm: float = 20.0
    start_yaw_deg: float = 30.0
    processes: int = 1
    ray_address: str | None = None
    success_position_mm: float = 5.0
    success_rotation_deg: float = 8.0
    max_force_N: float = 25.0

    def validate(self) -> None:
        """Raises :class:`ConfigError` for an empty or impossible experiment."""
        if not self.anatomies:
            raise ConfigError("experiment needs at least one anatomy")
        if not self.rotations_deg:
            raise ConfigError("experiment needs at least one rotation")
        if self.trials < 1:
            raise ConfigError(f"experiment trials must be at least 1, got {self.trials}")
        if self.processes < 1:
            raise ConfigError(f"experiment processes must be at least 1, got {self.processes}")


@dataclass(frozen=True)
class TrialSpec:
    """One navigation trial.

    Attributes:
        anatomy: phantom name.
        phantom_yaw_deg: phantom rotation about the vertical, degrees.
        trial: index within its (anatomy, rotation) group.
        seed: the trial's own seed (B-mode speckle realisation, noise, anything random in the trial).
        start_offset_m: (dx, dy) of the probe's start above the phantom centre, metres.
        start_yaw_rad: the probe's start yaw offset, radians.
    """

    anatomy: str
    phantom_yaw_deg: float
    trial: int
    seed: int
    start_offset_m: tuple[float, float]
    start_yaw_rad: float


def make_trials(config: ExperimentConfig) -> list[TrialSpec]:
    """All trial specs of the experiment, in a fixed order, with seeds and start poses from ``config.seed``."""
    config.validate()
    groups = [(a, float(r)) for a in config.anatomies for r in config.rotations_deg]
    children = np.random.SeedSequence(config.seed).spawn(len(groups) * config.trials)
    specs = []
    for g, (anatomy, rotation) in enumerate(groups):
        for t in range(config.trials):
            child = children[g * config.trials + t]
            rng = np.random.default_rng(child)
            dx, dy = rng.uniform(-1, 1, 2) * config.start_offset_mm * 1e-3
            yaw = math.radians(float(rng.uniform(-1, 1) * config.start_yaw_deg))
            specs.append(TrialSpec(anatomy=anatomy, phantom_yaw_deg=rotation, trial=t,
                                   seed=int(child.generate_state(1)[0]), start_offset_m=(float(dx), float(dy)),
                                   start_yaw_rad=yaw))
    return specs


def _run_one(trial_fn: Callable[[TrialSpec], dict], spec: TrialSpec) -> dict[str, Any]:
    t0 = time.perf_counter()
    if "torch" in sys.modules:  # one thread per worker: several threads on a shared CPU are far slower
        sys.modules["torch"].set_num_threads(1)
    try:
        out = dict(trial_fn(spec))
        out.setdefault("error", None)
    except SonographerError as error:
        out = {"error": f"{type(error).__name__}: {error}"}
    except Exception as error:  # a crashed trial is a result too; keep its last line
        out = {"error": f"{type(error).__name__}: {error}", "traceback": traceback.format_exc(limit=3)}
    out["trial_wall_s"] = time.perf_counter() - t0
    return {**asdict(spec), **out}


def _pool_init() -> None:
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    os.environ.setdefault("MKL_NUM_THREADS", "1")


def _pool_worker(args: tuple[Callable[[TrialSpec], dict], TrialSpec]) -> dict[str, Any]:
    return _run_one(*args)


def execution_order(specs: list[TrialSpec]) -> list[int]:
    """Indices of ``specs`` in the order they run: trial 0 of every (anatomy, rotation) group, then
    trial 1 of every group, ... so that an experiment stopped early still has every group."""
    return sorted(range(len(specs)), key=lambda n: (specs[n].trial, n))


def run_trials(specs: list[TrialSpec], trial_fn: Callable[[TrialSpec], dict], processes: int = 1,
               ray_address: str | None = None, progress: bool = True,
               on_result: Callable[[dict[str, Any]], None] | None = None) -> list[dict[str, Any]]:
    """Runs every spec with ``trial_fn`` and returns one result dict per spec, in spec order.

    Trials run in :func:`execution_order` (each keeps its own seed and start pose, so results do not
    depend on the order); ``on_result`` is called with each result as it arrives (e.g. to append it to
    a file, so that a stopped experiment keeps what finished).  ``trial_fn`` must be a module-level
    function (it is pickled into the workers).
    """
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=len(specs), desc="trials", unit="trial")
    results: list[dict[str, Any] | None] = [None] * len(specs)
    order = execution_order(specs)
    try:
        if ray_address:
            results = _run_on_ray(specs, trial_fn, ray_address, bar)
            if on_result:
                for result in results:
                    on_result(result)
        elif processes <= 1:
            for n in order:
                results[n] = _run_one(trial_fn, specs[n])
                if on_result:
                    on_result(results[n])
                if bar:
                    bar.update()
        else:
            ctx = multiprocessing.get_context("spawn")
            with ctx.Pool(processes, initializer=_pool_init) as pool:
                stream = pool.imap(_pool_worker, [(trial_fn, specs[n]) for n in order])
                for n, result in zip(order, stream):
                    results[n] = result
                    if on_result:
                        on_result(result)
                    if bar:
                        bar.update()
    finally:
        if bar:
            bar.close()
    return results  # type: ignore[return-value]


def _run_on_ray(specs, trial_fn, address: str, bar) -> list[dict[str, Any]]:
    try:
        import ray
    except ImportError:
        raise SonographerError("--ray needs the optional ray extra: pip install 'sonographer[ray]'") from None
    started = False
    if not ray.is_initialized():
        try:
            if address == "local":  # workers on this machine see the driver's import path
                ray.init(include_dashboard=False, log_to_driver=False,
                         runtime_env={"env_vars": {"PYTHONPATH": os.pathsep.join(p for p in sys.path if p),
                                                   "OMP_NUM_THREADS": "1"}})
            else:
                ray.init(address=address, include_dashboard=False, log_to_driver=False)
        except Exception as error:
            raise SonographerError(f"cannot connect to the Ray cluster at '{address}': {error}") from None
        started = True
    try:
        remote = ray.remote(num_cpus=1)(_run_one)
        refs = [remote.remote(trial_fn, s) for s in specs]
        index = {ref: n for n, ref in enumerate(refs)}
        results: list[dict[str, Any] | None] = [None] * len(specs)
        pending = list(refs)
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            for ref in done:
                results[index[ref]] = ray.get(ref)
                if bar:
                    bar.update()
        return results  # type: ignore[return-value]
    finally:
        if started:
            ray.shutdown()


def _stats(values: np.ndarray) -> dict[str, float | None]:
    if len(values) == 0:
        return {"mean": None, "std": None, "worst": None, "best": None}
    return {"mean": float(np.mean(values)), "std": float(np.std(values)), "worst": float(np.max(values)),
            "best": float(np.min(values))}


def trial_succeeded(result: dict[str, Any], config: ExperimentConfig) -> bool:
    """A trial succeeds when it ran, its errors are within the thresholds and the force stayed below the limit."""
    if result.get("error") or result.get("e_d_mm") is None:
        return False
    force = result.get("max_force_N")
    return (result["e_d_mm"] <= config.success_position_mm
            and result["e_r_deg"] <= config.success_rotation_deg
            and (force is None or force <= config.max_force_N))


def summarize(results: list[dict[str, Any]], config: ExperimentConfig) -> dict[str, Any]:
    """Mean +- std, worst and best of the errors, success rate and maximum force per anatomy and per
    (anatomy, rotation) group, and over everything."""
    def block(rows: list[dict[str, Any]]) -> dict[str, Any]:
        ok = [r for r in rows if not r.get("error") and r.get("e_d_mm") is not None]
        forces = [r["max_force_N"] for r in rows if r.get("max_force_N") is not None]  # failed runs too
        out = {"n": len(rows), "n_failed_to_run": len(rows) - len(ok),
               "success_rate": (sum(trial_succeeded(r, config) for r in rows) / len(rows)) if rows else None,
               "e_d_mm": _stats(np.array([r["e_d_mm"] for r in ok], float)),
               "e_r_deg": _stats(np.array([r["e_r_deg"] for r in ok], float)),
               "max_force_N": max(forces) if forces else None}
        for key in ("fine_moves", "n_coarse_images", "coarse_plan_s", "trial_wall_s", "coarse_e_d_mm",
                    "coarse_e_r_deg", "fine_corrections"):
            vals = [r[key] for r in ok if r.get(key) is not None]
            if vals:
                out[f"mean_{key}"] = float(np.mean(vals))
        return out

    summary: dict[str, Any] = {"overall": block(results), "anatomies": {}}
    for anatomy in dict.fromkeys(r["anatomy"] for r in results):
        rows = [r for r in results if r["anatomy"] == anatomy]
        entry = block(rows)
        entry["rotations"] = {f"{rot:g}": block([r for r in rows if r["phantom_yaw_deg"] == rot])
                              for rot in dict.fromkeys(r["phantom_yaw_deg"] for r in rows)}
        summary["anatomies"][anatomy] = entry
    return summary


def plot_errors(results: list[dict[str, Any]], path: str | Path, title: str = "") -> Path:
    """Box plots of position and rotation error per anatomy, one box per rotation (like the paper's
    error figure), with every trial drawn as a dot; writes a PNG and returns its path."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from sonographer.reporting import atomic_write_bytes

    ok = [r for r in results if not r.get("error") and r.get("e_d_mm") is not None]
    anatomies = list(dict.fromkeys(r["anatomy"] for r in results))
    rotations = sorted(dict.fromkeys(r["phantom_yaw_deg"] for r in results))
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    colors = plt.cm.viridis(np.linspace(0.1, 0.9, max(1, len(rotations))))
    width = 0.8 / max(1, len(rotations))
    for ax, key, label in ((axes[0], "e_d_mm", "position error e_d (mm)"),
                           (axes[1], "e_r_deg", "rotation error e_r (deg)")):
        for ri, rot in enumerate(rotations):
            pos = np.arange(len(anatomies)) + (ri - (len(rotations) - 1) / 2) * width
            data = [[r[key] for r in ok if r["anatomy"] == a and r["phantom_yaw_deg"] == rot] for a in anatomies]
            keep = [i for i, d in enumerate(data) if d]
            if keep:
                bp = ax.boxplot([data[i] for i in keep], positions=pos[keep], widths=width * 0.85,
                                patch_artist=True, showfliers=False)
                for patch in bp["boxes"]:
                    patch.set_facecolor(colors[ri])
                    patch.set_alpha(0.6)
            for i in keep:
                jitter = np.linspace(-width * 0.25, width * 0.25, len(data[i])) if len(data[i]) > 1 else [0.0]
                ax.scatter(pos[i] + np.asarray(jitter), data[i], s=10, color="k", zorder=3)
            ax.plot([], [], "s", color=colors[ri], label=f"{rot:g} deg")
        ax.set_xticks(np.arange(len(anatomies)))
        ax.set_xticklabels(anatomies)
        ax.set_ylabel(label)
        ax.grid(axis="y", alpha=0.3)
    axes[1].legend(title="phantom rotation", fontsize=8)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    import io
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=120)
    plt.close(fig)
    return atomic_write_bytes(path, buf.getvalue())


def match_finished(specs: list[TrialSpec], finished: list[dict[str, Any]]) -> dict[int, dict[str, Any]]:
    """Which specs ``finished`` results (e.g. the lines of a partial-trials file) already answer.

    A result answers the spec with its anatomy, phantom rotation and trial number, and must carry that
    spec's seed.  Returns ``{spec index: result}``.

    Raises:
        DataError: a result that belongs to no spec of this experiment (other anatomies, rotations,
            trial count or seed) or answers a spec twice.
    """
    index = {(s.anatomy, float(s.phantom_yaw_deg), s.trial): n for n, s in enumerate(specs)}
    out: dict[int, dict[str, Any]] = {}
    for k, result in enumerate(finished):
        try:
            key = (result["anatomy"], float(result["phantom_yaw_deg"]), int(result["trial"]))
            seed = int(result["seed"])
        except (KeyError, TypeError, ValueError):
            raise DataError(f"finished trial {k + 1} has no anatomy, phantom_yaw_deg, trial and seed") from None
        n = index.get(key)
        if n is None or specs[n].seed != seed:
            raise DataError(f"finished trial {k + 1} ({key[0]}, {key[1]:g} deg, trial {key[2]}, seed {seed}) is not "
                            "a trial of this experiment: give the same --anatomies, --rotations, --trials (or "
                            "more) and --seed as the run that wrote it")
        if n in out:
            raise DataError(f"finished trial {k + 1} ({key[0]}, {key[1]:g} deg, trial {key[2]}) appears twice")
        out[n] = result
    return out


def run_experiment(config: ExperimentConfig, trial_fn: Callable[[TrialSpec], dict],
                   progress: bool = True, on_result: Callable[[dict[str, Any]], None] | None = None,
                   finished: list[dict[str, Any]] | None = None) -> dict[str, Any]:
    """Makes the trials, runs them, summarises; returns ``{"config", "summary", "trials", "wall_s",
    "resumed"}``.  ``on_result``: see :func:`run_trials`.  ``finished``: results of an interrupted run
    of the same experiment (:func:`match_finished`); only the other trials run (``resumed`` counts the
    reused ones), and the report holds both."""
    t0 = time.perf_counter()
    specs = make_trials(config)
    done = match_finished(specs, finished or [])
    todo = [n for n in range(len(specs)) if n not in done]
    fresh = run_trials([specs[n] for n in todo], trial_fn, config.processes, config.ray_address, progress, on_result)
    results = [done[n] if n in done else None for n in range(len(specs))]
    for n, result in zip(todo, fresh):
        results[n] = result
    return {"config": asdict(config), "summary": summarize(results, config), "trials": results,
            "wall_s": time.perf_counter() - t0, "resumed": len(done)}
