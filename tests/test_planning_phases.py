"""The acquisition's phase machine alone: transitions, commands, corrections, candidate checks, search replay."""

import copy
import math

import numpy as np
import pytest

from sonographer.geometry import probe_pose_from_vector
from sonographer.planning.config import FineSearchConfig
from sonographer.planning.fine_search import offset_pose, run_fine_search
from sonographer.planning.motion import face_command, face_standoff
from sonographer.planning.phases import (APPROACH, DONE, FAILED, FINISH, PLAN, SEARCH, STANDOFF_M, SWEEP,
                                         PhaseMachine, SupervisorSettings, TickInputs, replay_search)
from sonographer.planning.trajectories import ProbeCommandPlan

SURFACE_Z = 0.06
COARSE = np.array([0.55, 0.0, SURFACE_Z, 0.0, 0.0, 0.0])


def _sweep():
    poses = [probe_pose_from_vector(0.55 + 0.01 * k, 0.0, SURFACE_Z + 0.003) for k in range(4)]
    return ProbeCommandPlan(np.array([0.0, 1.0, 2.0, 3.0]), np.array(poses), np.array([0.0, 5.0, 5.0, 0.0]),
                            ["approach", "slide", "retract", "done"])


def _machine(n_candidates=1, **fine):
    config = dict(strategy="pattern", max_moves=3, settle_s=0.1, coarse_prior_weight=0.0)
    config.update(fine)
    return PhaseMachine(SupervisorSettings(_sweep(), FineSearchConfig(**config), force_N=5.0, hover_m=0.01,
                                           n_candidates=n_candidates))


class Inputs:
    """The machine's inputs, counting the lazy reads."""

    def __init__(self, ready=0.0, vector=COARSE, candidates=None, reward=0.5, result=None):
        self.ready, self.vector, self.result = ready, np.asarray(vector, float), result
        self.candidates = np.asarray(vector if candidates is None else candidates, float).reshape(-1)
        self.reward = reward  # a number or state -> number
        self.reads = {"reward": 0, "coarse_vector": 0}

    def tick(self, t, state=None, X_WI=None, stop=False):
        def reward():
            self.reads["reward"] += 1
            return self.reward(state) if callable(self.reward) else self.reward

        def vector():
            self.reads["coarse_vector"] += 1
            return self.vector

        if X_WI is None:  # a perfect station: the face sits where the machine aims it
            X_WI = state.goal if state is not None and state.goal is not None else np.eye(4)
        return TickInputs(t=t, X_WI=np.asarray(X_WI, float), contact_force_N=5.0, safety_stopped=stop,
                          coarse_ready=lambda: self.ready, coarse_vector=vector,
                          coarse_candidates=lambda: self.candidates, reward=reward, coarse_result=lambda: self.result)


def _run(machine, state, inputs, t0, until, dt=0.01, X_WI=None):
    """Steps the machine every ``dt`` from ``t0`` until ``until(state)`` or 200 s."""
    k = 0
    while not until(state):
        t = round(t0 + k * dt, 9)
        assert t < 200.0, "the machine did not get there"
        state = machine.step(state, inputs.tick(t, state, None if X_WI is None else X_WI(state)))
        k += 1
    return state, t


def _planned(machine, inputs):
    state = machine.step(machine.initial_state(), inputs.tick(3.0))
    inputs.ready = 1.0
    return machine.step(state, inputs.tick(3.01))


def test_sweep_plays_the_plan_then_waits_for_the_coarse_plan():
    machine, inputs = _machine(), Inputs()
    s0 = machine.initial_state()
    assert s0.phase == SWEEP
    cmd = machine.command(s0, 1.5)
    np.testing.assert_allclose(cmd.X_WI, _sweep().pose(1.5))
    assert cmd.force_N == 5.0 and cmd.segment == "slide"
    assert [machine.recording(s0, t) for t in (0.5, 1.5, 2.5)] == [False, True, False]
    assert machine.step(s0, inputs.tick(2.99)) is s0  # nothing changes before the plan ends
    s1 = machine.step(s0, inputs.tick(3.0))
    assert (s1.phase, s1.t_phase_s, s0.phase) == (PLAN, 3.0, SWEEP)
    cmd = machine.command(s1, 3.5)
    np.testing.assert_allclose(cmd.X_WI, _sweep().X_WI[-1])
    assert (cmd.force_N, cmd.segment, machine.recording(s1, 1.5)) == (0.0, "plan", False)
    assert machine.step(s1, inputs.tick(3.01)) is s1 and inputs.reads["coarse_vector"] == 0
    inputs.ready = -1.0
    failed = machine.step(s1, inputs.tick(3.02))
    assert failed.phase == FAILED and failed.finished
    assert machine.command(failed, 4.0).force_N == 0.0
    np.testing.assert_allclose(machine.command(failed, 4.0).X_WI, _sweep().X_WI[-1])
    assert machine.step(failed, inputs.tick(3.03, stop=True)) is failed  # final


