"""Records the tracked B-mode frames of a sweep into a :class:`~sonographer.tracked.sequence.TrackedSequence`.

Storage: the frames are an immutable :class:`~sonographer.planning.append_log.AppendLog` of
:class:`RecordedFrame` in abstract state; each recorded frame replaces it by the log one frame longer,
which shares the earlier frames (O(1) per frame, and a cloned Context shares the log).  Each period a
discrete update samples whether to record and the probe's pose and force, and an unrestricted update
just after it appends the frame with the image of the same tick (see
:mod:`sonographer.systems.event_timing`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import EventStatus, LeafSystem

from sonographer.planning.append_log import AppendLog
from sonographer.planning.callback_timing import TimedCallbacks
from sonographer.systems.event_timing import COMMIT_DELAY_S
from sonographer.tracked.sequence import TrackedSequence

# The sample group: [t, record 0/1, contact force, X_WI (16, row-major)].
_T, _RECORD, _FORCE, _X = 0, 1, 2, slice(3, 19)
_SAMPLE_SIZE = 19


@dataclass(frozen=True, eq=False)
class RecordedFrame:
    """One recorded frame (arrays read-only).

    Attributes:
        image: uint8 (rows, cols) B-mode image.
        X_WImage: (4, 4) pixel (col, row, 0, 1) -> W, metres.
        X_WI: (4, 4) probe imaging frame in W.
        time_s: simulated time of the frame, s.
        force_N: measured contact force, N.
    """

    image: np.ndarray
    X_WImage: np.ndarray
    X_WI: np.ndarray
    time_s: float
    force_N: float

    def __deepcopy__(self, memo: dict) -> "RecordedFrame":
        return self


def _read_only(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a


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
        self.DeclareAbstractInputPort("X_WI", AbstractValue.Make(RigidTransform()))
        self.DeclareVectorInputPort("contact_force", 1)
        self.DeclareVectorInputPort("record", 1)
        self._sample = self.DeclareDiscreteState(np.full(_SAMPLE_SIZE, np.nan))
        self._frames = self.DeclareAbstractState(AbstractValue.Make(AppendLog()))
        self._callbacks = TimedCallbacks("recorder")
        self.DeclarePeriodicDiscreteUpdateEvent(period_s, 0.0, self._callbacks.wrap(self._take_sample))
        self.DeclarePeriodicUnrestrictedUpdateEvent(period_s, COMMIT_DELAY_S, self._callbacks.wrap(self._commit))
        frames_ticket = {self.abstract_state_ticket(self._frames)}
        self.DeclareAbstractOutputPort("sequence", lambda: AbstractValue.Make(_empty_sequence(self._spacing)),
                                       self._calc_sequence, prerequisites_of_calc=frames_ticket)
        self.DeclareVectorOutputPort("n_frames", 1, lambda c, o: o.SetAtIndex(0, float(len(self._log(c)))),
                                     prerequisites_of_calc=frames_ticket)

    def set_callback_timer(self, timer) -> None:
        """Charge this system's callbacks to ``timer`` (a ``CallbackTimer``) as "recorder"; None: untimed."""
        self._callbacks.timer = timer

    def _log(self, context) -> AppendLog:
        return context.get_abstract_state(int(self._frames)).get_value()

    def _take_sample(self, context, discrete_state) -> EventStatus:
        """Whether this tick's frame is recorded (``record`` on and the probe in contact), with the tick's
        probe pose and force."""
        sample = np.zeros(_SAMPLE_SIZE)
        sample[_T] = context.get_time()
        if self.GetInputPort("record").Eval(context)[0] >= 0.5:
            force = float(self.GetInputPort("contact_force").Eval(context)[0])
            if force >= self._min_force:
                sample[_RECORD], sample[_FORCE] = 1.0, force
                sample[_X] = self.GetInputPort("X_WI").Eval(context).GetAsMatrix4().reshape(-1)
        discrete_state.set_value(int(self._sample), sample)
        return EventStatus.Succeeded()

    def _commit(self, context, state) -> EventStatus:
        """Appends the sampled frame with the image of its tick."""
        sample = context.get_discrete_state(int(self._sample)).get_value()
        if not sample[_RECORD] > 0.5:
            return EventStatus.DidNothing()
        frame = RecordedFrame(
            image=_read_only(np.array(self.GetInputPort("bmode_image").Eval(context), dtype=np.uint8, copy=True)),
            X_WImage=_read_only(np.array(self.GetInputPort("X_WImage").Eval(context), dtype=float, copy=True)),
            X_WI=_read_only(np.array(sample[_X], dtype=float).reshape(4, 4)),
            time_s=float(sample[_T]), force_N=float(sample[_FORCE]))
        state.get_mutable_abstract_state(int(self._frames)).set_value(self._log(context).append(frame))
        return EventStatus.Succeeded()

    def _calc_sequence(self, context, output) -> None:
        output.set_value(frames_to_sequence(self._log(context).items(), self._spacing))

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


def frames_to_sequence(frames: list[RecordedFrame], spacing: np.ndarray) -> TrackedSequence:
    """The frames, oldest first, as a TrackedSequence in W (empty when there is none)."""
    if not frames:
        return _empty_sequence(spacing)
    return TrackedSequence(frames=np.stack([f.image for f in frames]),
                           X_RefImage=np.stack([f.X_WImage for f in frames]),
                           timestamps_s=np.array([f.time_s for f in frames]), pixel_spacing_m=spacing,
                           X_RefProbe=np.stack([f.X_WI for f in frames]),
                           contact_force_N=np.array([f.force_N for f in frames]),
                           metadata={"source": "sonographer SweepRecorder", "reference_frame": "W"})
