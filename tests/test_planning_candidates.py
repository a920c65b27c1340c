"""Coarse candidates checked with the live probe, and the supervisor's position correction.

Why these exist (docs/planning.md, "Organ coarse poses and the 90 degree vessel"): the organ reward
models score planes through the organ's long axis alike whatever their tilt, and the moving window
prefers tilted ones, so the best smoothed cell was 25-33 degrees off; and in force mode a tilted probe is
pushed sideways by its own normal force, so the imaging plane sat millimetres from the commanded one.
"""

import math

import numpy as np
import pytest
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import ConstantValueSource, ConstantVectorSource

from sonographer.errors import ConfigError
from sonographer.geometry import probe_pose_from_vector
from sonographer.planning.coarse import make_pose_grid, plan_coarse, tilt_band_candidates
from sonographer.planning.config import CoarsePlannerConfig, FineSearchConfig
from sonographer.planning.tilt_prior import TiltPrior
from sonographer.planning.phases import DONE
from sonographer.systems.fine_search_supervisor import FineSearchSupervisor
from sonographer.planning.trajectories import ProbeCommandPlan
from sonographer.tracked.volume import ProjectionMask


def _mask(x_len=0.080, y_len=0.060, spacing=0.001):
    nx, ny = int(round(x_len / spacing)) + 1, int(round(y_len / spacing)) + 1
    return ProjectionMask(mask=np.ones((ny, nx), bool), origin_m=np.array([-x_len / 2, -y_len / 2]),
                          spacing_m=np.array([spacing, spacing]))


def _tilt_of(poses):
    """rx of probe poses from y_I's vertical component (probe_pose_from_vector: y_I . z = -sin rx)."""
    return -np.arcsin(np.clip(poses[:, 2, 1], -1, 1))


def _organ_like_reward(poses):
    """A closed form with the organ failure's shape: a narrow peak at the standard pose (0, 0, rz 0,
    rx 0) and a broad, higher plateau at |rx| >= 20 degrees (planes through the axis that the window
    likes)."""
    x, y = poses[:, 0, 3], poses[:, 1, 3]
    rx = _tilt_of(poses)
    peak = 0.6 * np.exp(-(x / 0.004) ** 2 - (y / 0.002) ** 2 - (rx / math.radians(3)) ** 2)
    plateau = 0.9 * (np.abs(rx) >= math.radians(19)) * np.exp(-(x / 0.02) ** 2 - ((np.abs(y) - 0.01) / 0.02) ** 2)
    return peak + plateau


def test_tilt_band_candidates_cover_each_band_best_first():
    config = CoarsePlannerConfig(xy_step_mm=2.0, rz_step_deg=30.0, window=[3, 3, 1, 3])
    grid = make_pose_grid(_mask(), config, surface_z_m=0.0)
    result = plan_coarse(grid, _organ_like_reward, config)
    # The smoothed best is on the tilted plateau (the failure), ...
    assert abs(math.degrees(result.vector[3])) >= 20 - 1e-9
    idx = result.candidate_index
    assert len(idx) == 4 and np.array_equal(idx[0], result.index)
    # ... one candidate per |rx| band {0}, {5, 10}, {15, 20}, {25, 30}, in falling smoothed reward, ...
    bands = np.floor(np.abs(np.degrees(grid.rxs[idx[:, 3]])) / 10 + 0.5 + 1e-9)
    assert sorted(bands) == [0, 1, 2, 3]
    values = result.smoothed[tuple(idx.T)]
    assert np.all(np.diff(values) <= 1e-12)
    # ... and the rx = 0 band's candidate is the narrow peak: the standard pose.
    v0 = result.candidate_vectors[list(bands).index(0)]
    np.testing.assert_allclose([v0[0], v0[1], v0[3]], [0.0, 0.0, 0.0], atol=1e-9)
    assert np.cos(v0[5]) == pytest.approx(1.0)


def test_tilt_band_candidates_limits_and_bad_values():
    config = CoarsePlannerConfig(xy_step_mm=4.0, rz_step_deg=45.0, window=[1, 1, 1, 1], candidates=1)
    grid = make_pose_grid(_mask(), config, surface_z_m=0.0)
    result = plan_coarse(grid, _organ_like_reward, config)
    assert len(result.candidate_index) == 1 and np.array_equal(result.candidate_index[0], result.index)
    # A band with no valid cell gives no candidate.
    valid = grid.valid.copy()
    valid[..., np.abs(grid.rxs) > math.radians(12)] = False
    grid2 = type(grid)(grid.xs, grid.ys, grid.rzs, grid.rxs, grid.surface_z_m, valid)
    field = np.where(valid, result.smoothed, np.nan)
    assert len(tilt_band_candidates(grid2, field, 4, math.radians(10))) == 2
    with pytest.raises(Exception, match="k >= 1"):
        tilt_band_candidates(grid, result.smoothed, 0, 0.1)
    with pytest.raises(ConfigError, match="candidates"):
        CoarsePlannerConfig(candidates=0).validate()
    with pytest.raises(ConfigError, match="max_corrections"):
        FineSearchConfig(max_corrections=-1).validate()