def test_a_safety_stop_fails_every_running_phase():
    machine, inputs = _machine(), Inputs(ready=1.0)
    s = machine.initial_state()
    for _ in range(3):  # sweep, plan, approach
        stopped = machine.step(s, inputs.tick(3.5, s, stop=True))
        assert stopped.phase == FAILED and stopped.t_phase_s == 3.5
        s = machine.step(s, inputs.tick(3.0 if s.phase == SWEEP else 3.01, s))
    assert s.phase == APPROACH


def test_a_ready_plan_starts_the_approach_to_the_mirrored_coarse_pose_and_candidates():
    machine = _machine(n_candidates=3)
    turned = COARSE.copy()
    turned[3], turned[5] = math.radians(5), math.pi  # 135 deg off the comfortable yaw: turned round
    other = np.array([0.56, 0.01, SURFACE_Z, 0.0, 0.0, math.radians(30)])
    inputs = Inputs(vector=turned, candidates=[turned, other, [np.nan] * 6])
    s = _planned(machine, inputs)
    assert s.phase == APPROACH and s.t_phase_s == 3.01 and not s.candidates_done
    np.testing.assert_allclose(s.coarse_vector, [0.55, 0.0, SURFACE_Z, -math.radians(5), 0.0, 0.0], atol=1e-15)
    assert len(s.candidates) == 2  # the NaN row is no candidate
    np.testing.assert_allclose(s.candidates[1], other)
    goal = offset_pose(s.coarse_vector, np.zeros(4))
    np.testing.assert_allclose(s.goal, goal)
    np.testing.assert_allclose(s.approach.X_WI[0], _sweep().X_WI[-1])
    np.testing.assert_allclose(s.approach.X_WI[-1][:3, 3], goal[:3, 3] - face_standoff(goal, STANDOFF_M) * goal[:3, 2])
    assert s.approach.forces_N[-1] == 5.0 and s.approach.forces_N[0] == 0.0
    cmd = machine.command(s, 3.01 + 0.5)
    np.testing.assert_allclose(cmd.X_WI, s.approach.pose(0.5))
    assert cmd.segment == "approach"


def test_the_search_moves_settles_scores_and_finishes_at_its_best_offset():
    def reward_at(offset):
        return float(np.exp(-((offset[0] - 0.004) / 0.006) ** 2))

    machine = _machine()
    inputs = Inputs(reward=lambda s: reward_at(s.pending_offset))
    s = _planned(machine, inputs)
    assert s.candidates_done and s.phase == APPROACH
    end = s.t_phase_s + s.approach.end_time_s
    s, t = _run(machine, s, inputs, 3.02, lambda s: s.phase == SEARCH)
    assert t == pytest.approx(math.ceil(round(end / 0.01, 6)) * 0.01)  # the first tick after the approach
    np.testing.assert_allclose(s.pending_offset, 0.0)  # the pattern search starts at the centre
    np.testing.assert_allclose(s.move.X_WI[0], s.approach.X_WI[-1])
    np.testing.assert_allclose(s.move.X_WI[-1], face_command(s.goal, np.zeros(3), STANDOFF_M))
    assert inputs.reads["reward"] == 0
    s, t = _run(machine, s, inputs, t + 0.01, lambda s: s.finished)
    assert s.phase == DONE
    expected = run_fine_search(machine.settings.fine, reward_at)
    searched = [h for h in s.history if "candidate" not in h]
    assert len(searched) == 3 and inputs.reads["reward"] == 3  # max_moves; one reading per move
    np.testing.assert_allclose([h["offset"] for h in searched], [o for o, _ in expected.history])
    np.testing.assert_allclose(s.final_offset, expected.best_offset)
    assert s.n_moves == 3 and s.best_score == pytest.approx(expected.best_reward)
    for h in searched:  # scored only once settled at the pose
        assert h["reward"] == pytest.approx(reward_at(h["offset"]))
    np.testing.assert_allclose(machine.status(s), [3.0, expected.best_reward, 1.0])
    summary = machine.summary(s)
    assert summary["phase"] == "done" and summary["fine_moves"] == 3 and summary["chosen_candidate"] == 0
    assert summary["best_reward"] == pytest.approx(expected.best_reward)
    final_goal = offset_pose(COARSE, expected.best_offset)
    np.testing.assert_allclose(summary["final_pose_desired"], face_command(final_goal, np.zeros(3), STANDOFF_M))
    cmd = machine.command(s, t + 5.0)
    assert cmd.segment == "done" and cmd.force_N == 5.0


