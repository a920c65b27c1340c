"""The experts' tilt prior: learned from the demonstrations' final poses, stored in the checkpoint, and
used by the coarse planner to break near-ties between planes tilted about the probe's long axis."""

import math
from dataclasses import dataclass

import numpy as np
import pytest
import torch

from sonographer.errors import ConfigError, DataError
from sonographer.geometry import probe_pose_from_vector
from sonographer.models.checkpoint import Checkpoint, load_checkpoint, save_checkpoint
from sonographer.models.networks import NetworkConfig, build_model
from sonographer.planning.coarse import make_pose_grid, plan_coarse
from sonographer.planning.config import CoarsePlannerConfig
from sonographer.planning.tilt_prior import TiltPrior, final_tilts, fit_tilt_prior, loop_tilt_prior
from sonographer.tracked.volume import ProjectionMask


@dataclass
class _Demo:
    name: str
    X_RefI: np.ndarray


def _demo(name, rx_deg, ry_deg=0.0, rz_deg=40.0):
    start = probe_pose_from_vector(0.01, 0.0, 0.05, 0.3, 0.0, 0.0)
    end = probe_pose_from_vector(0.0, 0.0, 0.04, math.radians(rx_deg), math.radians(ry_deg), math.radians(rz_deg))
    return _Demo(name, np.stack([start, end]))


def test_final_tilts_recover_the_pose_vector_angles_whatever_the_yaw():
    for rx, ry, rz in ((3.0, -2.0, 0.0), (-7.5, 1.0, 135.0), (0.0, 0.0, -80.0)):
        X = probe_pose_from_vector(0.1, -0.2, 0.3, math.radians(rx), math.radians(ry), math.radians(rz))
        np.testing.assert_allclose(np.degrees(final_tilts(X[None]))[0], [rx, ry], atol=1e-9)


def test_fit_tilt_prior_known_answer_and_bad_input():
    demos = [_demo("a", 1.0, 0.5), _demo("b", -1.0, -0.5, rz_deg=170.0), _demo("c", 3.0, 0.0)]
    record = fit_tilt_prior(demos)
    assert record["rx_mean_deg"] == pytest.approx(1.0)
    assert record["rx_std_deg"] == pytest.approx(2.0)  # sample std of 1, -1, 3
    assert record["ry_mean_deg"] == pytest.approx(0.0, abs=1e-12)
    assert record["n"] == 3 and record["demonstrations"] == ["a", "b", "c"]
    with pytest.raises(DataError, match="at least 2 demonstrations"):
        fit_tilt_prior(demos[:1])
    upside_up = _Demo("up", np.stack([np.eye(4)]))  # z_I along +z: not a probe pointing down a z-up frame
    with pytest.raises(DataError, match="up end with the probe tilted more than 60 deg"):
        fit_tilt_prior([demos[0], upside_up])


def test_penalty_is_bounded_sign_symmetric_and_zero_at_the_experts_tilt():
    prior = TiltPrior(center_rad=math.radians(2.0), scale_rad=math.radians(5.0), weight=0.05)
    assert prior.penalty(math.radians(2.0)) == pytest.approx(0.0)
    # The probe turned by 180 deg about z_I images the same plane with the tilt's sign flipped.
    assert prior.penalty(math.radians(-2.0)) == pytest.approx(0.0)
    assert prior.penalty(math.radians(7.0)) == pytest.approx(0.05 * (1 - math.exp(-0.5)))
    rx = np.radians(np.linspace(-90, 90, 181))
    p = prior.penalty(rx)
    assert p.shape == rx.shape and np.all(p >= 0) and np.all(p <= 0.05) and p.max() > 0.0499
    np.testing.assert_allclose(p, prior.penalty(-rx))
    assert np.all(TiltPrior(0.0, 0.1, 0.0).penalty(rx) == 0.0)
    with pytest.raises(DataError, match="positive scale"):
        TiltPrior(0.0, 0.0, 0.05)
    with pytest.raises(DataError, match="weight must be >= 0"):
        TiltPrior(0.0, 0.1, -1.0)


def test_loop_prior_takes_the_grid_step_as_smallest_scale_and_is_off_without_record_or_weight():
    record = {"rx_mean_deg": -1.0, "rx_std_deg": 1.5}
    prior = loop_tilt_prior(record, 0.05, math.radians(5.0))
    assert prior.center_rad == pytest.approx(math.radians(-1.0))
    assert prior.scale_rad == pytest.approx(math.radians(5.0))
    wide = loop_tilt_prior({"rx_mean_deg": 0.0, "rx_std_deg": 8.0}, 0.05, math.radians(5.0))
    assert wide.scale_rad == pytest.approx(math.radians(8.0))
    assert loop_tilt_prior(None, 0.05, 0.1) is None
    assert loop_tilt_prior(record, 0.0, 0.1) is None
    assert prior.to_report() == {"center_deg": pytest.approx(-1.0), "scale_deg": pytest.approx(5.0), "weight": 0.05}
    with pytest.raises(DataError, match="bad tilt prior record"):
        loop_tilt_prior({"rx_std_deg": 1.0}, 0.05, 0.1)
    with pytest.raises(ConfigError, match="tilt_prior_weight"):
        CoarsePlannerConfig(tilt_prior_weight=-0.1).validate()


