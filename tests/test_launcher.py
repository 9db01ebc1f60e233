"""The launcher's plan of a launch, without starting a process."""

from __future__ import annotations

import os

import pytest

from auvhunt.fleet.names import placed


def test_pinned_processes_take_the_allowed_cpus_in_turn(monkeypatch: pytest.MonkeyPatch
                                                        ) -> None:
    """``--pin-cores``: the processes in start order on the CPUs this
    process may use (not simply 0 .. n-1), in turn, sorted."""
    monkeypatch.setattr(os, "sched_getaffinity", lambda _pid: {5, 2})
    assert placed(5) == [2, 5, 2, 5, 2]
    monkeypatch.setattr(os, "sched_getaffinity", lambda _pid: {3})
    assert placed(3) == [3, 3, 3]
    assert placed(0) == []