def _settled_in_search(machine, inputs):
    s = _planned(machine, inputs)
    s, t = _run(machine, s, inputs, 3.02, lambda s: s.phase == SEARCH)
    return s, t + round(s.t_move_end_s - t + machine.settings.fine.settle_s + 0.01, 2)


def test_a_lateral_offset_of_the_face_is_corrected_before_scoring():
    machine, inputs = _machine(), Inputs()
    s, t = _settled_in_search(machine, inputs)
    assert machine.step(s, inputs.tick(s.t_move_end_s, s)) is s  # still settling
    pushed = s.goal.copy()
    pushed[:3, 3] += 0.001 * pushed[:3, 1]  # 1 mm across the probe (y_I), none along z_I
    c = machine.step(s, inputs.tick(t, s, X_WI=pushed))
    np.testing.assert_allclose(c.correction_W, -0.001 * s.goal[:3, 1], atol=1e-15)
    assert (c.n_corrections, c.total_corrections, c.phase, len(c.history)) == (1, 1, SEARCH, 0)
    np.testing.assert_allclose(c.move.X_WI[0], s.move.X_WI[-1])
    np.testing.assert_allclose(c.move.X_WI[-1], face_command(s.goal, c.correction_W, STANDOFF_M))
    assert c.move.times_s[0] == t and inputs.reads["reward"] == 0
    # Then, settled where the search asked: scored, and the correction is kept for the next pose.
    t2 = round(c.t_move_end_s + 0.11, 2)
    scored = machine.step(c, inputs.tick(t2, c))
    assert len(scored.history) == 1 and inputs.reads["reward"] == 1
    assert scored.history.last["corrections"] == 1 and scored.n_corrections == 0
    np.testing.assert_allclose(scored.correction_W, c.correction_W)
    # A large error is no deflection, and max_corrections = 0 turns corrections off: both scored at once.
    far = s.goal.copy()
    far[:3, 3] += 0.015 * far[:3, 1]
    assert len(machine.step(s, inputs.tick(t, s, X_WI=far)).history) == 1
    machine0, inputs0 = _machine(max_corrections=0), Inputs()
    s0, t0 = _settled_in_search(machine0, inputs0)
    assert len(machine0.step(s0, inputs0.tick(t0, s0, X_WI=pushed)).history) == 1


@pytest.mark.parametrize("rewards, chosen, extra", [((0.2, 0.9), 1, 1), ((0.9, 0.2), 0, 2)])
def test_candidates_are_checked_live_and_the_best_one_is_searched(rewards, chosen, extra):
    other = np.array([0.56, 0.01, SURFACE_Z, 0.0, 0.0, math.radians(30)])
    machine = _machine(n_candidates=2)
    inputs = Inputs(candidates=[COARSE, other], reward=lambda s: rewards[s.candidate_k])
    s = _planned(machine, inputs)
    s, t = _run(machine, s, inputs, 3.02, lambda s: len(s.candidate_rewards) == 1)
    assert s.candidate_k == 1 and s.extra_moves == 1 and s.phase == APPROACH and s.t_phase_s == t
    # The next approach starts where the first one's command ended, 3 mm above candidate 0's face pose.
    first_goal = offset_pose(COARSE, np.zeros(4))
    np.testing.assert_allclose(s.approach.X_WI[0], face_command(first_goal, np.zeros(3), STANDOFF_M), atol=1e-15)
    np.testing.assert_allclose(s.goal, offset_pose(other, np.zeros(4)))
    s, t = _run(machine, s, inputs, t + 0.01, lambda s: s.candidates_done)
    assert s.candidate_rewards == rewards and s.extra_moves == extra and s.n_moves == extra
    np.testing.assert_allclose(s.coarse_vector, [COARSE, other][chosen])
    assert machine.chosen_candidate(s) == chosen
    checks = [h for h in s.history if "candidate" in h]
    assert [h["candidate"] for h in checks] == [0, 1] and [h["reward"] for h in checks] == list(rewards)
    if chosen == 1:  # already there: a one-knot plan, the search starts at the next tick
        assert len(s.approach.times_s) == 1
    else:  # back to candidate 0
        np.testing.assert_allclose(s.goal, offset_pose(COARSE, np.zeros(4)))
    s, _ = _run(machine, s, inputs, t + 0.01, lambda s: s.phase == SEARCH)
    np.testing.assert_allclose(s.goal, offset_pose([COARSE, other][chosen], np.zeros(4)))


