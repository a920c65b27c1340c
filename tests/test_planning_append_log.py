"""The immutable append-only log that growing simulation state is kept in."""

import copy

import pytest

from sonographer.planning.append_log import AppendLog


def test_append_returns_a_longer_log_and_leaves_the_old_one():
    empty = AppendLog()
    one = empty.append("a")
    two = one.append("b")
    branch = one.append("c")
    assert len(empty) == 0 and empty.items() == []
    assert one.items() == ["a"] and two.items() == ["a", "b"] and branch.items() == ["a", "c"]
    assert two.last == "b" and list(two) == ["a", "b"]
    with pytest.raises(IndexError):
        empty.last


def test_copies_are_the_log_itself():
    log = AppendLog().append((1, 2))
    assert copy.deepcopy(log) is log and copy.copy(log) is log


def test_long_logs_append_and_read_without_recursion():
    log = AppendLog()
    for k in range(50_000):
        log = log.append(k)
    assert len(log) == 50_000
    items = log.items()
    assert items[0] == 0 and items[-1] == 49_999 and len(items) == 50_000
