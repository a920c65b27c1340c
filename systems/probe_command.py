"""Probe command source: plays a probe command plan (approach, press, slide, retract) on the station.

The plan itself, its interpolation and the press scenario's plan are pure code in
:mod:`sonographer.planning.trajectories`; this module is the Drake wrapper.
"""

from __future__ import annotations

from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import LeafSystem

from sonographer.planning.trajectories import SEGMENT_PHASES, ProbeCommandPlan

PHASES = SEGMENT_PHASES
"""Phase names; the ``phase`` output carries the index into this tuple."""


class ProbeCommandSource(LeafSystem):
    """Plays a :class:`ProbeCommandPlan` on the station's command inputs.

    .. code-block:: yaml

        name: ProbeCommandSource
        output_ports:
        - X_WI_desired
        - contact_force_desired
        - phase

    Ports:
        X_WI_desired: abstract RigidTransform, desired probe pose in W.
        contact_force_desired: (1,) desired contact force, N.
        phase: (1,) index of the current phase in :data:`PHASES`.

    The plan is fixed at construction and depends on time only: the system has no state.
    """

    def __init__(self, plan: ProbeCommandPlan):
        super().__init__()
        self._plan = plan
        self.DeclareAbstractOutputPort("X_WI_desired", lambda: AbstractValue.Make(RigidTransform()), self._calc_pose)
        self.DeclareVectorOutputPort("contact_force_desired", 1, self._calc_force)
        self.DeclareVectorOutputPort("phase", 1, self._calc_phase)

    @property
    def plan(self) -> ProbeCommandPlan:
        """The plan being played."""
        return self._plan

    def _calc_pose(self, context, output) -> None:
        output.set_value(RigidTransform(self._plan.pose(context.get_time())))

    def _calc_force(self, context, output) -> None:
        output.SetAtIndex(0, self._plan.force(context.get_time()))

    def _calc_phase(self, context, output) -> None:
        output.SetAtIndex(0, float(PHASES.index(self._plan.phase(context.get_time()))))