# ------------------------------------------------------------------------ supervisor, no physics
SURFACE_Z = 0.06


class FakeProbe(LeafSystem):
    """Kinematic stand-in for the station in force mode: the face slides along the commanded z_I down to
    the surface (z = SURFACE_Z) and is pushed sideways along the horizontal part of y_I by
    ``push_m_per_rad`` times the tilt (the normal force through the pose stiffness); outputs the
    measured pose and a closed-form live reward of it (high at ``p_star`` with the probe upright, 0.05
    when tilted over 15 degrees: no acoustic contact)."""

    def __init__(self, p_star, push_m_per_rad=0.006):
        super().__init__()
        self.p_star, self.push = np.asarray(p_star, float), push_m_per_rad
        self.DeclareAbstractInputPort("X_WI_desired", AbstractValue.Make(RigidTransform()))
        self.DeclareAbstractOutputPort("X_WI", lambda: AbstractValue.Make(RigidTransform()),
                                       lambda c, o: o.set_value(RigidTransform(self.measured(c))))
        self.DeclareVectorOutputPort("reward", 1, self._reward)

    def measured(self, context):
        X = self.get_input_port(0).Eval(context).GetAsMatrix4().copy()
        z = X[:3, 2]
        if abs(z[2]) > 1e-6:
            X[:3, 3] += (SURFACE_Z - X[2, 3]) / z[2] * z
        rx = -math.asin(max(-1.0, min(1.0, X[2, 1])))
        y_h = X[:3, 1].copy()
        y_h[2] = 0.0
        X[:3, 3] += self.push * rx * y_h
        return X

    def _reward(self, context, output):
        X = self.measured(context)
        rx = -math.asin(max(-1.0, min(1.0, X[2, 1])))
        d = np.linalg.norm(X[:2, 3] - self.p_star[:2])
        output.SetAtIndex(0, 0.05 if abs(rx) > math.radians(15) else float(np.exp(-(d / 0.006) ** 2)))


class PeakPrior:
    """Stand-in for a CoarseResult: a smoothed field peaked at ``x_peak`` (W, metres) along x and at
    ``rz_peak`` (radians) in R_z."""

    def __init__(self, x_peak, rz_peak):
        self.x_peak, self.rz_peak = x_peak, rz_peak

    def smoothed_at(self, vectors):
        v = np.asarray(vectors)
        return np.exp(-((v[:, 0] - self.x_peak) / 0.004) ** 2 - ((v[:, 5] - self.rz_peak) / 0.1) ** 2)


def _run_supervisor(candidates, p_star, fine, push=0.006, prior=None, tilt_prior=None):
    X0 = probe_pose_from_vector(0.55, 0.0, SURFACE_Z + 0.05)
    sweep = ProbeCommandPlan(np.array([0.0, 0.1]), np.array([X0, X0]), np.zeros(2), ["approach", "done"])
    builder = DiagramBuilder()
    sup = builder.AddSystem(FineSearchSupervisor(sweep, fine, 5.0, 0.01, n_candidates=len(candidates),
                                                 tilt_prior=tilt_prior))
    probe = builder.AddSystem(FakeProbe(p_star, push))
    consts = {"contact_force": [5.0], "coarse_ready": [1.0], "coarse_vector": candidates[0],
              "coarse_candidates": np.concatenate(candidates), "safety_stopped": [0.0]}
    for name, value in consts.items():
        src = builder.AddSystem(ConstantVectorSource(np.asarray(value, float)))
        builder.Connect(src.get_output_port(), sup.GetInputPort(name))
    builder.Connect(sup.GetOutputPort("X_WI_desired"), probe.get_input_port(0))
    builder.Connect(probe.GetOutputPort("X_WI"), sup.GetInputPort("X_WI"))
    builder.Connect(probe.GetOutputPort("reward"), sup.GetInputPort("reward"))
    if prior is not None:
        src = builder.AddSystem(ConstantValueSource(AbstractValue.Make(prior)))
        builder.Connect(src.get_output_port(), sup.GetInputPort("coarse_result"))
    diagram = builder.Build()
    sim = Simulator(diagram)
    sim.AdvanceTo(150.0 if fine.max_moves == 0 else 80.0)
    context = sim.get_context()
    summary = sup.summary(context)
    assert int(sup.GetOutputPort("phase").Eval(sup.GetMyContextFromRoot(context))[0]) == DONE
    X_meas = probe.measured(probe.GetMyContextFromRoot(context))
    return summary, X_meas


