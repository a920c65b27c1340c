"""Opt-in wall-clock timing of a Diagram's Python callbacks, by part and by supervisor phase.

A run that wants per-part figures (``sonographer bench scan``) makes one :class:`CallbackTimer` and
hands it to the systems that support it (``set_callback_timer``); a system's callbacks go through a
:class:`TimedCallbacks` that costs one attribute read when no timer is attached.  No global state: the
timer belongs to the run, and a system without a timer runs as before.

Times are *exclusive*: a callback that evaluates another timed callback (the supervisor reading the
live reward, which evaluates the live image) is charged only for its own work; the inner ones are
charged to their parts.  Each figure is also split by the phase the run was in (``timer.phase``, set
by the runner from the supervisor's ``phase`` output).  Units: seconds.
"""

from __future__ import annotations

import time
from collections import defaultdict
from typing import Any, Callable


class CallbackTimer:
    """Accumulates exclusive wall time and call counts per ``(phase, part)``.

    Attributes:
        phase: the phase charged for calls from now on (the runner sets it).
        seconds: ``{(phase, part): seconds}``.
        calls: ``{(phase, part): number of calls}``.
    """

    def __init__(self) -> None:
        self.phase = "start"
        self.seconds: dict[tuple[str, str], float] = defaultdict(float)
        self.calls: dict[tuple[str, str], int] = defaultdict(int)
        self._child_s: list[float] = []     # per open call: time spent in timed calls nested inside it

    def call(self, part: str, fn: Callable[..., Any], *args: Any) -> Any:
        """Runs ``fn(*args)`` and charges its wall time, less nested timed calls, to ``part``."""
        self._child_s.append(0.0)
        t0 = time.perf_counter()
        try:
            return fn(*args)
        finally:
            elapsed = time.perf_counter() - t0
            nested = self._child_s.pop()
            key = (self.phase, part)
            self.seconds[key] += elapsed - nested
            self.calls[key] += 1
            if self._child_s:
                self._child_s[-1] += elapsed

    def add(self, part: str, seconds: float, calls: int = 1) -> None:
        """Charges ``seconds`` measured elsewhere to ``part`` in the current phase."""
        key = (self.phase, part)
        self.seconds[key] += float(seconds)
        self.calls[key] += int(calls)
        if self._child_s:
            self._child_s[-1] += float(seconds)

    def by_part(self) -> dict[str, float]:
        """Seconds per part over all phases."""
        out: dict[str, float] = defaultdict(float)
        for (_, part), s in self.seconds.items():
            out[part] += s
        return dict(out)

    def by_phase(self) -> dict[str, dict[str, float]]:
        """``{phase: {part: seconds}}``."""
        out: dict[str, dict[str, float]] = defaultdict(dict)
        for (phase, part), s in self.seconds.items():
            out[phase][part] = out[phase].get(part, 0.0) + s
        return dict(out)

    def calls_by_part(self) -> dict[str, int]:
        """Calls per part over all phases."""
        out: dict[str, int] = defaultdict(int)
        for (_, part), n in self.calls.items():
            out[part] += n
        return dict(out)


class TimedCallbacks:
    """A system's hook for an optional :class:`CallbackTimer`: ``wrap(fn)`` gives a callback that calls
    ``fn`` directly while no timer is set, else through ``timer.call(part, fn, ...)``.

    Args:
        part: the part the system's callbacks are charged to (e.g. "imaging", "reward").
    """

    def __init__(self, part: str) -> None:
        self.part = part
        self.timer: CallbackTimer | None = None

    def wrap(self, fn: Callable[..., Any]) -> Callable[..., Any]:
        """The callback to declare instead of ``fn``."""
        def run(*args: Any) -> Any:
            timer = self.timer
            if timer is None:
                return fn(*args)
            return timer.call(self.part, fn, *args)
        run.__name__ = getattr(fn, "__name__", "callback")
        return run


def attach_timer(systems, timer: CallbackTimer | None) -> list[str]:
    """Sets ``timer`` on every system of ``systems`` that has ``set_callback_timer``; returns their names."""
    names = []
    for system in systems:
        setter = getattr(system, "set_callback_timer", None)
        if setter is not None:
            setter(timer)
            names.append(system.get_name())
    return names
