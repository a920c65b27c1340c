"""The acquisition Diagram: bad input is refused with clear errors; a short scan on the vessel phantom is
pinned against a stored baseline (tests/data/planning_short_scan.json).

Set SONOGRAPHER_REGENERATE_BASELINES=1 to rewrite the baseline after an intended change (here or in
what the scan is made of: the B-mode model, the controller, the compounding).
"""

import json
import math
import os
from pathlib import Path

import numpy as np
import pytest

from sonographer.errors import DataError, SonographerError
from sonographer.models.scoring import RewardScorer
from sonographer.scenario import load_scenario

BASELINE = Path(__file__).parent / "data" / "planning_short_scan.json"


class DarkBandScorer(RewardScorer):
    """Stand-in reward model: darkness of the band 33-39 mm deep across the image (the longitudinal view
    of vessel 1 of vessel_seen, 36 mm deep), relative to the tissue just above it; 0 for an image without
    tissue echoes (no contact).  A closed form of the image, so the test does not depend on a trained
    network."""

    def __init__(self, shape=(64, 64), depth_m=0.05):  # no checkpoint: skip RewardScorer.__init__
        self.image_shape = tuple(shape)
        self.method = "stand-in"
        self._r0, self._r1 = int(0.033 / depth_m * shape[0]), int(0.039 / depth_m * shape[0])

    def score(self, images):
        images = np.asarray(images, float)
        if images.ndim == 2:
            images = images[None]
        if images.shape[1:] != self.image_shape:
            raise DataError(f"stand-in expects {self.image_shape} images, got {images.shape[1:]}")
        band = images[:, self._r0:self._r1, :].mean(axis=1)
        above = images[:, max(0, self._r0 - 6):self._r0 - 2, :].mean(axis=1) + 1.0
        tissue = above.mean(axis=1) > 30.0
        return np.where(tissue, np.clip(1.0 - band / above, 0.0, 1.0).mean(axis=1), 0.0)


def short_scan_scenario():
    scenario = load_scenario()
    scenario.imaging.rows = scenario.imaging.cols = 64
    scenario.scan.region_mm = [[25.0, -30.0], [-25.0, -30.0], [-25.0, 0.0]]  # one 50 mm line over vessel 1
    scenario.planner.rz_step_deg = 15.0
    scenario.planner.rx_min_deg, scenario.planner.rx_max_deg, scenario.planner.rx_step_deg = -10.0, 10.0, 10.0
    scenario.fine_search.max_moves = 10
    scenario.fine_search.settle_s = 0.15
    return scenario


def test_region_off_the_phantom_is_refused():
    from sonographer.diagrams.acquisition import MakeAcquisitionDiagram

    scenario = short_scan_scenario()
    scenario.scan.region_mm = [[25.0, -30.0], [-25.0, -30.0], [-25.0, 60.0]]  # y = 60 mm: the block is 100 mm wide
    with pytest.raises(SonographerError, match="point 3 .* off the phantom's top surface"):
        MakeAcquisitionDiagram(scenario, DarkBandScorer())


def test_region_out_of_reach_is_refused():
    from sonographer.diagrams.acquisition import MakeAcquisitionDiagram

    scenario = short_scan_scenario()
    scenario.phantom.x_mm = 1100.0
    with pytest.raises(SonographerError, match="out of the robot's reach"):
        MakeAcquisitionDiagram(scenario, DarkBandScorer())


def test_reward_model_for_another_image_size_is_refused():
    from sonographer.diagrams.acquisition import MakeAcquisitionDiagram

    with pytest.raises(DataError, match="expects 128x128 images but the live images .* are 64x64"):
        MakeAcquisitionDiagram(short_scan_scenario(), DarkBandScorer(shape=(128, 128)))


def test_diagram_runs_the_fine_search_config_of_the_phantoms_kind():
    from sonographer.diagrams.acquisition import MakeAcquisitionDiagram

    for name, margin, on_position in (("vessel_seen", 0.0, False), ("kidney_seen", 0.2, True)):
        scenario = short_scan_scenario()
        scenario.phantom.name = name
        _, handles = MakeAcquisitionDiagram(scenario, DarkBandScorer())
        assert handles.supervisor.fine.turn_margin == margin, name
        assert handles.supervisor.fine.coarse_prior_position is on_position, name


def test_diagram_takes_the_tilt_prior_from_the_reward_checkpoint():
    from types import SimpleNamespace

    from sonographer.diagrams.acquisition import MakeAcquisitionDiagram

    scorer = DarkBandScorer()
    _, handles = MakeAcquisitionDiagram(short_scan_scenario(), scorer)
    assert handles.tilt_prior is None  # a scorer without a checkpoint has no experts' tilt
    scorer.checkpoint = SimpleNamespace(tilt_prior={"rx_mean_deg": -1.0, "rx_std_deg": 0.5})
    _, handles = MakeAcquisitionDiagram(short_scan_scenario(), scorer)
    prior = handles.tilt_prior
    assert prior.weight == 0.05 and math.degrees(prior.center_rad) == pytest.approx(-1.0)
    assert math.degrees(prior.scale_rad) == pytest.approx(10.0)  # the short scan's R_x step
    assert handles.supervisor.tilt_prior is prior and handles.planner.tilt_prior is prior
    scenario = short_scan_scenario()
    scenario.planner.tilt_prior_weight = 0.0
    _, handles = MakeAcquisitionDiagram(scenario, scorer)
    assert handles.tilt_prior is None and handles.supervisor.tilt_prior is None


