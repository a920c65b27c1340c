"""The acquisition supervisor: sweep, wait for the coarse pose, approach it, fine search, finish.

It drives the station's ``X_WI_desired`` / ``contact_force_desired`` through the whole loop:

1. ``sweep``: plays the multi-line sweep plan (:func:`make_sweep_plan`) under force control;
   ``record`` is 1 on the sweep lines.
2. ``plan``: raises ``plan_request`` and waits for the coarse planner's ``coarse_ready``.
3. ``approach``: lifts the probe, moves above the coarse pose, descends and presses with the
   contact force (pose mode in the air, force mode from a few millimetres above the surface).  With
   ``n_candidates > 1`` it then checks the coarse planner's other candidates the same way (lift,
   travel, descend, press, settle, read the live reward), and returns to the one with the best live
   reward, which becomes the centre of the search.  Each check after the first and the return count
   as moves (``fine_moves``).
4. ``search``: asks the fine-search strategy for the next offset, moves there in contact, waits
   ``settle_s``; while the measured face centre is more than ``correct_tol_mm`` from the target
   across z_I (a tilted probe is pushed sideways by its own normal force), shifts the command by the
   error and settles again (at most ``max_corrections`` times, the shift kept for the next pose);
   then reads the live image's ``reward`` and tells the strategy; repeats until it is done.
5. ``finish``: moves to the best pose found and settles; then ``done``.  A latched safety stop of the
   station ends the run in ``failed``.

State: the phase and move timing in discrete state; the strategy object, the approach and move plans
and the search history in a per-context box in abstract state that only the discrete update writes,
always together with a bump of the discrete ``version`` (so cached outputs are recomputed).
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import LeafSystem

from sonographer.geometry import PROBE_THICKNESS_M, PROBE_WIDTH_M
from sonographer.planning.config import FineSearchConfig
from sonographer.planning.fine_search import FineSearch, apply_offset, choose_candidate, offset_pose, tilt_incumbent
from sonographer.planning.tilt_prior import TiltPrior
from sonographer.planning.scan_path import ScanPath
from sonographer.systems.probe_command import ProbeCommandPlan

PHASES = ("sweep", "plan", "approach", "search", "finish", "done", "failed")
"""Phase names; the ``phase`` output carries the index into this tuple."""

SWEEP, PLAN, APPROACH, SEARCH, FINISH, DONE, FAILED = range(len(PHASES))
# Discrete state layout.
_PHASE, _T_PHASE, _T_MOVE_END, _VERSION, _N_MOVES, _BEST = range(6)
_STATE_SIZE = 6
_STANDOFF_M = 0.003
_MAX_CORRECTION_M = 0.010


def _move_time(X_a: np.ndarray, X_b: np.ndarray, speed_m_s: float, turn_rad_s: float,
               minimum_s: float = 0.05) -> float:
    """Duration of a straight move between two poses at the given linear and angular speeds, s."""
    dp = float(np.linalg.norm(X_b[:3, 3] - X_a[:3, 3]))
    R = X_a[:3, :3].T @ X_b[:3, :3]
    angle = math.acos(max(-1.0, min(1.0, (np.trace(R) - 1.0) / 2.0)))
    return max(minimum_s, dp / speed_m_s, angle / turn_rad_s)


COMFORT_RZ_DEG = 45.0
"""R_z (deg) at which the default probe mount (135 deg on the flange) puts joint 7 near 0: the IK of a
downward probe over the default phantom gives q7 = 37 - 0.83 rz (deg) for rz in [-100, 160] deg."""


def mirror_to_band(vector: np.ndarray, center_rz: float = math.radians(COMFORT_RZ_DEG)) -> np.ndarray:
    """The pose vector of the same imaging plane with ``rz`` within +-90 deg of ``center_rz``.

    ``(x, y, z, rx, ry, rz)`` and ``(x, y, z, -rx, -ry, rz + pi)`` are the probe turned by 180 deg about
    its beam axis: the same plane, the image mirrored.  Picking the one nearer the arm's comfortable
    orientation keeps joint 7 away from its limits and avoids half-turns between phases.
    """
    v = np.array(vector, dtype=float)
    d = (v[5] - center_rz + math.pi) % (2 * math.pi) - math.pi
    if abs(d) > math.pi / 2:
        v[5] = v[5] + math.pi if d < 0 else v[5] - math.pi
        v[3], v[4] = -v[3], -v[4]
    v[5] = (v[5] + math.pi) % (2 * math.pi) - math.pi
    return v


def face_standoff(X_WI: np.ndarray, clearance_m: float) -> float:
    """Distance to back off along -z_I from ``X_WI`` (face centre on the surface) so that the lowest corner
    of the probe face (``PROBE_WIDTH_M`` x ``PROBE_THICKNESS_M``) is ``clearance_m`` above the surface's
    height at the centre: a tilted probe otherwise meets the tissue with an edge first, inside the
    pose-mode part of the descent."""
    R = np.asarray(X_WI, float)[:3, :3]
    corners = np.array([[sx * PROBE_WIDTH_M / 2, sy * PROBE_THICKNESS_M / 2, 0.0]
                        for sx in (-1, 1) for sy in (-1, 1)])
    lowest = float(np.min((corners @ R.T)[:, 2]))
    rise_per_m = max(1e-3, -float(R[2, 2]))  # height gained per metre along -z_I
    return (clearance_m - lowest) / rise_per_m


def _along_axis(X: np.ndarray, distance_m: float) -> np.ndarray:
    """``X`` moved by ``distance_m`` along its own z_I (positive: into the tissue)."""
    out = X.copy()
    out[:3, 3] = X[:3, 3] + distance_m * X[:3, 2]
    return out


def smooth_move_plan(X_from: np.ndarray, X_to: np.ndarray, t0: float, force_N: float, speed_m_s: float,
                     turn_rad_s: float, knots: int = 8) -> ProbeCommandPlan:
    """A move in contact from ``X_from`` to ``X_to`` starting at ``t0`` with a smooth-step speed profile
    (``s = 3 tau^2 - 2 tau^3``, sampled at ``knots`` segments): the desired velocity, which the controller
    feeds forward, rises from and returns to zero instead of jumping.  Peak speeds are ``speed_m_s`` and
    ``turn_rad_s`` (the mean is two thirds of them)."""
    duration = 1.5 * _move_time(X_from, X_to, speed_m_s, turn_rad_s)
    straight = ProbeCommandPlan(np.array([0.0, 1.0]), np.array([X_from, X_to]), np.array([force_N, force_N]),
                                ["press", "press"])
    tau = np.linspace(0.0, 1.0, knots + 1)
    progress = 3 * tau ** 2 - 2 * tau ** 3
    poses = np.array([straight.pose(float(p)) for p in progress])
    return ProbeCommandPlan(t0 + duration * tau, poses, np.full(len(tau), force_N), ["press"] * len(tau))


def make_sweep_plan(path_W: ScanPath, X_WI_start: np.ndarray, force_N: float, speed_m_s: float,
                    hover_m: float, travel_speed_m_s: float = 0.04, turn_rad_s: float = math.radians(15),
                    standoff_m: float = 0.003, press_s: float = 1.0, contact_speed_m_s: float = 0.006,
                    slow_zone_m: float = 0.010) -> ProbeCommandPlan:
    """The sweep as a probe command plan: travel above the first line, press, sweep every line, retract.

    Args:
        path_W: the scan path with its points on the phantom surface in W.
        X_WI_start: (4, 4) the probe's pose when the plan starts.
        force_N: contact force while on the tissue, N.
        speed_m_s: speed along the lines (and across between lines), m/s.
        hover_m: height above the surface after the sweep, m; moves in the air (which turn the probe)
            run half a probe width higher.
        travel_speed_m_s, turn_rad_s: speeds of the moves in the air.
        standoff_m: pose mode ends this far above the surface; force mode makes the contact.
        press_s: time to make contact and settle before the first line, s.
        contact_speed_m_s, slow_zone_m: the last ``slow_zone_m`` of the descent to the standoff point
            runs at ``contact_speed_m_s`` (the station's guarded approach speed), so the force loop
            does not have to brake the arm from travel speed (docs/station.md).

    Phases: "approach" in the air, "press", "slide" along the lines (frames are recorded there),
    "retract" back to the hover height, "done".  The probe sweeps with its long axis along the path's
    step direction, turned round where that is nearer the arm's comfortable orientation
    (:func:`mirror_to_band`).
    """
    surface = path_W.waypoint_poses(rz=mirror_to_band(np.array([0, 0, 0, 0, 0, path_W.rz]))[5])
    times, poses, forces, phases = [0.0], [np.asarray(X_WI_start, float)], [0.0], ["approach"]

    def knot(dt: float, X: np.ndarray, force: float, phase: str) -> None:
        times.append(times[-1] + dt)
        poses.append(X)
        forces.append(force)
        phases.append(phase)

    travel_m = hover_m + PROBE_WIDTH_M / 2
    above = _along_axis(surface[0], -travel_m)
    knot(_move_time(poses[-1], above, travel_speed_m_s, turn_rad_s), above, 0.0, "approach")
    for dt, X in _descent(surface[0], travel_m, standoff_m, travel_speed_m_s, contact_speed_m_s, slow_zone_m):
        knot(dt, X, 0.0, "approach")
    phases[-1], forces[-1] = "press", force_N
    standoff = poses[-1]
    knot(press_s, standoff, force_N, "slide")
    for X in surface[1:]:
        target = _along_axis(X, -standoff_m)
        knot(_move_time(poses[-1], target, speed_m_s, turn_rad_s), target, force_N, "slide")
    phases[-1] = "retract"
    forces[-1] = 0.0
    knot(hover_m / travel_speed_m_s, _along_axis(surface[-1], -hover_m), 0.0, "done")
    return ProbeCommandPlan(np.array(times), np.array(poses), np.array(forces), phases)


def _descent(X_surface: np.ndarray, hover_m: float, standoff_m: float, travel_speed_m_s: float,
             contact_speed_m_s: float, slow_zone_m: float) -> list[tuple[float, np.ndarray]]:
    """(duration, pose) knots from ``hover_m`` above ``X_surface`` down to ``standoff_m`` above it: fast
    to ``standoff_m + slow_zone_m``, then at the contact speed."""
    out = []
    slow_start = min(hover_m, standoff_m + slow_zone_m)
    if hover_m > slow_start:
        out.append(((hover_m - slow_start) / travel_speed_m_s, _along_axis(X_surface, -slow_start)))
    out.append(((slow_start - standoff_m) / contact_speed_m_s, _along_axis(X_surface, -standoff_m)))
    return out


def make_approach_plan(X_from: np.ndarray, X_target: np.ndarray, force_N: float, hover_m: float,
                       travel_speed_m_s: float = 0.04, turn_rad_s: float = math.radians(15),
                       standoff_m: float = 0.003, press_s: float = 1.5, contact_speed_m_s: float = 0.006,
                       slow_zone_m: float = 0.010) -> ProbeCommandPlan:
    """Lift to ``hover_m`` + half the probe width above the surface, travel above ``X_target`` (turning on
    the way: the extra half width keeps the probe's ends off the tissue whatever the turn), descend (the
    last ``slow_zone_m`` at ``contact_speed_m_s``), press with ``force_N`` for ``press_s``.

    Times start at 0; the last knot is the end of the press.
    """
    X_from = np.asarray(X_from, float)
    travel_m = hover_m + PROBE_WIDTH_M / 2
    lifted = X_from.copy()
    lifted[2, 3] = max(X_from[2, 3], X_target[2, 3] + travel_m)
    above = _along_axis(X_target, -travel_m)
    times, poses = [0.0], [X_from]
    for X in (lifted, above):
        times.append(times[-1] + _move_time(poses[-1], X, travel_speed_m_s, turn_rad_s))
        poses.append(X)
    for dt, X in _descent(X_target, travel_m, standoff_m, travel_speed_m_s, contact_speed_m_s, slow_zone_m):
        times.append(times[-1] + dt)
        poses.append(X)
    times.append(times[-1] + press_s)
    poses.append(poses[-1])
    forces = [0.0] * (len(poses) - 2) + [force_N, force_N]
    phases = ["approach"] * (len(poses) - 2) + ["press", "press"]
    return ProbeCommandPlan(np.array(times), np.array(poses), np.array(forces), phases)


class _Box:
    """Per-context mutable part of the supervisor's state (see module docstring)."""

    def __init__(self) -> None:
        self.search: FineSearch | None = None
        self.coarse_vector: np.ndarray | None = None
        self.approach: ProbeCommandPlan | None = None
        self.move: ProbeCommandPlan | None = None
        self.pending_offset: np.ndarray | None = None
        self.history: list[dict] = []
        self.final_offset: np.ndarray | None = None
        self.candidates: list[np.ndarray] = []
        self.candidate_k = 0
        self.candidate_rewards: list[float] = []
        self.candidates_done = False
        self.extra_moves = 0
        self.goal: np.ndarray | None = None          # face pose the current move aims at (4, 4), W
        self.correction = np.zeros(3)                # command shift across z_I, W, metres
        self.n_corrections = 0                       # corrections made at the current goal
        self.total_corrections = 0
        self.prior = None                            # CoarseResult whose smoothed field is the search prior

    def __deepcopy__(self, memo) -> "_Box":
        if self.search is not None:
            raise RuntimeError("FineSearchSupervisor: a context cannot be cloned during the fine search")
        out = _Box()
        out.coarse_vector, out.approach, out.move = self.coarse_vector, self.approach, self.move
        out.history = list(self.history)
        out.candidates, out.candidate_k = list(self.candidates), self.candidate_k
        out.candidate_rewards, out.candidates_done = list(self.candidate_rewards), self.candidates_done
        out.extra_moves = self.extra_moves
        out.goal, out.correction = self.goal, self.correction.copy()
        out.prior = self.prior
        out.n_corrections, out.total_corrections = self.n_corrections, self.total_corrections
        return out


class FineSearchSupervisor(LeafSystem):
    """Supervises the acquisition: sweep, coarse plan, approach, fine search, finish.

    .. code-block:: yaml

        name: FineSearchSupervisor
        input_ports:
        - X_WI              # abstract RigidTransform: measured probe pose
        - contact_force     # (1,) N
        - reward            # (1,) reward of the current live B-mode image
        - coarse_ready      # (1,) from CoarsePlannerSystem
        - coarse_vector     # (6,) coarse pose vector (x, y, z, rx, ry, rz)
        - coarse_candidates # (6 n_candidates,) candidate pose vectors, best first (NaN rows unused)
        - coarse_result     # abstract CoarseResult from CoarsePlannerSystem (read only when
                            #   fine.coarse_prior_weight > 0; may stay unconnected otherwise)
        - safety_stopped    # (1,) from the station
        output_ports:
        - X_WI_desired            # abstract RigidTransform
        - contact_force_desired   # (1,) N
        - record                  # (1,) 1 while sweeping a line
        - plan_request            # (1,) 1 once the sweep is over
        - phase                   # (1,) index into PHASES
        - search_status           # (3,) [moves so far, best search score so far, done 0/1]

    The search maximises the live reward, plus ``fine.coarse_prior_weight`` times the coarse planner's
    smoothed reward field interpolated at the search pose's R_z and R_x and the search centre's x, y
    (at the search pose's own x, y too with ``fine.coarse_prior_position``; 0 where the field has no
    valid cell) when that weight is positive; the candidate check compares
    live rewards only, in coarse-rank order: another candidate is chosen only if its live reward beats the
    incumbent's by more than ``fine.turn_margin`` (:func:`choose_candidate`); the incumbent is the
    best-ranked candidate whose tilt is within ``fine.candidate_tilt_sigmas`` scales of the experts'
    (:func:`tilt_incumbent`; the coarse best when there is no tilt prior).  With a ``tilt_prior`` every
    score compared (the search's and the candidates') is first lowered by the prior's penalty of the
    pose's tilt R_x (:class:`sonographer.planning.tilt_prior.TiltPrior`).

    Args:
        sweep_plan: from :func:`make_sweep_plan` (times from 0 = the start of the simulation).
        fine: the fine-search strategy and its motion settings.
        force_N: contact force during approach and search, N.
        hover_m: travel height above the surface, m.
        period_s: supervisor period, s.
        contact_speed_m_s: speed of the last 10 mm of each descent (the station's guarded speed).
        n_candidates: coarse candidates to check with the live probe before the search (1: only the
            coarse pose, as in the paper).
        tilt_prior: the experts' tilt prior (None: off).
    """

    def __init__(self, sweep_plan: ProbeCommandPlan, fine: FineSearchConfig, force_N: float, hover_m: float,
                 period_s: float = 0.01, contact_speed_m_s: float = 0.006, n_candidates: int = 1,
                 tilt_prior: TiltPrior | None = None):
        super().__init__()
        self._tilt_prior = tilt_prior
        fine.validate()
        if n_candidates < 1:
            raise ValueError(f"n_candidates must be at least 1, got {n_candidates}")
        self._n_candidates = int(n_candidates)
        self._sweep, self._fine, self._force, self._hover = sweep_plan, fine, float(force_N), float(hover_m)
        self._contact_speed = float(contact_speed_m_s)
        self._speed = fine.move_speed_mm_s * 1e-3
        self._turn = math.radians(fine.turn_speed_deg_s)
        self.DeclareAbstractInputPort("X_WI", AbstractValue.Make(RigidTransform()))
        self.DeclareVectorInputPort("contact_force", 1)
        self.DeclareVectorInputPort("reward", 1)
        self.DeclareVectorInputPort("coarse_ready", 1)
        self.DeclareVectorInputPort("coarse_vector", 6)
        self.DeclareVectorInputPort("coarse_candidates", 6 * self._n_candidates)
        self.DeclareAbstractInputPort("coarse_result", AbstractValue.Make(None))
        self.DeclareVectorInputPort("safety_stopped", 1)
        initial = np.zeros(_STATE_SIZE)
        initial[_BEST] = -np.inf
        self._state = self.DeclareDiscreteState(initial)
        self._box = self.DeclareAbstractState(AbstractValue.Make(_Box()))
        self.DeclarePeriodicDiscreteUpdateEvent(period_s, 0.0, self._update)
        deps = {self.time_ticket(), self.discrete_state_ticket(self._state)}
        self.DeclareAbstractOutputPort("X_WI_desired", lambda: AbstractValue.Make(RigidTransform()),
                                       self._calc_pose, prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort("contact_force_desired", 1, self._calc_force, prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort("record", 1, self._calc_record, prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort("plan_request", 1,
                                     lambda c, o: o.SetAtIndex(0, float(self._s(c)[_PHASE] >= PLAN)),
                                     prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort("phase", 1, lambda c, o: o.SetAtIndex(0, self._s(c)[_PHASE]),
                                     prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort("search_status", 3, self._calc_status, prerequisites_of_calc=deps)

    # --- helpers -------------------------------------------------------------------------------------
    def _s(self, context) -> np.ndarray:
        return context.get_discrete_state(self._state).get_value()

    def _b(self, context) -> _Box:
        return context.get_abstract_state(self._box).get_value()

    def _prior(self, box: _Box, offset: np.ndarray) -> float:
        """The coarse smoothed reward at the search pose's orientation ``offset[2:]`` and the search
        centre's position, or at the whole search pose when ``fine.coarse_prior_position`` (0 where the
        field has no valid cell, and when the prior is off).

        Orientation only by default: the moving window of the coarse planner shifts the smoothed optimum
        by millimetres (a 3 x 3 cell window is 9 mm wide), and the vessel's live image resolves position
        far better (measured: a position prior moved the vessel's plane 1-2 mm off it); the kidney's
        live reward does not (see :class:`FineSearchConfig`)."""
        if box.prior is None:
            return 0.0
        if self._fine.coarse_prior_position:
            read_at = np.asarray(offset, dtype=float)
        else:
            read_at = np.array([0.0, 0.0, offset[2], offset[3]])
        value = float(box.prior.smoothed_at(apply_offset(box.coarse_vector, read_at)[None])[0])
        return value if math.isfinite(value) else 0.0

    def _tilt_penalty(self, vector: np.ndarray) -> float:
        """The tilt prior's penalty of a pose vector's R_x (0 without a prior)."""
        return 0.0 if self._tilt_prior is None else float(self._tilt_prior.penalty(float(vector[3])))

    def _candidate_incumbent(self, box: _Box) -> int:
        """The candidate check's incumbent: the best-ranked candidate with a tilt the experts support
        (:func:`tilt_incumbent`, ``fine.candidate_tilt_sigmas``)."""
        checked = box.candidates[:len(box.candidate_rewards)]
        return tilt_incumbent([float(v[3]) for v in checked], self._tilt_prior, self._fine.candidate_tilt_sigmas)

    def _candidate_scores(self, box: _Box) -> list[float]:
        """The checked candidates' live rewards less their tilt penalties, in coarse-rank order."""
        return [r - self._tilt_penalty(box.candidates[k]) for k, r in enumerate(box.candidate_rewards)]

    def _target(self, box: _Box, offset: np.ndarray) -> np.ndarray:
        """Sets the goal to the search offset's pose and returns its command (see :meth:`_goal_command`)."""
        box.goal = offset_pose(box.coarse_vector, offset)
        box.n_corrections = 0
        return self._goal_command(box)

    @staticmethod
    def _goal_command(box: _Box) -> np.ndarray:
        # Commanded with the face's lowest corner 3 mm above the surface like the approach's last knot: in
        # force mode the position along z_I is free, and a jump there would enter the velocity feedforward.
        # Shifted by the correction across z_I (see _needs_correction).
        X = _along_axis(box.goal, -face_standoff(box.goal, _STANDOFF_M))
        X[:3, 3] += box.correction
        return X

    def _needs_correction(self, context, box: _Box) -> bool:
        """After settling at ``box.goal``: when the measured face centre is more than ``correct_tol_mm``
        from the goal across the force axis z_I, adds that error to the command's correction and returns
        True (the caller moves to the corrected command and settles again).  In force mode a tilted
        probe's normal force has a component across z_I that the pose stiffness resists only by
        deflecting (F sin(rx) / K: ~3 mm at 30 deg, 5 N, 1000 N/m), so the imaging plane otherwise sits
        millimetres from where the search believes it is."""
        if box.goal is None or box.n_corrections >= self._fine.max_corrections:
            return False
        p_meas = self.GetInputPort("X_WI").Eval(context).translation()
        e = box.goal[:3, 3] - p_meas
        z = box.goal[:3, 2]
        e_perp = e - float(e @ z) * z
        if float(np.linalg.norm(e_perp)) <= self._fine.correct_tol_mm * 1e-3:
            return False
        correction = box.correction + e_perp
        if float(np.linalg.norm(correction)) > _MAX_CORRECTION_M:  # not a deflection: leave it
            return False
        box.correction = correction
        box.n_corrections += 1
        box.total_corrections += 1
        return True

    def _start_move(self, box: _Box, s: np.ndarray, t: float, X_to: np.ndarray) -> None:
        X_from = box.move.X_WI[-1] if box.move is not None else box.approach.X_WI[-1]
        box.move = smooth_move_plan(X_from, X_to, t, self._force, self._speed, self._turn)
        s[_T_MOVE_END] = box.move.end_time_s

    def _approach(self, box: _Box, X_from: np.ndarray, vector: np.ndarray) -> None:
        X = offset_pose(vector, np.zeros(4))
        box.goal, box.correction, box.n_corrections = X, np.zeros(3), 0
        box.approach = make_approach_plan(X_from, X, self._force, self._hover,
                                          standoff_m=face_standoff(X, _STANDOFF_M),
                                          contact_speed_m_s=self._contact_speed)

    def _check_candidate(self, context, box: _Box, s: np.ndarray, t: float) -> None:
        """At candidate ``box.candidate_k`` (pressed and settled): correct the position (see
        :meth:`_needs_correction`), or log its live reward and go on to the next candidate, or return to
        the best one and end the checks."""
        if self._needs_correction(context, box):
            tau = t - s[_T_PHASE]
            box.approach = smooth_move_plan(box.approach.X_WI[-1], self._goal_command(box), tau, self._force,
                                            self._speed, self._turn)
            return
        reward = float(self.GetInputPort("reward").Eval(context)[0])
        penalty = self._tilt_penalty(box.candidates[box.candidate_k])
        box.candidate_rewards.append(reward)
        box.history.append({"time_s": t, "offset": np.zeros(4), "reward": reward, "candidate": box.candidate_k,
                            "tilt_penalty": penalty,
                            "vector": box.candidates[box.candidate_k].copy(),
                            "X_WI": self.GetInputPort("X_WI").Eval(context).GetAsMatrix4(),
                            "contact_force_N": float(self.GetInputPort("contact_force").Eval(context)[0])})
        X_here = box.approach.X_WI[-1]
        if box.candidate_k + 1 < len(box.candidates):
            box.candidate_k += 1
            box.extra_moves += 1
            self._approach(box, X_here, box.candidates[box.candidate_k])
        else:
            best = choose_candidate(self._candidate_scores(box), self._fine.turn_margin,
                                    self._candidate_incumbent(box))
            box.coarse_vector = box.candidates[best]
            box.candidates_done = True
            if best != box.candidate_k:
                box.extra_moves += 1
                self._approach(box, X_here, box.coarse_vector)
            else:  # already there: start the search now
                box.approach = ProbeCommandPlan(np.array([0.0]), X_here[None], np.array([self._force]), ["press"])
        s[_N_MOVES] = box.extra_moves
        s[_T_PHASE] = t

    # --- the state machine ---------------------------------------------------------------------------
    def _update(self, context, discrete_state) -> None:
        s = self._s(context).copy()
        t = context.get_time()
        phase = int(s[_PHASE])
        box = self._b(context)
        changed = False
        if phase in (DONE, FAILED):
            return
        if self.GetInputPort("safety_stopped").Eval(context)[0] > 0.5:
            s[_PHASE], s[_T_PHASE], changed = FAILED, t, True
        elif phase == SWEEP:
            if t >= self._sweep.end_time_s:
                s[_PHASE], s[_T_PHASE], changed = PLAN, t, True
        elif phase == PLAN:
            ready = self.GetInputPort("coarse_ready").Eval(context)[0]
            if ready < -0.5:
                s[_PHASE], s[_T_PHASE], changed = FAILED, t, True
            elif ready > 0.5:
                box.coarse_vector = mirror_to_band(self.GetInputPort("coarse_vector").Eval(context))
                box.candidates = [box.coarse_vector]
                if self._n_candidates > 1:
                    rows = self.GetInputPort("coarse_candidates").Eval(context).reshape(-1, 6)
                    box.candidates += [mirror_to_band(r) for r in rows[1:] if np.all(np.isfinite(r))]
                box.candidates_done = len(box.candidates) == 1
                self._approach(box, self._sweep.X_WI[-1], box.coarse_vector)
                s[_PHASE], s[_T_PHASE], changed = APPROACH, t, True
        elif phase == APPROACH:
            if not box.candidates_done:
                if t >= s[_T_PHASE] + box.approach.end_time_s + self._fine.settle_s:
                    self._check_candidate(context, box, s, t)
                    changed = True
            elif t >= s[_T_PHASE] + box.approach.end_time_s:
                if self._fine.coarse_prior_weight > 0:
                    port = self.GetInputPort("coarse_result")
                    box.prior = port.Eval(context) if port.HasValue(context) else None
                    if box.prior is None:
                        raise RuntimeError("FineSearchSupervisor: fine_search.coarse_prior_weight > 0 needs the "
                                           "coarse planner's coarse_result on the coarse_result input")
                box.search = FineSearch(self._fine)
                box.pending_offset = box.search.ask()
                self._start_move(box, s, t, self._target(box, box.pending_offset))
                s[_PHASE], s[_T_PHASE], changed = SEARCH, t, True
        elif phase == SEARCH:
            if t >= s[_T_MOVE_END] + self._fine.settle_s and self._needs_correction(context, box):
                self._start_move(box, s, t, self._goal_command(box))
                changed = True
            elif t >= s[_T_MOVE_END] + self._fine.settle_s:
                reward = float(self.GetInputPort("reward").Eval(context)[0])
                X_meas = self.GetInputPort("X_WI").Eval(context).GetAsMatrix4()
                prior = self._prior(box, box.pending_offset)
                penalty = self._tilt_penalty(apply_offset(box.coarse_vector, box.pending_offset))
                box.search.tell(reward + self._fine.coarse_prior_weight * prior - penalty)
                box.history.append({"time_s": t, "offset": box.pending_offset.copy(), "reward": reward,
                                    "prior": prior, "tilt_penalty": penalty,
                                    "X_WI": X_meas, "corrections": box.n_corrections,
                                    "correction_m": box.correction.copy(),
                                    "contact_force_N": float(self.GetInputPort("contact_force").Eval(context)[0])})
                s[_N_MOVES] = box.search.n_moves + box.extra_moves
                s[_BEST] = box.search.best_reward
                box.pending_offset = box.search.ask()
                if box.pending_offset is None:
                    box.final_offset = box.search.best_offset.copy()
                    self._start_move(box, s, t, self._target(box, box.final_offset))
                    s[_PHASE], s[_T_PHASE] = FINISH, t
                else:
                    self._start_move(box, s, t, self._target(box, box.pending_offset))
                changed = True
        elif phase == FINISH:
            if t >= s[_T_MOVE_END] + self._fine.settle_s and self._needs_correction(context, box):
                self._start_move(box, s, t, self._goal_command(box))
                changed = True
            elif t >= s[_T_MOVE_END] + self._fine.settle_s:
                s[_PHASE], s[_T_PHASE], changed = DONE, t, True
        if changed:
            s[_VERSION] += 1
            discrete_state.set_value(self._state, s)

    # --- outputs -------------------------------------------------------------------------------------
    def _command(self, context) -> tuple[np.ndarray, float, str]:
        s = self._s(context)
        t = context.get_time()
        phase = int(s[_PHASE])
        box = self._b(context)
        if phase == SWEEP:
            return self._sweep.pose(t), self._sweep.force(t), self._sweep.phase(t)
        if phase == PLAN or (phase == FAILED and box.approach is None):
            return self._sweep.X_WI[-1], 0.0, "plan"
        if phase == APPROACH or (phase == FAILED and box.move is None):
            tau = t - s[_T_PHASE]
            return box.approach.pose(tau), box.approach.force(tau), "approach"
        if phase == FAILED:
            return box.move.X_WI[-1], 0.0, "failed"
        return box.move.pose(t), self._force, PHASES[phase]

    def _calc_pose(self, context, output) -> None:
        output.set_value(RigidTransform(self._command(context)[0]))

    def _calc_force(self, context, output) -> None:
        output.SetAtIndex(0, self._command(context)[1])

    def _calc_record(self, context, output) -> None:
        output.SetAtIndex(0, 1.0 if self._command(context)[2] == "slide" else 0.0)

    def _calc_status(self, context, output) -> None:
        s = self._s(context)
        output.SetFromVector([s[_N_MOVES], s[_BEST] if np.isfinite(s[_BEST]) else 0.0,
                              float(s[_PHASE] in (DONE, FAILED))])

    # --- results -------------------------------------------------------------------------------------
    @property
    def fine(self) -> FineSearchConfig:
        """The fine-search config this supervisor runs with (for a diagram built by
        ``MakeAcquisitionDiagram``: the scenario's, resolved for the phantom's kind)."""
        return self._fine

    @property
    def tilt_prior(self) -> TiltPrior | None:
        """The experts' tilt prior this supervisor lowers its compared scores by (None: off)."""
        return self._tilt_prior

    def summary(self, root_context) -> dict:
        """Phase, coarse vector, final offset, moves and the search history from a root context.

        ``best_score`` is the search's objective at the chosen pose (live reward + prior weight x coarse
        prior - tilt penalty), ``best_reward`` the live reward there."""
        context = self.GetMyContextFromRoot(root_context)
        s, box = self._s(context), self._b(context)
        searched = [h for h in box.history if "candidate" not in h]
        best = None
        if searched and box.final_offset is not None:  # the live reward where the search chose to finish
            best = next((h for h in searched if np.allclose(h["offset"], box.final_offset)), None)
        return {"phase": PHASES[int(s[_PHASE])], "fine_moves": int(s[_N_MOVES]),
                "best_score": float(s[_BEST]) if np.isfinite(s[_BEST]) else None,
                "best_reward": None if best is None else float(best["reward"]),
                "coarse_vector": None if box.coarse_vector is None else box.coarse_vector.copy(),
                "final_offset": None if box.final_offset is None else box.final_offset.copy(),
                "final_pose_desired": None if box.move is None else box.move.X_WI[-1].copy(),
                "candidates": [{"vector": v.copy(), "live_reward": (box.candidate_rewards[k]
                                                                     if k < len(box.candidate_rewards) else None)}
                               for k, v in enumerate(box.candidates)],
                "corrections": box.total_corrections,
                "chosen_candidate": (choose_candidate(self._candidate_scores(box), self._fine.turn_margin,
                                                      self._candidate_incumbent(box))
                                     if box.candidate_rewards else 0),
                "history": list(box.history)}
