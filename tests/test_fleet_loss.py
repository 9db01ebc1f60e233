"""A fleet that loses a node (killed, missing, unable to listen), is
interrupted (Ctrl-C, a dropped terminal, a killed launcher) or starts one
process per node: what it records and that no process is left running."""

from __future__ import annotations

import json
import os
import re
import signal
import time
from pathlib import Path

import pytest

from auvhunt.engine.record import Record
from auvhunt.scenarios.schema import load
from tests.conftest import LONG_RUN, STATIC, set_args
from tests.fleet_run import (
    REALTIME,
    alive,
    finish,
    nodes_of,
    start,
    ticks_written,
    wait_for,
)

pytestmark = pytest.mark.process


def test_one_process_per_node_and_none_left(tmp_path: Path) -> None:
    out = tmp_path / "run"
    # the real-time clock keeps the fleet up for 4 s: a lockstep run of 40
    # ticks can end between the first tick written and the look at the pids
    proc = start(STATIC, out, "--set", "run.steps=40", *set_args(REALTIME))
    nodes = wait_for(lambda: nodes_of(out), 30, "nodes.json")
    assert set(nodes) == {"world", "channel", "recorder"} | {f"agent {i}" for i in range(8)}
    pids = list(nodes.values())
    assert len(set(pids)) == 11 and os.getpid() not in pids
    wait_for(lambda: ticks_written(out) >= 1, 60, "the first tick")
    assert all(alive(p) for p in pids)
    rc, so, se = finish(proc, out)
    assert rc == 0, se
    assert "launched 11 processes" in so
    assert not any(alive(p) for p in pids)


def test_sigkill_one_agent_at_tick_30(tmp_path: Path) -> None:
    out = tmp_path / "run"
    # LONG_RUN: once the paper's run ended before the kill (8 live AUVs).
    proc = start(STATIC, out, *set_args(LONG_RUN))
    nodes = wait_for(lambda: nodes_of(out), 30, "nodes.json")
    wait_for(lambda: ticks_written(out) >= 30, 90, "tick 30")
    os.kill(nodes["agent 3"], signal.SIGKILL)
    rc, so, se = finish(proc, out)
    assert rc == 0, se
    m = json.loads((out / "metrics.json").read_text())
    assert m["live_auvs"] == 7
    lost = [e for e in m["events"] if e["event"] == "agent_lost"]
    assert [e["agent"] for e in lost] == [3] and lost[0]["tick"] >= 30
    rec = Record.read(out / "record.msgpack")
    assert not rec.ticks[-1].active[3] and rec.ticks[-1].tick > lost[0]["tick"]
    assert not any(alive(p) for p in nodes.values())


@pytest.mark.parametrize("node", ["channel", "recorder"])
def test_losing_the_channel_or_recorder_stops_the_run_at_once(node: str, tmp_path: Path) -> None:
    out = tmp_path / "run"
    proc = start(STATIC, out, *set_args(LONG_RUN))
    nodes = wait_for(lambda: nodes_of(out), 30, "nodes.json")
    wait_for(lambda: ticks_written(out) >= 30, 90, "tick 30")
    os.kill(nodes[node], signal.SIGKILL)
    killed = time.monotonic()
    rc, so, se = finish(proc, out)
    assert rc == 1
    assert time.monotonic() - killed < 30  # not the nodes' 60 s stall timeout
    assert f"the {node} node vanished at tick" in se and "record so far" in se
    assert ticks_written(out) >= 30  # what was recorded stays readable
    assert not any(alive(p) for p in nodes.values())


def test_missing_node_is_named_within_the_start_timeout(tmp_path: Path) -> None:
    from auvhunt.fleet.launcher import launch
    sc = load(STATIC)
    t0 = time.monotonic()
    res = launch(sc, tmp_path, start_timeout_s=3.0, skip=("agent 5",))
    took = time.monotonic() - t0
    assert res.world_rc == 1
    assert "missing agent 5" in res.errors["world"]
    assert took < 3.0 + 22.0  # ten cold starts and the stop's grace on two busy cores
    assert not any(alive(p) for p in res.nodes.values())


def test_free_port_is_below_the_ephemeral_range() -> None:
    import socket

    from auvhunt.fleet.endpoints import ephemeral_low, free_port
    for _ in range(20):
        port = free_port()
        assert 10000 <= port < ephemeral_low()
        with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
            s.bind(("127.0.0.1", port))  # free indeed


def test_world_that_cannot_listen_stops_the_fleet_at_once(tmp_path: Path, monkeypatch) -> None:
    import socket

    from auvhunt.fleet import launcher
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        monkeypatch.setattr(launcher, "free_port", lambda: taken.getsockname()[1])
        t0 = time.monotonic()
        res = launcher.launch(load(STATIC), tmp_path, start_timeout_s=60.0)
        took = time.monotonic() - t0
    assert res.world_rc != 0
    assert "Address already in use" in res.errors["world"]
    assert took < 30.0  # not the agents' 60 s start timeout, nor the per-node waits
    assert not any(alive(p) for p in res.nodes.values())


@pytest.mark.timing
def test_ctrl_c_stops_every_node_and_keeps_the_record(tmp_path: Path) -> None:
    out = tmp_path / "run"
    proc = start(STATIC, out)
    nodes = wait_for(lambda: nodes_of(out), 30, "nodes.json")
    wait_for(lambda: ticks_written(out) >= 10, 90, "tick 10")
    proc.send_signal(signal.SIGINT)
    wait_for(lambda: not any(alive(p) for p in nodes.values()), 5, "every node stopped")
    rc, so, se = finish(proc, out, timeout_s=15)  # then the metrics and the figure so far
    assert rc == 130 and "record so far" in se
    assert ticks_written(out) >= 10
    m = json.loads((out / "metrics.json").read_text())  # the metrics so far, marked
    assert m["partial"] is True and m["steps"] >= 9 and "metrics so far (partial)" in se
    assert (out / "trajectory.png").stat().st_size > 0 and "its trajectory in" in se
    assert re.search(r"\.\d{3}Z auvhunt launch: stopped world \(SIGTERM\) as the launch ended",
                     (out / "logs" / "world.log").read_text())


@pytest.mark.timing
@pytest.mark.parametrize("how", ["hangup", "launcher killed"])
def test_a_dropped_session_or_a_killed_launcher_leaves_no_node(tmp_path: Path,
                                                              how: str) -> None:
    """An ssh session that drops sends the launcher SIGHUP: it stops every
    node and writes the metrics so far (partial), as Ctrl-C does. Killed
    outright (SIGKILL: no handler runs), it still takes its nodes with it:
    each dies with the process that started it."""
    out = tmp_path / "run"
    proc = start(STATIC, out, *set_args(LONG_RUN))
    nodes = wait_for(lambda: nodes_of(out), 30, "nodes.json")
    wait_for(lambda: ticks_written(out) >= 10, 90, "tick 10")
    proc.send_signal(signal.SIGHUP if how == "hangup" else signal.SIGKILL)
    rc, _, _ = finish(proc, out, timeout_s=10)
    wait_for(lambda: not any(alive(p) for p in nodes.values()), 5, "every node gone")
    if how == "hangup":
        assert rc == 130
        assert json.loads((out / "metrics.json").read_text())["partial"] is True