def _pinned(report):
    keys = ("status", "sweep_frames", "n_coarse_images", "fine_moves", "sim_time_s", "e_d_mm", "e_r_deg",
            "coarse_e_d_mm", "coarse_e_r_deg", "max_force_N", "fine_best_reward", "chosen_candidate",
            "fine_corrections")
    out = {k: report[k] for k in keys}
    out["coarse_pose_vector"] = report["coarse_pose_vector"]
    out["final_offset"] = report["final_offset"]
    return out


@pytest.mark.slow
def test_short_scan_regression():
    from sonographer.planning.scan_run import RunScan

    result = RunScan(short_scan_scenario(), DarkBandScorer(), progress=False, video_period_s=None)
    r = result.report
    assert r["status"] == "done", r["failure"]
    assert r["max_force_N"] < 25.0
    assert r["safety_stopped"] is False
    assert r["fine_turn_margin"] == 0.0 and r["fine_coarse_prior_position"] is False  # the vessel's defaults
    assert r["fine_candidate_tilt_sigmas"] == 3.0
    assert r["tilt_prior"] is None  # the stand-in scorer has no checkpoint, so no experts' tilt
    # Ten search moves plus the live checks of the other coarse candidates (R_x bands {0}, {10} deg:
    # one more) and the return to the chosen one when it was not the last checked.
    n_cand = len(r["coarse_candidates"])
    assert n_cand == 2
    assert r["fine_moves"] == 10 + (n_cand - 1) + (r["chosen_candidate"] != n_cand - 1)
    got = json.loads(json.dumps(_pinned(r), default=float))
    if os.environ.get("SONOGRAPHER_REGENERATE_BASELINES") or not BASELINE.exists():
        BASELINE.parent.mkdir(exist_ok=True)
        BASELINE.write_text(json.dumps(got, indent=1) + "\n")
        pytest.skip(f"baseline written to {BASELINE}")
    want = json.loads(BASELINE.read_text())
    for key in ("status", "sweep_frames", "n_coarse_images", "fine_moves", "chosen_candidate"):
        assert got[key] == want[key], key
    for key, tol in (("sim_time_s", 1e-6), ("e_d_mm", 0.05), ("e_r_deg", 0.05), ("coarse_e_d_mm", 1e-6),
                     ("coarse_e_r_deg", 1e-6), ("max_force_N", 0.1), ("fine_best_reward", 5e-3)):
        assert got[key] == pytest.approx(want[key], abs=tol), key
    for key, value in want["coarse_pose_vector"].items():
        assert got["coarse_pose_vector"][key] == pytest.approx(value, abs=1e-6), key
    for key, value in want["final_offset"].items():
        assert got["final_offset"][key] == pytest.approx(value, abs=1e-6), key
    # Ten moves of the fine search already bring the plane closer to the target vessel (the stand-in
    # reward's optimum) than the coarse pose.
    assert r["e_d_mm"] < r["coarse_e_d_mm"] and r["e_r_deg"] < 5.0


SHORT_SCENARIO_YAML = """
imaging: {rows: 64, cols: 64}
scan: {region_mm: [[25, -30], [-25, -30], [-25, 0]]}
planner: {rz_step_deg: 15, rx_min_deg: -10, rx_max_deg: 10, rx_step_deg: 10}
fine_search: {max_moves: 6, settle_s: 0.15}
"""


@pytest.mark.slow
def test_experiment_trial_on_a_rotated_phantom(tmp_path):
    """One experiment trial through scan_trial: phantom yawed 30 deg, random start pose, stand-in model."""
    from sonographer.planning.experiment import ExperimentConfig, make_trials, run_trials, summarize
    from sonographer.planning.scan_trial import ScanTrialSettings, ScorerCache, scan_trial

    scenario = tmp_path / "short.yaml"
    scenario.write_text(SHORT_SCENARIO_YAML)
    scorers = ScorerCache({"stand-in": DarkBandScorer()})
    settings = ScanTrialSettings(scenario=str(scenario), models=(("vessel", "stand-in"),), max_sim_time_s=120.0)
    config = ExperimentConfig(anatomies=["vessel_seen"], rotations_deg=[30.0], trials=1, seed=3)
    spec, = make_trials(config)
    rows = run_trials([spec], __import__("functools").partial(scan_trial, settings, scorers=scorers), progress=False)
    row = rows[0]
    assert row["error"] is None, row["error"]
    n_cand = len(row["coarse_candidates"])
    assert row["status"] == "done" and row["fine_moves"] == 6 + (n_cand - 1) + (row["chosen_candidate"] != n_cand - 1)
    assert row["max_force_N"] < 25.0
    # The region rotates with the phantom: the planned plane still lies along the (rotated) vessel.
    assert row["e_r_deg"] < 10.0 and row["e_d_mm"] < 5.0
    summary = summarize(rows, config)
    assert summary["anatomies"]["vessel_seen"]["rotations"]["30"]["n"] == 1
