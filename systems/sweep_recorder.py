"""Records the tracked B-mode frames of a sweep into a :class:`~sonographer.tracked.sequence.TrackedSequence`.

Storage: the frames go into a per-context buffer held in abstract state and appended to in place by a
periodic discrete update, which also counts the frames in discrete state; outputs depend on that count,
so Drake's caches see every change while the buffer itself is never copied per frame (an unrestricted
update would clone it at every event).  The same pattern as Drake's own log sinks (per-context logs).
"""

from __future__ import annotations

import copy

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem

from sonographer.tracked.sequence import TrackedSequence


class _Frames:
    """The per-context frame buffer (lists of arrays; copied only when a context is cloned)."""

    def __init__(self) -> None:
        self.frames: list[np.ndarray] = []
        self.X_WImage: list[np.ndarray] = []
        self.X_WI: list[np.ndarray] = []
        self.times: list[float] = []
        self.forces: list[float] = []

    def __deepcopy__(self, memo) -> "_Frames":
        out = _Frames()
        for name in ("frames", "X_WImage", "X_WI", "times", "forces"):
            setattr(out, name, copy.copy(getattr(self, name)))
        return out


class SweepRecorder(LeafSystem):
    """Records ``bmode_image`` with its pose at a fixed period while ``record`` is 1.

    .. code-block:: yaml

        name: SweepRecorder
        input_ports:
        - bmode_image      # abstract np.uint8 (rows, cols)
        - X_WImage         # abstract np (4, 4): pixel (col, row, 0, 1) -> W, metres
        - X_WI             # abstract RigidTransform: probe imaging frame in W
        - contact_force    # (1,) N
        - record           # (1,) 1 = record this period's frame
        output_ports:
        - sequence         # abstract TrackedSequence (reference frame W)
        - n_frames         # (1,)

    Args:
        pixel_spacing_m: (dx, dz) of the images, metres.
        period_s: recording period, s (the paper's 50 Hz: 0.02).
        min_force_N: frames with a smaller contact force are skipped (probe not on the tissue).
    """

    def __init__(self, pixel_spacing_m: tuple[float, float], period_s: float = 0.02, min_force_N: float = 0.5):
        super().__init__()
        self._spacing = np.asarray(pixel_spacing_m, float)
        self._min_force = float(min_force_N)
        self.DeclareAbstractInputPort("bmode_image", AbstractValue.Make(np.zeros((1, 1), np.uint8)))
        self.DeclareAbstractInputPort("X_WImage", AbstractValue.Make(np.eye(4)))
        from pydrake.math import RigidTransform
        self.DeclareAbstractInputPort("X_WI", AbstractValue.Make(RigidTransform()))
        self.DeclareVectorInputPort("contact_force", 1)
        self.DeclareVectorInputPort("record", 1)
        self._buffer = self.DeclareAbstractState(AbstractValue.Make(_Frames()))
        self._count = self.DeclareDiscreteState(1)
        self.DeclarePeriodicDiscreteUpdateEvent(period_s, 0.0, self._record)
        self.DeclareAbstractOutputPort("sequence", lambda: AbstractValue.Make(_empty_sequence(self._spacing)),
                                       self._calc_sequence,
                                       prerequisites_of_calc={self.discrete_state_ticket(self._count)})
        self.DeclareVectorOutputPort("n_frames", 1, lambda c, o: o.SetAtIndex(0, c.get_discrete_state(0).get_value()[0]),
                                     prerequisites_of_calc={self.discrete_state_ticket(self._count)})

    def _record(self, context, discrete_state) -> None:
        if self.GetInputPort("record").Eval(context)[0] < 0.5:
            return
        force = float(self.GetInputPort("contact_force").Eval(context)[0])
        if force < self._min_force:
            return
        buf: _Frames = context.get_abstract_state(self._buffer).get_value()
        buf.frames.append(np.array(self.GetInputPort("bmode_image").Eval(context), dtype=np.uint8, copy=True))
        buf.X_WImage.append(np.array(self.GetInputPort("X_WImage").Eval(context), dtype=float, copy=True))
        buf.X_WI.append(self.GetInputPort("X_WI").Eval(context).GetAsMatrix4())
        buf.times.append(context.get_time())
        buf.forces.append(force)
        discrete_state.set_value(self._count, [len(buf.frames)])

    def _calc_sequence(self, context, output) -> None:
        buf: _Frames = context.get_abstract_state(self._buffer).get_value()
        output.set_value(frames_to_sequence(buf, self._spacing))

    def sequence(self, context) -> TrackedSequence:
        """The recorded sequence in ``context`` (this system's context or the root's)."""
        return self.GetOutputPort("sequence").Eval(self._my_context(context))

    def _my_context(self, context):
        try:
            return self.GetMyContextFromRoot(context)
        except RuntimeError:
            return context


def _empty_sequence(spacing: np.ndarray) -> TrackedSequence:
    return TrackedSequence(frames=np.zeros((0, 1, 1), np.uint8), X_RefImage=np.zeros((0, 4, 4)),
                           timestamps_s=np.zeros(0), pixel_spacing_m=spacing)


def frames_to_sequence(buf: _Frames, spacing: np.ndarray) -> TrackedSequence:
    """The buffer as a TrackedSequence in W (empty when nothing was recorded)."""
    if not buf.frames:
        return _empty_sequence(spacing)
    return TrackedSequence(frames=np.stack(buf.frames), X_RefImage=np.stack(buf.X_WImage),
                           timestamps_s=np.asarray(buf.times), pixel_spacing_m=spacing,
                           X_RefProbe=np.stack(buf.X_WI), contact_force_N=np.asarray(buf.forces),
                           metadata={"source": "sonographer SweepRecorder", "reference_frame": "W"})