class _FlatPrior:
    def smoothed_at(self, vectors):
        return np.full(len(vectors), 0.25)


def test_the_coarse_prior_is_added_to_the_score_and_required_when_weighted():
    machine, inputs = _machine(coarse_prior_weight=2.0), Inputs(reward=0.5, result=_FlatPrior())
    s, t = _settled_in_search(machine, inputs)
    scored = machine.step(s, inputs.tick(t, s))
    assert scored.scores == (0.5 + 2.0 * 0.25,) and scored.history.last["prior"] == 0.25
    assert scored.best_score == pytest.approx(1.0)
    inputs = Inputs(result=None)
    s = _planned(machine, inputs)
    with pytest.raises(RuntimeError, match="coarse_prior_weight > 0 needs the coarse planner's coarse_result"):
        _run(machine, s, inputs, 3.02, lambda s: s.phase == SEARCH)


def test_replay_search_is_the_search_told_the_same_scores():
    config = FineSearchConfig(strategy="pattern", max_moves=5)
    scores = (0.3, 0.5, 0.1, 0.7, 0.2)
    told = iter(scores)
    live = run_fine_search(config, lambda offset: next(told))
    for n in range(len(scores) + 1):
        replayed = replay_search(config, scores[:n])
        assert replayed.n_moves == n
        if n < len(scores):
            np.testing.assert_allclose(replayed.ask(), live.history[n][0])
    assert replay_search(config, scores).ask() is None
    np.testing.assert_allclose(replay_search(config, scores).best_offset, live.best_offset)
    with pytest.raises(ValueError, match="over after 5 of 6"):
        replay_search(config, scores + (0.9,))


def test_states_are_immutable_values():
    machine, inputs = _machine(), Inputs()
    s, t = _settled_in_search(machine, inputs)
    assert copy.deepcopy(s) is s
    with pytest.raises(Exception):
        s.phase = DONE
    for a in (s.goal, s.coarse_vector, s.pending_offset, s.correction_W):
        assert not a.flags.writeable
    before = (len(s.history), s.scores, s.t_move_end_s)
    after = machine.step(s, inputs.tick(t, s))
    assert (len(s.history), s.scores, s.t_move_end_s) == before and len(after.history) == 1
    summary = machine.summary(after)
    summary["history"][0]["X_WI"][0, 0] = 9.0  # the summary's arrays are copies
    assert after.history.last["X_WI"][0, 0] != 9.0
    assert FINISH > SEARCH  # the phase order the outputs rely on (plan_request: phase >= PLAN)


def test_interleaved_runs_of_one_machine_match_separate_runs():
    # One machine stepping two diverging states in turn (a context and its clone) gives each the result
    # a machine of its own gives it: the machine's search cache cannot mix them up.
    rewards = {"a": lambda o: 1.0 - abs(o[0] - 0.003), "b": lambda o: 1.0 - abs(o[2] + 0.05)}

    def alone(name):
        machine = _machine(max_moves=6)
        inputs = Inputs(reward=lambda s: rewards[name](s.pending_offset))
        s, _ = _run(machine, _planned(machine, inputs), inputs, 3.02, lambda s: s.finished)
        return s

    machine = _machine(max_moves=6)
    inputs = {k: Inputs(reward=lambda s, k=k: rewards[k](s.pending_offset)) for k in rewards}
    states = {k: _planned(machine, inputs[k]) for k in rewards}
    k = 0
    while not all(s.finished for s in states.values()):
        t = round(3.02 + k * 0.01, 9)
        for name in rewards:
            states[name] = machine.step(states[name], inputs[name].tick(t, states[name]))
        k += 1
    for name in rewards:
        expected = alone(name)
        assert states[name].scores == expected.scores and len(states[name].scores) == 6
        np.testing.assert_allclose(states[name].final_offset, expected.final_offset)
    assert states["a"].scores != states["b"].scores