def _mask(x_len=0.060, y_len=0.060, spacing=0.001):
    nx, ny = int(round(x_len / spacing)) + 1, int(round(y_len / spacing)) + 1
    return ProjectionMask(mask=np.ones((ny, nx), bool), origin_m=np.array([-x_len / 2, -y_len / 2]),
                          spacing_m=np.array([spacing, spacing]))


def _near_tie_reward(tilted_value):
    """0.5 everywhere, 0.6 at the upright cell (x, y, rz) = (0, 0, 0) and ``tilted_value`` at the same
    cell tilted by +10 deg (rx of probe_pose_from_vector: y_I . z = -sin rx)."""
    def reward(poses):
        rx = -np.arcsin(np.clip(poses[:, 2, 1], -1, 1))
        rz = np.arctan2(poses[:, 1, 0], poses[:, 0, 0])
        at = (np.abs(poses[:, 0, 3]) < 1e-9) & (np.abs(poses[:, 1, 3]) < 1e-9) & (np.abs(rz) < 1e-9)
        out = np.full(len(poses), 0.5)
        out[at & (np.abs(rx) < 1e-9)] = 0.6
        out[at & (np.abs(rx - math.radians(10)) < 1e-9)] = tilted_value
        return out
    return reward


def test_coarse_planner_breaks_a_near_tie_towards_the_experts_tilt_but_not_a_clear_preference():
    config = CoarsePlannerConfig(window=[1, 1, 1, 1], rz_step_deg=45.0, rx_min_deg=-10, rx_max_deg=10,
                                 candidates=2)
    grid = make_pose_grid(_mask(), config, surface_z_m=0.0)
    prior = TiltPrior(center_rad=0.0, scale_rad=math.radians(5.0), weight=0.05)
    near_tie = _near_tie_reward(0.602)
    without = plan_coarse(grid, near_tie, config)
    assert math.degrees(without.vector[3]) == pytest.approx(10.0)
    with_prior = plan_coarse(grid, near_tie, config, tilt_prior=prior)
    assert with_prior.vector[3] == pytest.approx(0.0)
    assert with_prior.tilt_prior is prior
    # The tilted cell is still the other band's candidate, and the smoothed field itself is unchanged.
    assert math.degrees(with_prior.candidate_vectors[1][3]) == pytest.approx(10.0)
    np.testing.assert_array_equal(np.nan_to_num(with_prior.smoothed), np.nan_to_num(without.smoothed))
    assert with_prior.smoothed_reward == pytest.approx(0.6)
    # A tilted plane the reward clearly prefers (by more than the prior's weight) still wins.
    clear = plan_coarse(grid, _near_tie_reward(0.7), config, tilt_prior=prior)
    assert math.degrees(clear.vector[3]) == pytest.approx(10.0)


def test_checkpoint_keeps_the_tilt_record(tmp_path):
    net = NetworkConfig(image_size=(16, 16), channels=(4, 8), latent_dim=4, reward_hidden=(8,))
    torch.manual_seed(0)
    state = build_model("mi-gpsr", net).state_dict()
    record = fit_tilt_prior([_demo("a", 1.0), _demo("b", -0.5)])
    save_checkpoint(tmp_path / "with.pt", Checkpoint("mi-gpsr", net, (16, 16), state, tilt_prior=record))
    save_checkpoint(tmp_path / "without.pt", Checkpoint("mi-gpsr", net, (16, 16), state))
    assert load_checkpoint(tmp_path / "with.pt").tilt_prior == record
    assert load_checkpoint(tmp_path / "without.pt").tilt_prior is None


def test_shipped_checkpoints_carry_the_experts_tilt():
    from sonographer.models.scoring import default_checkpoint

    for anatomy in ("vessel", "heart", "kidney"):
        record = load_checkpoint(default_checkpoint(anatomy)).tilt_prior
        assert record is not None, anatomy
        # The scripted expert ends within about 1 deg of upright (1 deg scatter, plus the station's
        # deflection under the contact force): the record must say so.
        assert abs(record["rx_mean_deg"]) < 3.0 and 0.0 < record["rx_std_deg"] < 3.0, (anatomy, record)
        assert record["n"] >= 5


def test_tilt_prior_weight_loads_from_scenario_yaml_and_bad_values_are_refused(tmp_path):
    from sonographer.errors import SonographerError
    from sonographer.scenario import load_scenario

    assert load_scenario().planner.tilt_prior_weight == 0.05
    path = tmp_path / "s.yaml"
    path.write_text("planner:\n  tilt_prior_weight: 0.0\n")
    assert load_scenario(path).planner.tilt_prior_weight == 0.0
    path.write_text("planner:\n  tilt_prior_weight: -0.5\n")
    with pytest.raises(SonographerError, match="tilt_prior_weight"):
        load_scenario(path)


def test_within_bounds_the_tilt_by_scales_of_the_experts_up_to_the_sign():
    prior = TiltPrior(center_rad=math.radians(2.0), scale_rad=math.radians(5.0), weight=0.05)
    assert prior.within(math.radians(16.9), 3.0) and not prior.within(math.radians(17.1), 3.0)  # 2 + 15 deg
    # -13 deg is 15 deg from the centre, but the plane it images mirrored (+13 deg) is 11 deg from it
    assert prior.within(math.radians(-13.0), 2.5) and not prior.within(math.radians(-25.0), 3.0)
