"""The coarse planner as a Drake system: compound the recorded sweep, score virtual slices, output the pose.

Thin adapter over :func:`sonographer.tracked.compounding.compound` and
:func:`sonographer.planning.coarse.coarse_plan_volume`.  The first tick that reads ``plan_request`` at 1
compounds the ``sequence`` input into a volume in W, plans on it and stores the outcome (the work takes
wall-clock seconds but no simulated time).  The outcome is an immutable :class:`PlanOutcome` in abstract
state, replaced once by an unrestricted update; it runs just after each tick (see
:mod:`sonographer.systems.event_timing`), so the supervisor reads the result from its next tick on.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import EventStatus, LeafSystem

from sonographer.errors import DataError
from sonographer.geometry import ImageGeometry
from sonographer.planning.callback_timing import TimedCallbacks
from sonographer.planning.coarse import CoarseResult, coarse_plan_volume
from sonographer.planning.config import CoarsePlannerConfig
from sonographer.planning.tilt_prior import TiltPrior
from sonographer.systems.event_timing import COMMIT_DELAY_S
from sonographer.tracked.sequence import TrackedSequence


@dataclass(frozen=True, eq=False)
class PlanOutcome:
    """What planning produced: the volume, the coarse result and the compounding time, or the error.

    Attributes:
        volume: the compounded sweep (a ``Volume`` in W), or None.
        result: the coarse result, or None (waiting, or planning failed).
        compound_s: wall-clock seconds of the compounding.
        error: the planning error's message, or None.
        exception: the planning error itself, or None.
    """

    volume: Any = None
    result: CoarseResult | None = None
    compound_s: float = 0.0
    error: str | None = None
    exception: DataError | None = None

    @property
    def ready(self) -> float:
        """0 waiting, 1 planned, -1 planning failed."""
        return 1.0 if self.result is not None else (-1.0 if self.error is not None else 0.0)

    def __deepcopy__(self, memo: dict) -> "PlanOutcome":
        return self  # never changed once made: copies share it


class CoarsePlannerSystem(LeafSystem):
    """Plans the coarse probe pose from the sweep once it is requested.

    .. code-block:: yaml

        name: CoarsePlannerSystem
        input_ports:
        - sequence        # abstract TrackedSequence of the sweep (reference frame W)
        - plan_request    # (1,) 1 = the sweep is over, plan now
        output_ports:
        - X_WI_coarse     # abstract RigidTransform: the coarse pose (identity until ready)
        - coarse_ready    # (1,) 0 = waiting, 1 = planned, -1 = planning failed
        - coarse_vector   # (6,) pose vector (x, y, z, rx, ry, rz) of the coarse pose, m and rad
        - coarse_result   # abstract CoarseResult (None until ready): grid, reward fields, timings
        - coarse_candidates  # (6 k,) k = planner.candidates pose vectors to check live, best first
                             # (rows of NaN where fewer; zeros until ready)

    Args:
        score: ``uint8 (B, rows, cols) -> rewards (B,)`` (``RewardScorer.score``).
        geometry: virtual slice geometry (rows x cols = the reward model's input size).
        planner: the grid and smoothing.
        compounding: a ``sonographer.tracked.compounding.CompoundingConfig``.
        period_s: how often the request is checked, s.
        progress: show the coarse planner's tqdm bar.
        raise_errors: re-raise planning errors (a ``SonographerError`` stops the simulation with its
            message) instead of reporting ``coarse_ready = -1``.
        input_size: the reward network's own input size, for a coarser slicing grid
            (``planner.slice_oversample``; see :func:`sonographer.planning.coarse.virtual_slice_shape`).
        tilt_prior: rank the cells with the experts' tilt prior (None: by the smoothed reward alone).
    """

    def __init__(self, score: Callable[[np.ndarray], np.ndarray], geometry: ImageGeometry,
                 planner: CoarsePlannerConfig, compounding, period_s: float = 0.01, progress: bool = False,
                 raise_errors: bool = True, input_size: tuple[int, int] | None = None,
                 tilt_prior: TiltPrior | None = None):
        super().__init__()
        self._score, self._geometry, self._planner, self._compounding = score, geometry, planner, compounding
        self._progress, self._raise, self._input_size = progress, raise_errors, input_size
        self._tilt_prior = tilt_prior
        self.DeclareAbstractInputPort("sequence", AbstractValue.Make(TrackedSequence(
            frames=np.zeros((0, 1, 1), np.uint8), X_RefImage=np.zeros((0, 4, 4)), timestamps_s=np.zeros(0),
            pixel_spacing_m=np.ones(2))))
        self.DeclareVectorInputPort("plan_request", 1)
        self._outcome = self.DeclareAbstractState(AbstractValue.Make(PlanOutcome()))
        self._callbacks = TimedCallbacks("planner")
        self.DeclarePeriodicUnrestrictedUpdateEvent(period_s, COMMIT_DELAY_S, self._callbacks.wrap(self._update))
        # A failed plan is stored by the update and raised by this publish right after it, so the context
        # keeps the error when the simulation stops.
        self.DeclarePeriodicPublishEvent(period_s, COMMIT_DELAY_S, self._raise_error)
        ticket = {self.abstract_state_ticket(self._outcome)}
        self.DeclareAbstractOutputPort("X_WI_coarse", lambda: AbstractValue.Make(RigidTransform()),
                                       self._calc_pose, prerequisites_of_calc=ticket)
        self.DeclareVectorOutputPort("coarse_ready", 1, lambda c, o: o.SetAtIndex(0, self._get(c).ready),
                                     prerequisites_of_calc=ticket)
        self.DeclareVectorOutputPort("coarse_vector", 6, self._calc_vector, prerequisites_of_calc=ticket)
        self.DeclareVectorOutputPort("coarse_candidates", 6 * planner.candidates, self._calc_candidates,
                                     prerequisites_of_calc=ticket)
        self.DeclareAbstractOutputPort("coarse_result", lambda: AbstractValue.Make(None),
                                       lambda c, o: o.set_value(self._get(c).result),
                                       prerequisites_of_calc=ticket)

    def set_callback_timer(self, timer) -> None:
        """Charge the planning to ``timer`` (a ``CallbackTimer``): "compounding" and "planner" (slicing,
        scoring, smoothing); None: untimed."""
        self._callbacks.timer = timer

    def _get(self, context) -> PlanOutcome:
        return context.get_abstract_state(int(self._outcome)).get_value()

    def _update(self, context, state) -> EventStatus:
        if self._get(context).ready != 0:
            return EventStatus.DidNothing()
        if self.GetInputPort("plan_request").Eval(context)[0] < 0.5:
            return EventStatus.DidNothing()
        sequence: TrackedSequence = self.GetInputPort("sequence").Eval(context)
        try:
            volume, result, compound_s = plan_from_sequence(
                sequence, self._score, self._geometry, self._planner, self._compounding, self._progress,
                self._input_size, self._tilt_prior)
            outcome = PlanOutcome(volume=volume, result=result, compound_s=compound_s)
            if self._callbacks.timer is not None:  # the compounding is its own part; the rest is the plan
                self._callbacks.timer.add("compounding", compound_s)
        except DataError as error:
            outcome = PlanOutcome(error=str(error), exception=error)
        state.get_mutable_abstract_state(int(self._outcome)).set_value(outcome)
        return EventStatus.Succeeded()

    def _raise_error(self, context) -> None:
        outcome = self._get(context)
        if self._raise and outcome.exception is not None:
            raise outcome.exception

    def _calc_pose(self, context, output) -> None:
        result = self._get(context).result
        output.set_value(RigidTransform(result.pose) if result is not None else RigidTransform())

    def _calc_vector(self, context, output) -> None:
        result = self._get(context).result
        output.SetFromVector(result.vector if result is not None else np.zeros(6))

    def _calc_candidates(self, context, output) -> None:
        result = self._get(context).result
        out = np.zeros((self._planner.candidates, 6))
        if result is not None:
            out[:] = np.nan
            vectors = result.candidate_vectors[:self._planner.candidates]
            out[:len(vectors)] = vectors
        output.SetFromVector(out.reshape(-1))

    @property
    def tilt_prior(self) -> TiltPrior | None:
        """The experts' tilt prior the planner ranks cells with (None: by the smoothed reward alone)."""
        return self._tilt_prior

    def result(self, root_context) -> tuple[object, CoarseResult | None, float, str | None]:
        """(volume, CoarseResult, compounding seconds, error) in a root or own context."""
        try:
            context = self.GetMyContextFromRoot(root_context)
        except RuntimeError:
            context = root_context
        outcome = self._get(context)
        return outcome.volume, outcome.result, outcome.compound_s, outcome.error


def plan_from_sequence(sequence: TrackedSequence, score, geometry: ImageGeometry, planner: CoarsePlannerConfig,
                       compounding, progress: bool = False, input_size: tuple[int, int] | None = None,
                       tilt_prior: TiltPrior | None = None):
    """Compounds ``sequence`` (reference W) and plans on the volume.

    The virtual probe face sits at the median recorded probe height, so that virtual slices start at the
    same depth as the live images taken under the same contact force.

    Returns:
        (volume, CoarseResult, compounding seconds).

    Raises:
        DataError: an empty sweep, an empty mask or no valid virtual slice.
    """
    from sonographer.tracked.compounding import compound

    if len(sequence) == 0:
        raise DataError("the sweep recorded no frame in contact with the phantom; nothing to compound")
    t0 = time.perf_counter()
    volume = compound(sequence, compounding)
    compound_s = time.perf_counter() - t0
    surface_z = float(np.median(sequence.X_RefProbe[:, 2, 3])) if sequence.X_RefProbe is not None else None
    result = coarse_plan_volume(volume, score, geometry, planner, surface_z_m=surface_z, progress=progress,
                                input_size=input_size, tilt_prior=tilt_prior)
    return volume, result, compound_s
