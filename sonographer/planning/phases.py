"""The acquisition's phase machine: sweep, wait for the coarse pose, approach it, fine search, finish.

Pure code: :meth:`PhaseMachine.step` maps a :class:`SupervisorState` and the inputs of one tick
(:class:`TickInputs`) to the next state, and :meth:`PhaseMachine.command` maps a state and a time to
the probe command.  States are immutable (a step returns a new one, or the same object when nothing
changed), so a simulation can keep them in its state and clone them freely.

Phases:

1. ``sweep``: plays the multi-line sweep plan (:func:`~sonographer.planning.motion.make_sweep_plan`)
   under force control; frames are recorded on its "slide" segments.
2. ``plan``: waits for the coarse planner (``coarse_ready``: 1 planned, -1 failed).
3. ``approach``: lifts the probe, moves above the coarse pose, descends and presses with the contact
   force (pose mode in the air, force mode from a few millimetres above the surface).  With
   ``n_candidates > 1`` it then checks the coarse planner's other candidates the same way (lift,
   travel, descend, press, settle, read the live reward), and returns to the one with the best live
   reward, which becomes the centre of the search.  Each check after the first and the return count as
   moves.
4. ``search``: asks the fine-search strategy for the next offset, moves there in contact, waits
   ``settle_s``; while the measured face centre is more than ``correct_tol_mm`` from the target across
   z_I (a tilted probe is pushed sideways by its own normal force), shifts the command by the error and
   settles again (at most ``max_corrections`` times, the shift kept for the next pose); then reads the
   live reward and tells the strategy; repeats until the strategy is done.
5. ``finish``: moves to the best pose found and settles; then ``done``.  A safety stop of the station
   ends the run in ``failed``, as does a failed coarse plan.

Scores: the search maximises the live reward, plus ``fine.coarse_prior_weight`` times the coarse
planner's smoothed reward field read at the search pose (see :meth:`PhaseMachine.prior`), less the
tilt prior's penalty of the pose's R_x; the candidate check compares live rewards less the tilt
penalty, in coarse-rank order, with :func:`~sonographer.planning.fine_search.choose_candidate`.

The fine-search strategy is a generator and cannot be copied, so the state keeps the scores told to it
(``scores``) and :func:`replay_search` rebuilds the strategy from them when it is needed (the strategies
are deterministic; the machine keeps the last rebuilt search to extend it by the next score).

Units: SI (m, rad, s, N).  Poses ``X_WI`` (4, 4): the probe's imaging frame I in the world W.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any, Callable, NamedTuple

import numpy as np

from sonographer.planning.append_log import AppendLog
from sonographer.planning.config import FineSearchConfig
from sonographer.planning.fine_search import FineSearch, apply_offset, choose_candidate, offset_pose, tilt_incumbent
from sonographer.planning.motion import (face_command, face_standoff, lateral_error, make_approach_plan,
                                        mirror_to_band, smooth_move_plan)
from sonographer.planning.tilt_prior import TiltPrior
from sonographer.planning.trajectories import ProbeCommandPlan

PHASES = ("sweep", "plan", "approach", "search", "finish", "done", "failed")
"""Phase names; a phase is carried as its index into this tuple."""

SWEEP, PLAN, APPROACH, SEARCH, FINISH, DONE, FAILED = range(len(PHASES))

STANDOFF_M = 0.003
"""Commands in contact put the probe face's lowest corner this far above the surface (force mode
closes the gap), m."""

MAX_CORRECTION_M = 0.010
"""A lateral error that would take the total correction past this is not a deflection: it is left, m."""

_MISSING_PRIOR = ("FineSearchSupervisor: fine_search.coarse_prior_weight > 0 needs the coarse planner's "
                  "coarse_result on the coarse_result input")


def _frozen(a: np.ndarray) -> np.ndarray:
    """A read-only float copy of ``a`` (arrays in a state are shared between its copies)."""
    out = np.array(a, dtype=float)
    out.setflags(write=False)
    return out


_ZERO3 = _frozen(np.zeros(3))


@dataclass(frozen=True, eq=False)
class SupervisorSettings:
    """What the phase machine runs with; fixed for a simulation.

    Attributes:
        sweep: the sweep plan (times from 0 = the start of the simulation).
        fine: the fine-search strategy and its motion settings (speeds, settle time, corrections).
        force_N: contact force during approach and search, N.
        hover_m: travel height above the surface, m.
        contact_speed_m_s: speed of the last 10 mm of each descent (the station's guarded speed), m/s.
        n_candidates: coarse candidates to check with the live probe before the search (1: only the
            coarse pose, as in the paper).
        tilt_prior: the experts' tilt prior every compared score is lowered by (None: off).

    Raises:
        ConfigError: a bad ``fine`` section.
        ValueError: ``n_candidates < 1``.
    """

    sweep: ProbeCommandPlan
    fine: FineSearchConfig
    force_N: float
    hover_m: float
    contact_speed_m_s: float = 0.006
    n_candidates: int = 1
    tilt_prior: TiltPrior | None = None

    def __post_init__(self) -> None:
        self.fine.validate()
        if self.n_candidates < 1:
            raise ValueError(f"n_candidates must be at least 1, got {self.n_candidates}")
        object.__setattr__(self, "force_N", float(self.force_N))
        object.__setattr__(self, "hover_m", float(self.hover_m))
        object.__setattr__(self, "contact_speed_m_s", float(self.contact_speed_m_s))
        object.__setattr__(self, "n_candidates", int(self.n_candidates))

    @property
    def move_speed_m_s(self) -> float:
        """Peak speed of the moves in contact, m/s."""
        return self.fine.move_speed_mm_s * 1e-3

    @property
    def turn_rad_s(self) -> float:
        """Peak turn rate of the moves in contact, rad/s."""
        return math.radians(self.fine.turn_speed_deg_s)


@dataclass(frozen=True, eq=False)
class SupervisorState:
    """Everything the acquisition's supervision changes while it runs (immutable; see module docstring).

    Attributes:
        phase: index into :data:`PHASES`.
        t_phase_s: when the current phase (or the current candidate's approach) began, s.
        t_move_end_s: end of the current move in contact, s.
        n_moves: moves so far (search moves plus candidate checks after the first and the return).
        best_score: the search's best score so far (-inf before the first).
        coarse_vector: (6,) the search centre's pose vector (x, y, z, rx, ry, rz), or None before the plan.
        candidates: (6,) pose vectors to check live, coarse-rank order (the first is the coarse pose).
        candidate_k: the candidate being approached or checked.
        candidate_rewards: live rewards of the checked candidates.
        candidates_done: the candidate check is over (or there was only one candidate).
        extra_moves: moves of the candidate check.
        approach: the current approach plan (times from ``t_phase_s``), or None.
        move: the current move in contact (absolute times), or None.
        goal: (4, 4) the face pose the current command aims at, or None.
        correction_W: (3,) command shift across z_I, W, m.
        n_corrections: corrections made at the current goal.
        total_corrections: corrections made in the whole run.
        scores: the scores told to the fine search, in order (its whole state, see :func:`replay_search`).
        pending_offset: (4,) the search offset being visited, or None.
        final_offset: (4,) the offset the search finished at, or None.
        prior: the CoarseResult whose smoothed field is the search prior, or None.
        history: one dict per live reading: the candidate checks (with a "candidate" key) and the
            searched poses.
    """

    phase: int = SWEEP
    t_phase_s: float = 0.0
    t_move_end_s: float = 0.0
    n_moves: int = 0
    best_score: float = -math.inf
    coarse_vector: np.ndarray | None = None
    candidates: tuple[np.ndarray, ...] = ()
    candidate_k: int = 0
    candidate_rewards: tuple[float, ...] = ()
    candidates_done: bool = False
    extra_moves: int = 0
    approach: ProbeCommandPlan | None = None
    move: ProbeCommandPlan | None = None
    goal: np.ndarray | None = None
    correction_W: np.ndarray = field(default_factory=lambda: _ZERO3)
    n_corrections: int = 0
    total_corrections: int = 0
    scores: tuple[float, ...] = ()
    pending_offset: np.ndarray | None = None
    final_offset: np.ndarray | None = None
    prior: Any = None
    history: AppendLog[dict] = field(default_factory=AppendLog)

    @property
    def finished(self) -> bool:
        """True in ``done`` and ``failed``."""
        return self.phase in (DONE, FAILED)

    def __copy__(self) -> "SupervisorState":
        return self

    def __deepcopy__(self, memo: dict) -> "SupervisorState":
        return self  # immutable: copies share it


@dataclass(frozen=True)
class TickInputs:
    """The inputs of one tick of the machine.

    The expensive or rarely needed inputs are callables, called only when the machine needs them (the
    live reward is a network evaluation).

    Attributes:
        t: the tick's time, s.
        X_WI: (4, 4) measured probe pose.
        contact_force_N: measured contact force, N.
        safety_stopped: the station's latched safety stop.
        coarse_ready: () -> 0 waiting, 1 planned, -1 planning failed.
        coarse_vector: () -> (6,) the coarse pose vector.
        coarse_candidates: () -> (6 n,) candidate pose vectors, best first (NaN rows unused).
        reward: () -> the live image's reward.
        coarse_result: () -> the CoarseResult (None when there is none).
    """

    t: float
    X_WI: np.ndarray
    contact_force_N: float
    safety_stopped: bool
    coarse_ready: Callable[[], float]
    coarse_vector: Callable[[], np.ndarray]
    coarse_candidates: Callable[[], np.ndarray]
    reward: Callable[[], float]
    coarse_result: Callable[[], Any]


class ProbeCommand(NamedTuple):
    """The probe command at one time."""

    X_WI: np.ndarray
    """(4, 4) desired probe pose."""
    force_N: float
    """Desired contact force, N (0: pose mode)."""
    segment: str
    """The command's segment: the sweep plan's segment names during the sweep, else the phase name."""


def replay_search(config: FineSearchConfig, scores: tuple[float, ...]) -> FineSearch:
    """A fresh :class:`FineSearch` for ``config`` that has been told ``scores`` in order (each after an
    ``ask``): the same search a single object told the same scores would be."""
    search = FineSearch(config)
    for score in scores:
        if search.ask() is None:
            raise ValueError(f"replay_search: the search was over after {search.n_moves} of {len(scores)} scores")
        search.tell(score)
    return search


class _ReplayCache:
    """The last search :func:`replay_search` built, told one more score when the next request extends its
    scores by one: a search of n moves then costs O(n) tells instead of O(n^2).  A cache only: a request
    it cannot serve (another context's scores) is replayed in full, with the same result."""

    def __init__(self, config: FineSearchConfig) -> None:
        self._config = config
        self._scores: tuple[float, ...] | None = None
        self._search: FineSearch | None = None

    def search(self, scores: tuple[float, ...]) -> FineSearch:
        """The search told ``scores``; valid until the next call."""
        cached, search = self._scores, self._search
        self._scores = self._search = None
        if cached is not None and len(scores) == len(cached) + 1 and scores[:-1] == cached:
            if search.ask() is not None:
                search.tell(scores[-1])
                self._scores, self._search = scores, search
                return search
        self._search = replay_search(self._config, scores)
        self._scores = scores
        return self._search


class PhaseMachine:
    """The acquisition's phase machine over :class:`SupervisorState` (see module docstring).

    Holds its :class:`SupervisorSettings` and a cache of the last replayed search; every method is a
    function of its arguments.
    """

    def __init__(self, settings: SupervisorSettings) -> None:
        self.settings = settings
        self._sweep = settings.sweep
        self._fine = settings.fine
        self._replay = _ReplayCache(settings.fine)

    @staticmethod
    def initial_state() -> SupervisorState:
        """The state at the start of the sweep."""
        return SupervisorState()

    # --- transitions ----------------------------------------------------------------------------
    def step(self, state: SupervisorState, tick: TickInputs) -> SupervisorState:
        """The state after one tick (``state`` itself when nothing changes).

        Raises:
            RuntimeError: the search starts with ``fine.coarse_prior_weight > 0`` and no coarse result.
        """
        if state.finished:
            return state
        t = tick.t
        if tick.safety_stopped:
            return dataclasses.replace(state, phase=FAILED, t_phase_s=t)
        if state.phase == SWEEP:
            return dataclasses.replace(state, phase=PLAN, t_phase_s=t) if t >= self._sweep.end_time_s else state
        if state.phase == PLAN:
            return self._wait_for_plan(state, tick)
        if state.phase == APPROACH:
            return self._approach_step(state, tick)
        return self._search_step(state, tick)

    def _wait_for_plan(self, s: SupervisorState, tick: TickInputs) -> SupervisorState:
        ready = tick.coarse_ready()
        if ready < -0.5:
            return dataclasses.replace(s, phase=FAILED, t_phase_s=tick.t)
        if not ready > 0.5:
            return s
        coarse = _frozen(mirror_to_band(tick.coarse_vector()))
        candidates = [coarse]
        if self.settings.n_candidates > 1:
            rows = np.asarray(tick.coarse_candidates()).reshape(-1, 6)
            candidates += [_frozen(mirror_to_band(r)) for r in rows[1:] if np.all(np.isfinite(r))]
        s = dataclasses.replace(s, coarse_vector=coarse, candidates=tuple(candidates),
                                candidates_done=len(candidates) == 1)
        s = self._approach_to(s, self._sweep.X_WI[-1], coarse)
        return dataclasses.replace(s, phase=APPROACH, t_phase_s=tick.t)

    def _approach_step(self, s: SupervisorState, tick: TickInputs) -> SupervisorState:
        t = tick.t
        if not s.candidates_done:
            if t >= s.t_phase_s + s.approach.end_time_s + self._fine.settle_s:
                return self._check_candidate(s, tick)
            return s
        if t < s.t_phase_s + s.approach.end_time_s:
            return s
        prior = None
        if self._fine.coarse_prior_weight > 0:
            prior = tick.coarse_result()
            if prior is None:
                raise RuntimeError(_MISSING_PRIOR)
        offset = replay_search(self._fine, ()).ask()
        s = self._target(dataclasses.replace(s, prior=prior, scores=(), pending_offset=_frozen(offset)), offset)
        s = self._start_move(s, t, self._goal_command(s))
        return dataclasses.replace(s, phase=SEARCH, t_phase_s=t)

    def _check_candidate(self, s: SupervisorState, tick: TickInputs) -> SupervisorState:
        """At candidate ``s.candidate_k`` (pressed and settled): correct the position, or log its live
        reward and go on to the next candidate, or return to the best one and end the checks."""
        t = tick.t
        corrected = self._corrected(s, tick)
        if corrected is not None:
            approach = smooth_move_plan(s.approach.X_WI[-1], self._goal_command(corrected), t - s.t_phase_s,
                                        self.settings.force_N, self.settings.move_speed_m_s,
                                        self.settings.turn_rad_s)
            return dataclasses.replace(corrected, approach=approach)
        k = s.candidate_k
        reward = float(tick.reward())
        entry = {"time_s": t, "offset": _frozen(np.zeros(4)), "reward": reward, "candidate": k,
                 "tilt_penalty": self.tilt_penalty(s.candidates[k]), "vector": s.candidates[k],
                 "X_WI": _frozen(tick.X_WI), "contact_force_N": float(tick.contact_force_N)}
        s = dataclasses.replace(s, candidate_rewards=s.candidate_rewards + (reward,), history=s.history.append(entry))
        X_here = s.approach.X_WI[-1]
        if k + 1 < len(s.candidates):
            s = dataclasses.replace(s, candidate_k=k + 1, extra_moves=s.extra_moves + 1)
            s = self._approach_to(s, X_here, s.candidates[k + 1])
        else:
            best = self.chosen_candidate(s)
            s = dataclasses.replace(s, coarse_vector=s.candidates[best], candidates_done=True)
            if best != k:
                s = dataclasses.replace(s, extra_moves=s.extra_moves + 1)
                s = self._approach_to(s, X_here, s.coarse_vector)
            else:  # already there: the search starts now
                s = dataclasses.replace(s, approach=ProbeCommandPlan(np.array([0.0]), X_here[None],
                                                                     np.array([self.settings.force_N]), ["press"]))
        return dataclasses.replace(s, n_moves=s.extra_moves, t_phase_s=t)

    def _search_step(self, s: SupervisorState, tick: TickInputs) -> SupervisorState:
        """``search`` and ``finish``: after settling, correct the position or score the pose."""
        t = tick.t
        if t < s.t_move_end_s + self._fine.settle_s:
            return s
        corrected = self._corrected(s, tick)
        if corrected is not None:
            return self._start_move(corrected, t, self._goal_command(corrected))
        if s.phase == FINISH:
            return dataclasses.replace(s, phase=DONE, t_phase_s=t)
        reward = float(tick.reward())
        prior = self.prior(s, s.pending_offset)
        penalty = self.tilt_penalty(apply_offset(s.coarse_vector, s.pending_offset))
        scores = s.scores + (reward + self._fine.coarse_prior_weight * prior - penalty,)
        search = self._replay.search(scores)
        entry = {"time_s": t, "offset": s.pending_offset, "reward": reward, "prior": prior, "tilt_penalty": penalty,
                 "X_WI": _frozen(tick.X_WI), "corrections": s.n_corrections, "correction_m": s.correction_W,
                 "contact_force_N": float(tick.contact_force_N)}
        s = dataclasses.replace(s, scores=scores, history=s.history.append(entry),
                                n_moves=search.n_moves + s.extra_moves, best_score=search.best_reward)
        offset = search.ask()
        if offset is None:
            final = _frozen(search.best_offset)
            s = self._target(dataclasses.replace(s, pending_offset=None, final_offset=final), final)
            s = self._start_move(s, t, self._goal_command(s))
            return dataclasses.replace(s, phase=FINISH, t_phase_s=t)
        s = self._target(dataclasses.replace(s, pending_offset=_frozen(offset)), offset)
        return self._start_move(s, t, self._goal_command(s))

    # --- motion helpers -------------------------------------------------------------------------
    def _approach_to(self, s: SupervisorState, X_from: np.ndarray, vector: np.ndarray) -> SupervisorState:
        """A new approach from ``X_from`` to the pose vector ``vector``, aiming there with no correction."""
        X = offset_pose(vector, np.zeros(4))
        approach = make_approach_plan(X_from, X, self.settings.force_N, self.settings.hover_m,
                                      standoff_m=face_standoff(X, STANDOFF_M),
                                      contact_speed_m_s=self.settings.contact_speed_m_s)
        return dataclasses.replace(s, goal=_frozen(X), correction_W=_ZERO3, n_corrections=0, approach=approach)

    def _target(self, s: SupervisorState, offset: np.ndarray) -> SupervisorState:
        """Aims at the search offset's pose (keeping the correction); the caller moves there."""
        return dataclasses.replace(s, goal=_frozen(offset_pose(s.coarse_vector, offset)), n_corrections=0)

    @staticmethod
    def _goal_command(s: SupervisorState) -> np.ndarray:
        """The command for the state's goal: see :func:`~sonographer.planning.motion.face_command`."""
        return face_command(s.goal, s.correction_W, STANDOFF_M)

    def _start_move(self, s: SupervisorState, t: float, X_to: np.ndarray) -> SupervisorState:
        """A smooth move in contact from the last command's end to ``X_to`` (4, 4), starting at ``t``."""
        X_from = s.move.X_WI[-1] if s.move is not None else s.approach.X_WI[-1]
        move = smooth_move_plan(X_from, X_to, t, self.settings.force_N, self.settings.move_speed_m_s,
                                self.settings.turn_rad_s)
        return dataclasses.replace(s, move=move, t_move_end_s=move.end_time_s)

    def _corrected(self, s: SupervisorState, tick: TickInputs) -> SupervisorState | None:
        """After settling at ``s.goal``: the state with the lateral error added to the correction when the
        measured face centre is more than ``correct_tol_mm`` from the goal across the force axis z_I
        (the caller moves to the corrected command and settles again), else None.  In force mode a
        tilted probe's normal force has a component across z_I that the pose stiffness resists only by
        deflecting (F sin(rx) / K: ~3 mm at 30 deg, 5 N, 1000 N/m), so the imaging plane otherwise sits
        millimetres from where the search believes it is."""
        if s.goal is None or s.n_corrections >= self._fine.max_corrections:
            return None
        e_perp = lateral_error(s.goal, np.asarray(tick.X_WI)[:3, 3])
        if float(np.linalg.norm(e_perp)) <= self._fine.correct_tol_mm * 1e-3:
            return None
        correction = s.correction_W + e_perp
        if float(np.linalg.norm(correction)) > MAX_CORRECTION_M:  # not a deflection: leave it
            return None
        return dataclasses.replace(s, correction_W=_frozen(correction), n_corrections=s.n_corrections + 1,
                                   total_corrections=s.total_corrections + 1)

    # --- scores ---------------------------------------------------------------------------------
    def prior(self, s: SupervisorState, offset: np.ndarray) -> float:
        """The coarse smoothed reward at the search pose's orientation ``offset[2:]`` and the search
        centre's position, or at the whole search pose when ``fine.coarse_prior_position`` (0 where the
        field has no valid cell, and when the prior is off).

        Orientation only by default: the moving window of the coarse planner shifts the smoothed optimum
        by millimetres (a 3 x 3 cell window is 9 mm wide), and the vessel's live image resolves position
        far better (measured: a position prior moved the vessel's plane 1-2 mm off it); the kidney's
        live reward does not (see :class:`FineSearchConfig`)."""
        if s.prior is None:
            return 0.0
        if self._fine.coarse_prior_position:
            read_at = np.asarray(offset, dtype=float)
        else:
            read_at = np.array([0.0, 0.0, offset[2], offset[3]])
        value = float(s.prior.smoothed_at(apply_offset(s.coarse_vector, read_at)[None])[0])
        return value if math.isfinite(value) else 0.0

    def tilt_penalty(self, vector: np.ndarray) -> float:
        """The tilt prior's penalty of a pose vector's R_x (0 without a prior)."""
        prior = self.settings.tilt_prior
        return 0.0 if prior is None else float(prior.penalty(float(vector[3])))

    def candidate_scores(self, s: SupervisorState) -> list[float]:
        """The checked candidates' live rewards less their tilt penalties, in coarse-rank order."""
        return [r - self.tilt_penalty(s.candidates[k]) for k, r in enumerate(s.candidate_rewards)]

    def candidate_incumbent(self, s: SupervisorState) -> int:
        """The candidate check's incumbent: the best-ranked checked candidate with a tilt the experts
        support (:func:`~sonographer.planning.fine_search.tilt_incumbent`, ``fine.candidate_tilt_sigmas``)."""
        checked = s.candidates[:len(s.candidate_rewards)]
        return tilt_incumbent([float(v[3]) for v in checked], self.settings.tilt_prior,
                              self._fine.candidate_tilt_sigmas)

    def chosen_candidate(self, s: SupervisorState) -> int:
        """The checked candidate the search starts from (0 before any check)."""
        if not s.candidate_rewards:
            return 0
        return choose_candidate(self.candidate_scores(s), self._fine.turn_margin, self.candidate_incumbent(s))

    # --- outputs --------------------------------------------------------------------------------
    def command(self, s: SupervisorState, t: float) -> ProbeCommand:
        """The probe command at time ``t`` in state ``s``."""
        if s.phase == SWEEP:
            return ProbeCommand(self._sweep.pose(t), self._sweep.force(t), self._sweep.phase(t))
        if s.phase == PLAN or (s.phase == FAILED and s.approach is None):
            return ProbeCommand(self._sweep.X_WI[-1].copy(), 0.0, "plan")
        if s.phase == APPROACH or (s.phase == FAILED and s.move is None):
            tau = t - s.t_phase_s
            return ProbeCommand(s.approach.pose(tau), s.approach.force(tau), "approach")
        if s.phase == FAILED:
            return ProbeCommand(s.move.X_WI[-1].copy(), 0.0, "failed")
        return ProbeCommand(s.move.pose(t), self.settings.force_N, PHASES[s.phase])

    def recording(self, s: SupervisorState, t: float) -> bool:
        """True on the sweep's "slide" segments (the frames the coarse planner compounds)."""
        return s.phase == SWEEP and self._sweep.phase(t) == "slide"

    @staticmethod
    def status(s: SupervisorState) -> np.ndarray:
        """(3,) [moves so far, best search score so far (0 before the first), done 0/1]."""
        return np.array([float(s.n_moves), s.best_score if math.isfinite(s.best_score) else 0.0,
                         float(s.finished)])

    def summary(self, s: SupervisorState) -> dict:
        """Phase, coarse vector, final offset, moves and the search history (copies).

        ``best_score`` is the search's objective at the chosen pose (live reward + prior weight x coarse
        prior - tilt penalty), ``best_reward`` the live reward there."""
        history = [{k: (v.copy() if isinstance(v, np.ndarray) else v) for k, v in h.items()} for h in s.history]
        searched = [h for h in history if "candidate" not in h]
        best = None
        if searched and s.final_offset is not None:  # the live reward where the search chose to finish
            best = next((h for h in searched if np.allclose(h["offset"], s.final_offset)), None)
        return {"phase": PHASES[s.phase], "fine_moves": int(s.n_moves),
                "best_score": float(s.best_score) if math.isfinite(s.best_score) else None,
                "best_reward": None if best is None else float(best["reward"]),
                "coarse_vector": None if s.coarse_vector is None else s.coarse_vector.copy(),
                "final_offset": None if s.final_offset is None else s.final_offset.copy(),
                "final_pose_desired": None if s.move is None else s.move.X_WI[-1].copy(),
                "candidates": [{"vector": v.copy(), "live_reward": (s.candidate_rewards[k]
                                                                     if k < len(s.candidate_rewards) else None)}
                               for k, v in enumerate(s.candidates)],
                "corrections": s.total_corrections,
                "chosen_candidate": self.chosen_candidate(s),
                "history": history}