def test_supervisor_checks_candidates_live_and_corrects_the_sideways_push():
    # Candidates best first by the coarse planner: two tilted ones (no acoustic contact live) and the
    # upright one 2 mm from the live optimum.
    p_star = np.array([0.552, 0.001])
    cands = [np.array([0.556, 0.008, SURFACE_Z, math.radians(-25), 0.0, 0.0]),
             np.array([0.553, -0.006, SURFACE_Z, math.radians(20), 0.0, 0.0]),
             np.array([0.550, 0.0, SURFACE_Z, 0.0, 0.0, 0.0])]
    fine = FineSearchConfig(max_moves=12, settle_s=0.1, range_deg=5.0, coarse_prior_weight=0.0)
    summary, X_meas = _run_supervisor(cands, p_star, fine)
    assert summary["chosen_candidate"] == 2
    rewards = [c["live_reward"] for c in summary["candidates"]]
    assert rewards[0] == pytest.approx(0.05) and rewards[1] == pytest.approx(0.05) and rewards[2] > 0.8
    # Two checks after the first and no return (the best was the last checked), plus the search's moves.
    search = [h for h in summary["history"] if "candidate" not in h]
    assert summary["fine_moves"] == 2 + len(search)
    # The tilted candidates were pushed sideways (6 mm/rad x 0.44 rad = 2.6 mm) and corrected.
    assert summary["corrections"] >= 2
    assert np.linalg.norm(X_meas[:2, 3] - p_star) < 0.0025


def test_supervisor_correction_puts_a_tilted_face_where_commanded():
    # One tilted candidate whose live reward is fine (tilt under the contact limit): with corrections the
    # measured face centre at every scored pose is within correct_tol_mm of its goal across z_I; without,
    # it sits the push away (what moved the 90 degree vessel's plane in the loop).
    cand = [np.array([0.55, 0.0, SURFACE_Z, math.radians(-10), 0.0, 0.0])]
    tol = 0.4e-3
    for max_corr in (3, 0):
        fine = FineSearchConfig(max_moves=4, settle_s=0.1, range_deg=5.0, correct_tol_mm=tol * 1e3,
                                max_corrections=max_corr, coarse_prior_weight=0.0)
        summary, X_meas = _run_supervisor(cand, np.array([0.55, 0.0]), fine, push=0.02)
        offsets = [np.linalg.norm(h["X_WI"][:2, 3] - (0.55 + h["offset"][0], h["offset"][1]))
                   for h in summary["history"] if "candidate" not in h]
        push = 0.02 * math.radians(10)  # 3.5 mm
        if max_corr:
            # The along-z_I part of the face position is the force loop's (here: where it meets the
            # surface); across z_I the face is where the search asked.
            for h in summary["history"]:
                z = h["X_WI"][:3, 2]
                goal = probe_pose_from_vector(0.55 + h["offset"][0], h["offset"][1], SURFACE_Z,
                                              math.radians(-10) + h["offset"][3], 0.0, h["offset"][2])
                e = goal[:3, 3] - h["X_WI"][:3, 3]
                assert np.linalg.norm(e - (e @ z) * z) <= tol + 1e-9
            assert summary["corrections"] >= 1
        else:
            assert summary["corrections"] == 0
            assert min(offsets) > 0.8 * push


