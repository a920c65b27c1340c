"""The acquisition supervisor as a Drake system: sweep, wait for the coarse pose, approach it, fine search,
finish.

A thin wrapper around the pure phase machine :class:`sonographer.planning.phases.PhaseMachine` (the
phases, their transitions and the probe commands; the motion plans are in
:mod:`sonographer.planning.motion`).  It drives the station's ``X_WI_desired`` /
``contact_force_desired`` through the whole loop.

State: the machine's immutable :class:`~sonographer.planning.phases.SupervisorState` in abstract state,
replaced by a new value at every change, and the tick's sample of the measured pose, contact force and
safety stop in discrete state.  Each period a discrete update takes the sample and an unrestricted
update just after it runs the machine (see :mod:`sonographer.systems.event_timing`), so a Context can be
cloned at any time.
"""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import EventStatus, LeafSystem

from sonographer.planning.config import FineSearchConfig
from sonographer.planning.phases import (PLAN, PhaseMachine,
                                        SupervisorSettings, SupervisorState, TickInputs)
from sonographer.planning.tilt_prior import TiltPrior
from sonographer.planning.trajectories import ProbeCommandPlan
from sonographer.systems.event_timing import COMMIT_DELAY_S

# The sample group: [t, X_WI (16, row-major), contact force, safety stopped].
_T, _X, _FORCE, _STOP = 0, slice(1, 17), 17, 18
_SAMPLE_SIZE = 19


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
    valid cell) when that weight is positive; the candidate check compares live rewards only, in
    coarse-rank order: another candidate is chosen only if its live reward beats the incumbent's by
    more than ``fine.turn_margin``; the incumbent is the best-ranked candidate whose tilt is within
    ``fine.candidate_tilt_sigmas`` scales of the experts' (the coarse best when there is no tilt
    prior).  With a ``tilt_prior`` every score compared (the search's and the candidates') is first
    lowered by the prior's penalty of the pose's tilt R_x
    (:class:`sonographer.planning.tilt_prior.TiltPrior`).  See :mod:`sonographer.planning.phases`.

    Args:
        sweep_plan: from :func:`~sonographer.planning.motion.make_sweep_plan` (times from 0 = the start
            of the simulation).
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
        self._machine = PhaseMachine(SupervisorSettings(sweep_plan, fine, force_N, hover_m, contact_speed_m_s,
                                                        n_candidates, tilt_prior))
        n = self._machine.settings.n_candidates
        self.DeclareAbstractInputPort("X_WI", AbstractValue.Make(RigidTransform()))
        self.DeclareVectorInputPort("contact_force", 1)
        self.DeclareVectorInputPort("reward", 1)
        self.DeclareVectorInputPort("coarse_ready", 1)
        self.DeclareVectorInputPort("coarse_vector", 6)
        self.DeclareVectorInputPort("coarse_candidates", 6 * n)
        self.DeclareAbstractInputPort("coarse_result", AbstractValue.Make(None))
        self.DeclareVectorInputPort("safety_stopped", 1)
        self._sample = self.DeclareDiscreteState(np.full(_SAMPLE_SIZE, np.nan))
        self._state = self.DeclareAbstractState(AbstractValue.Make(self._machine.initial_state()))
        self.DeclarePeriodicDiscreteUpdateEvent(period_s, 0.0, self._take_sample)
        self.DeclarePeriodicUnrestrictedUpdateEvent(period_s, COMMIT_DELAY_S, self._commit)
        deps = {self.time_ticket(), self.abstract_state_ticket(self._state)}
        self.DeclareAbstractOutputPort("X_WI_desired", lambda: AbstractValue.Make(RigidTransform()),
                                       self._calc_pose, prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort("contact_force_desired", 1, self._calc_force, prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort("record", 1, self._calc_record, prerequisites_of_calc=deps)
        state_only = {self.abstract_state_ticket(self._state)}
        self.DeclareVectorOutputPort("plan_request", 1,
                                     lambda c, o: o.SetAtIndex(0, float(self._get(c).phase >= PLAN)),
                                     prerequisites_of_calc=state_only)
        self.DeclareVectorOutputPort("phase", 1, lambda c, o: o.SetAtIndex(0, float(self._get(c).phase)),
                                     prerequisites_of_calc=state_only)
        self.DeclareVectorOutputPort("search_status", 3,
                                     lambda c, o: o.SetFromVector(self._machine.status(self._get(c))),
                                     prerequisites_of_calc=state_only)

    def _get(self, context) -> SupervisorState:
        return context.get_abstract_state(int(self._state)).get_value()

    # --- events --------------------------------------------------------------------------------------
    def _take_sample(self, context, discrete_state) -> EventStatus:
        """The tick's measured pose, contact force and safety stop, for the commit just after."""
        if self._get(context).finished:
            return EventStatus.DidNothing()
        sample = np.empty(_SAMPLE_SIZE)
        sample[_T] = context.get_time()
        sample[_X] = self.GetInputPort("X_WI").Eval(context).GetAsMatrix4().reshape(-1)
        sample[_FORCE] = self.GetInputPort("contact_force").Eval(context)[0]
        sample[_STOP] = self.GetInputPort("safety_stopped").Eval(context)[0]
        discrete_state.set_value(int(self._sample), sample)
        return EventStatus.Succeeded()

    def _commit(self, context, state) -> EventStatus:
        """One step of the phase machine on the tick's sample; writes the new state when it changed."""
        current = self._get(context)
        sample = np.array(context.get_discrete_state(int(self._sample)).get_value())
        if current.finished or not np.isfinite(sample[_T]):
            return EventStatus.DidNothing()
        new = self._machine.step(current, self._tick_inputs(context, sample))
        if new is current:
            return EventStatus.DidNothing()
        state.get_mutable_abstract_state(int(self._state)).set_value(new)
        return EventStatus.Succeeded()

    def _tick_inputs(self, context, sample: np.ndarray) -> TickInputs:
        def vector(name: str) -> np.ndarray:
            return np.array(self.GetInputPort(name).Eval(context), dtype=float)

        def coarse_result():
            port = self.GetInputPort("coarse_result")
            return port.Eval(context) if port.HasValue(context) else None

        return TickInputs(t=float(sample[_T]), X_WI=sample[_X].reshape(4, 4),
                          contact_force_N=float(sample[_FORCE]), safety_stopped=bool(sample[_STOP] > 0.5),
                          coarse_ready=lambda: float(vector("coarse_ready")[0]),
                          coarse_vector=lambda: vector("coarse_vector"),
                          coarse_candidates=lambda: vector("coarse_candidates"),
                          reward=lambda: float(vector("reward")[0]), coarse_result=coarse_result)

    # --- outputs -------------------------------------------------------------------------------------
    def _calc_pose(self, context, output) -> None:
        output.set_value(RigidTransform(self._machine.command(self._get(context), context.get_time()).X_WI))

    def _calc_force(self, context, output) -> None:
        output.SetAtIndex(0, self._machine.command(self._get(context), context.get_time()).force_N)

    def _calc_record(self, context, output) -> None:
        output.SetAtIndex(0, 1.0 if self._machine.recording(self._get(context), context.get_time()) else 0.0)

    # --- results -------------------------------------------------------------------------------------
    @property
    def fine(self) -> FineSearchConfig:
        """The fine-search config this supervisor runs with (for a diagram built by
        ``MakeAcquisitionDiagram``: the scenario's, resolved for the phantom's kind)."""
        return self._machine.settings.fine

    @property
    def tilt_prior(self) -> TiltPrior | None:
        """The experts' tilt prior this supervisor lowers its compared scores by (None: off)."""
        return self._machine.settings.tilt_prior

    @property
    def machine(self) -> PhaseMachine:
        """The pure phase machine this system runs."""
        return self._machine

    def state(self, context) -> SupervisorState:
        """The machine's state in a root context or this system's own."""
        try:
            context = self.GetMyContextFromRoot(context)
        except RuntimeError:
            pass
        return self._get(context)

    def summary(self, root_context) -> dict:
        """Phase, coarse vector, final offset, moves and the search history from a root context (see
        :meth:`sonographer.planning.phases.PhaseMachine.summary`)."""
        return self._machine.summary(self._get(self.GetMyContextFromRoot(root_context)))
