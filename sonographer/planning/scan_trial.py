"""One trial of ``sonographer experiment``: the full scan on a placed phantom from a random start pose.

The experiment runner (:mod:`sonographer.planning.experiment`) calls a trial function with each
:class:`~sonographer.planning.experiment.TrialSpec`; here that function is
``functools.partial(scan_trial, settings, scorers=ScorerCache())``.  Reward models are loaded through
the :class:`ScorerCache` the caller passes, so trials run in one process share one load per checkpoint;
there is no module-level cache (a trial sent to a worker process takes a copy of the cache with it).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

from sonographer.planning.scan_run import RunScan
from sonographer.planning.scan_setup import explicit_imaging_size, place_phantom


@dataclass(frozen=True)
class ScanTrialSettings:
    """What every trial of ``sonographer experiment`` shares (picklable, for worker processes).

    Attributes:
        scenario: scenario name or path (its phantom placement gives the rotation point).
        models: anatomy -> checkpoint path ("" = the shipped model of that anatomy).
        strategy: fine-search strategy, or "" for the scenario's.
        max_sim_time_s: a trial that has not finished by then fails, simulated seconds.
    """

    scenario: str = "default"
    models: tuple[tuple[str, str], ...] = ()
    strategy: str = ""
    max_sim_time_s: float = 900.0


class ScorerCache:
    """Reward scorers by checkpoint path, each loaded once by its owner.

    Args:
        scorers: scorers to hold from the start, by the path a settings' ``models`` names them with
            (e.g. a stand-in scorer in tests).
    """

    def __init__(self, scorers: dict[str, Any] | None = None):
        self._scorers: dict[str, Any] = dict(scorers or {})

    def get(self, path: str):
        """The scorer of checkpoint ``path``, loading it on first use."""
        if path not in self._scorers:
            from sonographer.models.scoring import RewardScorer

            self._scorers[path] = RewardScorer.from_checkpoint(path)
        return self._scorers[path]

    def for_kind(self, kind: str, settings: ScanTrialSettings):
        """The scorer of anatomy ``kind``: the settings' model for it, else the shipped one."""
        from sonographer.models.scoring import default_checkpoint

        return self.get(dict(settings.models).get(kind) or str(default_checkpoint(kind)))

    def __len__(self) -> int:
        return len(self._scorers)


def scan_trial(settings: ScanTrialSettings, spec, scorers: ScorerCache | None = None) -> dict[str, Any]:
    """One experiment trial: the scenario with ``spec``'s phantom, rotation, seed and start pose.

    The phantom is placed by :func:`~sonographer.planning.scan_setup.place_phantom` (rotated by
    ``spec.phantom_yaw_deg`` about its placement point, imaged with its anatomy's preset); the live
    image size follows the reward model unless the scenario file sets ``imaging.rows/cols``.

    Args:
        settings: what all trials share.
        spec: a ``TrialSpec``.
        scorers: where reward models are loaded and kept (None: a fresh cache for this trial only).

    Returns:
        The trial's ``e_d_mm``, ``e_r_deg``, ``max_force_N``, ``fine_moves``, ``n_coarse_images``,
        ``coarse_plan_s`` and the other keys below, and its status.
    """
    from sonographer.diagrams.acquisition import default_start_pose
    from sonographer.diagrams.station import phantom_pose_in_world
    from sonographer.imaging.phantoms import get_phantom
    from sonographer.scenario import load_scenario, resolve_scenario_path

    scorers = scorers if scorers is not None else ScorerCache()
    scenario = place_phantom(load_scenario(settings.scenario), spec.anatomy, yaw_deg=spec.phantom_yaw_deg)
    scorer = scorers.for_kind(get_phantom(spec.anatomy).kind, settings)
    rows, cols = scorer.image_shape
    if explicit_imaging_size(resolve_scenario_path(settings.scenario)):
        rows, cols = scenario.imaging.rows, scenario.imaging.cols  # a mismatch is then refused clearly
    scenario = dataclasses.replace(
        scenario, random_seed=spec.seed,
        imaging=dataclasses.replace(scenario.imaging, seed=spec.seed % (2 ** 31), rows=rows, cols=cols))
    if settings.strategy:
        scenario = dataclasses.replace(scenario, fine_search=dataclasses.replace(scenario.fine_search,
                                                                                 strategy=settings.strategy))
    X_WPh = phantom_pose_in_world(scenario)
    X_start = default_start_pose(X_WPh, spec.start_offset_m, spec.start_yaw_rad)
    result = RunScan(scenario, scorer, X_WI_start=X_start, progress=False, video_period_s=None,
                     max_sim_time_s=settings.max_sim_time_s)
    r = result.report
    keys = ("status", "failure", "e_d_mm", "e_r_deg", "e_3d_mm", "coarse_e_d_mm", "coarse_e_r_deg", "max_force_N",
            "fine_moves", "n_coarse_images", "coarse_plan_s", "sim_time_s", "total_wall_s", "chosen_candidate",
            "coarse_candidates", "fine_corrections")
    out = {k: r.get(k) for k in keys}
    if r["status"] != "done":
        out["error"] = f"scan failed: {r['failure']}"
    return out