def test_supervisor_adds_the_coarse_prior_to_the_live_reward():
    # The live reward peaks at x = 0.550 m whatever the yaw; the coarse field at x = 0.560 m and
    # R_z = 0.1 rad.  With weight 0 (the paper) the search ends at the live peak and does not turn; with
    # a large weight it turns to the prior's R_z but keeps the live reward's position (the prior is read
    # at the search centre's x, y), and the history keeps the prior of every pose.
    cand = [np.array([0.555, 0.0, SURFACE_Z, 0.0, 0.0, 0.0])]
    ends = {}
    for weight in (0.0, 3.0):
        fine = FineSearchConfig(settle_s=0.05, range_deg=10.0, coarse_prior_weight=weight)
        summary, X_meas = _run_supervisor(cand, np.array([0.550, 0.0]), fine, prior=PeakPrior(0.560, 0.1))
        ends[weight] = (X_meas[0, 3], summary["final_offset"][2])
        search = [h for h in summary["history"] if "candidate" not in h]
        if weight:
            assert all(0.0 < h["prior"] <= 1.0 for h in search)
            assert summary["best_score"] > summary["best_reward"]
        else:
            assert all(h["prior"] == 0.0 for h in search)
            assert summary["best_score"] == pytest.approx(summary["best_reward"])
    assert abs(ends[0.0][0] - 0.550) < 0.0015 and abs(ends[0.0][1]) < 1e-9
    assert abs(ends[3.0][0] - 0.550) < 0.0015 and abs(ends[3.0][1] - 0.1) < math.radians(1.5)
    # With coarse_prior_position the prior is read at the search pose's own x too: the search ends
    # at the prior's x (0.560 m, worth up to 3 in score against the live reward's 1) and its R_z.
    fine = FineSearchConfig(settle_s=0.05, range_deg=10.0, coarse_prior_weight=3.0, coarse_prior_position=True)
    summary, X_meas = _run_supervisor(cand, np.array([0.550, 0.0]), fine, prior=PeakPrior(0.560, 0.1))
    assert abs(X_meas[0, 3] - 0.560) < 0.0015 and abs(summary["final_offset"][2] - 0.1) < math.radians(1.5)
    with pytest.raises(ConfigError, match="coarse_prior_weight"):
        FineSearchConfig(coarse_prior_weight=-1.0).validate()
    # A diagram that gives the supervisor no coarse result while the prior is on: a clear error.
    with pytest.raises(RuntimeError, match="coarse_prior_weight > 0 needs the coarse planner's coarse_result"):
        _run_supervisor(cand, np.array([0.550, 0.0]), FineSearchConfig(settle_s=0.05, coarse_prior_weight=1.0))


def test_supervisor_candidate_check_keeps_the_coarse_rank_within_the_turn_margin():
    # Candidate 0 (the best smoothed pose) is 2 mm from the live optimum, candidate 1 (turned 5 deg) is
    # 0.5 mm from it: live rewards 0.895 and 0.993.  Without a margin the live check takes candidate 1;
    # with a margin of 0.2 a gain of 0.1 does not overturn the coarse rank.
    p_star = np.array([0.550, 0.0])
    cands = [np.array([0.552, 0.0, SURFACE_Z, 0.0, 0.0, 0.0]),
             np.array([0.5505, 0.0, SURFACE_Z, 0.0, 0.0, math.radians(5)])]
    chosen = {}
    for margin in (0.0, 0.2):
        fine = FineSearchConfig(max_moves=2, settle_s=0.05, coarse_prior_weight=0.0, turn_margin=margin)
        summary, _ = _run_supervisor(cands, p_star, fine)
        rewards = [c["live_reward"] for c in summary["candidates"]]
        assert rewards[0] == pytest.approx(math.exp(-(2 / 6) ** 2), abs=0.03)
        assert rewards[1] == pytest.approx(math.exp(-(0.5 / 6) ** 2), abs=0.03)
        chosen[margin] = summary["chosen_candidate"]
        np.testing.assert_allclose(summary["coarse_vector"], cands[chosen[margin]])
    assert chosen == {0.0: 1, 0.2: 0}


def test_supervisor_lowers_every_compared_score_by_the_tilt_prior():
    # The live reward sees position only (an organ symmetric about the probe's long axis): candidate 0,
    # tilted 10 deg, sits at the live optimum; candidate 1, upright, 1 mm from it (live 0.97).  Without
    # the prior the live check keeps the tilted one; with the experts' prior (upright, weight 0.05:
    # 0.043 at 10 deg) the upright one wins, and every searched pose's score carries its penalty.
    p_star = np.array([0.550, 0.0])
    cands = [np.array([0.550, 0.0, SURFACE_Z, math.radians(10), 0.0, 0.0]),
             np.array([0.551, 0.0, SURFACE_Z, 0.0, 0.0, 0.0])]
    fine = FineSearchConfig(max_moves=10, settle_s=0.05, coarse_prior_weight=0.0)
    prior = TiltPrior(center_rad=0.0, scale_rad=math.radians(5.0), weight=0.05)
    chosen = {}
    for tilt_prior in (None, prior):
        summary, _ = _run_supervisor(cands, p_star, fine, push=0.0, tilt_prior=tilt_prior)
        chosen[tilt_prior is not None] = summary["chosen_candidate"]
        checks = [h for h in summary["history"] if "candidate" in h]
        search = [h for h in summary["history"] if "candidate" not in h]
        if tilt_prior is None:
            assert all(h["tilt_penalty"] == 0.0 for h in summary["history"])
        else:
            assert checks[0]["tilt_penalty"] == pytest.approx(prior.penalty(math.radians(10)))
            assert checks[1]["tilt_penalty"] == pytest.approx(0.0)
            tilted = [h for h in search if abs(h["offset"][3]) > 1e-9]
            assert tilted and all(h["tilt_penalty"] > 0.0 for h in tilted)
    assert chosen == {False: 0, True: 1}
