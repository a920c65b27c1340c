"""An immutable, append-only log whose appends share the earlier entries.

``log.append(x)`` returns a new log one entry longer and leaves ``log`` as it was, in O(1) time and
memory: the new log points at the old one instead of copying it.  This is the shape simulation state
needs when it grows at every event (a sweep's frames, a search's history) and must stay cheap to copy:
a Drake ``Context`` clones abstract state with ``copy.deepcopy``, which for a log returns the log
itself (nothing in it can change).  Reading all entries (:meth:`AppendLog.items`) is O(n).

The entries themselves are shared between logs: store immutable values (tuples, frozen dataclasses,
read-only arrays).
"""

from __future__ import annotations

from typing import Generic, Iterator, TypeVar

T = TypeVar("T")


class AppendLog(Generic[T]):
    """An immutable sequence that grows by :meth:`append` (see module docstring)."""

    __slots__ = ("_last", "_previous", "_length")

    def __init__(self) -> None:
        self._last: T | None = None
        self._previous: AppendLog[T] | None = None
        self._length = 0

    def append(self, item: T) -> "AppendLog[T]":
        """A new log with ``item`` after this log's entries; this log is unchanged."""
        out = AppendLog.__new__(AppendLog)
        out._last, out._previous, out._length = item, self, self._length + 1
        return out

    def __len__(self) -> int:
        return self._length

    @property
    def last(self) -> T:
        """The newest entry.

        Raises:
            IndexError: the log is empty.
        """
        if self._length == 0:
            raise IndexError("the log is empty")
        return self._last  # type: ignore[return-value]

    def items(self) -> list[T]:
        """All entries, oldest first (a new list)."""
        out: list[T] = []
        node: AppendLog[T] | None = self
        while node is not None and node._length > 0:
            out.append(node._last)  # type: ignore[arg-type]
            node = node._previous
        out.reverse()
        return out

    def __iter__(self) -> Iterator[T]:
        return iter(self.items())

    def __copy__(self) -> "AppendLog[T]":
        return self

    def __deepcopy__(self, memo: dict) -> "AppendLog[T]":
        return self

    def __repr__(self) -> str:
        return f"AppendLog(<{self._length} entries>)"
