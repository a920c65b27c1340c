"""The coarse planner as a Drake system: compound the recorded sweep, score virtual slices, output the pose.

Thin adapter over :func:`sonographer.tracked.compounding.compound` and
:func:`sonographer.planning.coarse.coarse_plan_volume`.  When ``plan_request`` first reads 1, one
discrete update compounds the ``sequence`` input into a volume in W, plans on it and keeps the
:class:`~sonographer.planning.coarse.CoarseResult` (the work takes wall-clock seconds but no simulated
time).  The volume and the result live in a per-context box in abstract state that only this update
writes (see systems/sweep_recorder.py for the pattern); ``coarse_ready`` in discrete state tells the
outputs to recompute.
"""

from __future__ import annotations

import time
from typing import Callable

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import LeafSystem

from sonographer.errors import DataError
from sonographer.geometry import ImageGeometry
from sonographer.planning.coarse import CoarseResult, coarse_plan_volume
from sonographer.planning.config import CoarsePlannerConfig
from sonographer.planning.tilt_prior import TiltPrior
from sonographer.tracked.sequence import TrackedSequence


class _PlanBox:
    """Per-context result holder: the volume, the coarse result, timings, or the error message."""

    def __init__(self) -> None:
        self.volume = None
        self.result: CoarseResult | None = None
        self.compound_s = 0.0
        self.error: str | None = None

    def __deepcopy__(self, memo) -> "_PlanBox":
        out = _PlanBox()
        out.volume, out.result, out.compound_s, out.error = self.volume, self.result, self.compound_s, self.error
        return out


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
        self._box = self.DeclareAbstractState(AbstractValue.Make(_PlanBox()))
        self._ready = self.DeclareDiscreteState(1)
        self.DeclarePeriodicDiscreteUpdateEvent(period_s, 0.0, self._update)
        ready_ticket = {self.discrete_state_ticket(self._ready)}
        self.DeclareAbstractOutputPort("X_WI_coarse", lambda: AbstractValue.Make(RigidTransform()),
                                       self._calc_pose, prerequisites_of_calc=ready_ticket)
        self.DeclareVectorOutputPort("coarse_ready", 1,
                                     lambda c, o: o.SetAtIndex(0, c.get_discrete_state(self._ready).get_value()[0]),
                                     prerequisites_of_calc=ready_ticket)
        self.DeclareVectorOutputPort("coarse_vector", 6, self._calc_vector, prerequisites_of_calc=ready_ticket)
        self.DeclareVectorOutputPort("coarse_candidates", 6 * planner.candidates, self._calc_candidates,
                                     prerequisites_of_calc=ready_ticket)
        self.DeclareAbstractOutputPort("coarse_result", lambda: AbstractValue.Make(None),
                                       lambda c, o: o.set_value(c.get_abstract_state(self._box).get_value().result),
                                       prerequisites_of_calc=ready_ticket)

    def _update(self, context, discrete_state) -> None:
        if context.get_discrete_state(self._ready).get_value()[0] != 0:
            return
        if self.GetInputPort("plan_request").Eval(context)[0] < 0.5:
            return
        box: _PlanBox = context.get_abstract_state(self._box).get_value()
        sequence: TrackedSequence = self.GetInputPort("sequence").Eval(context)
        try:
            box.volume, box.result, box.compound_s = plan_from_sequence(
                sequence, self._score, self._geometry, self._planner, self._compounding, self._progress,
                self._input_size, self._tilt_prior)
            discrete_state.set_value(self._ready, [1.0])
        except DataError as error:
            box.error = str(error)
            discrete_state.set_value(self._ready, [-1.0])
            if self._raise:
                raise

    def _calc_pose(self, context, output) -> None:
        box: _PlanBox = context.get_abstract_state(self._box).get_value()
        output.set_value(RigidTransform(box.result.pose) if box.result is not None else RigidTransform())

    def _calc_vector(self, context, output) -> None:
        box: _PlanBox = context.get_abstract_state(self._box).get_value()
        output.SetFromVector(box.result.vector if box.result is not None else np.zeros(6))

    def _calc_candidates(self, context, output) -> None:
        box: _PlanBox = context.get_abstract_state(self._box).get_value()
        out = np.zeros((self._planner.candidates, 6))
        if box.result is not None:
            out[:] = np.nan
            vectors = box.result.candidate_vectors[:self._planner.candidates]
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
        box: _PlanBox = context.get_abstract_state(self._box).get_value()
        return box.volume, box.result, box.compound_s, box.error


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
