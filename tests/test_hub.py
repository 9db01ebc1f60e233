"""The hub (``launch --hub``): the channel and the recorder in the world's
process. The record is the in-process one; what the three nodes would say
apart (their counts, the telemetry, the bus for a subscriber of its own) is
still there; what the hub cannot do is refused by name."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import auvhunt as ah
from auvhunt.engine.record import Record
from auvhunt.fleet.names import placed
from auvhunt.fleet.recording import read_telemetry
from auvhunt.scenarios.schema import load
from tests.conftest import ROOT, STATIC, set_args, write
from tests.fleet_run import (
    ACOUSTIC,
    REALTIME,
    alive,
    bus_counts,
    finish,
    nodes_of,
    start,
)
from tests.test_fleet_peers import _garbage, _launch_with_garbage

pytestmark = pytest.mark.process


def test_a_hub_fleet_equals_the_in_process_run(tmp_path: Path) -> None:
    """The acoustic scenario (Kalman tracks), 8 agents in 3 processes beside
    the world's, each process on one CPU (``--pin-cores``): 4 processes; the
    record is the in-process one bit for bit, its footer has every node's
    counts (the channel's and the recorder's too), and telemetry.jsonl both
    the world's and the channel's lines. Each node ran where nodes.json says,
    the CPUs in turn."""
    out = tmp_path / "hub"
    rc, so, se = finish(start(ACOUSTIC, out, "--hub", "--agents-per-process", "3",
                              "--pin-cores"), out)
    assert rc == 0, se
    rec = Record.read(out / "record.msgpack")
    assert rec.ticks_bytes() == ah.run(load(ACOUSTIC)).record.ticks_bytes()
    pids = nodes_of(out)
    assert pids["world"] == pids["channel"] == pids["recorder"] != pids["agent 0"]
    assert len(set(pids.values())) == 4, pids
    assert ("launched 4 processes (world with channel and recorder, 8 agents in 3; each on "
            "one CPU, nodes.json names it)") in so, so
    logs = sorted((out / "logs").glob("*.log"))
    assert [p.name for p in logs] == ["agent0.log", "agent3.log", "agent6.log", "world.log"]
    cpus = json.loads((out / "nodes.json").read_text())["cpus"]
    assert [cpus[n] for n in ("world", "agent 0", "agent 3", "agent 6")] == placed(4), cpus
    for log, name in zip(logs, ("agent 0", "agent 3", "agent 6", "world"), strict=True):
        said = re.findall(r"info: runs on CPU (\S+)", log.read_text())
        assert said == [str(cpus[name])], (log.name, said)
    foot = rec.footer or {}
    assert foot["type"] == "end" and foot["final_tick"] == len(rec.ticks) - 1
    assert set(foot["dropped"]) == {"world/0", "channel/0", "recorder/0"} | {
        f"agent/{i}" for i in range(8)}, foot["dropped"]
    lines = read_telemetry(out / "record.msgpack")
    origins = {ln["from"] for ln in lines}
    assert origins == {"world", "channel"}, origins
    assert sum(ln["from"] == "channel" for ln in lines) == len(rec.ticks) - 1
    m = json.loads((out / "metrics.json").read_text())
    assert m["completion_step"] == ah.run(load(ACOUSTIC)).metrics["completion_step"]


@pytest.mark.timing
def test_a_hub_in_parts_under_the_real_time_clock_equals_lockstep(tmp_path: Path) -> None:
    """Two launches, as on two machines: the world with the hub and agents
    0-3, then agents 4-7 apart; the real-time clock (100 ms ticks), nobody
    late: the record is the lockstep, in-process one."""
    from auvhunt.fleet.launcher import free_port

    at = f"tcp/127.0.0.1:{free_port()}"
    a, b = tmp_path / "a", tmp_path / "b"
    common = ("--seed", "1", "--run-id", "hub-parts", *set_args((*REALTIME, "run.steps=40")))
    pa = start(STATIC, a, "--hub", "--nodes", "world,agents:0-3", "--listen", at, *common)
    pb = start(STATIC, b, "--nodes", "agents:4-7", "--connect", at, *common)
    rb, _, seb = finish(pb, b)
    ra, soa, sea = finish(pa, a)
    assert (ra, rb) == (0, 0), (sea, seb)
    assert set(nodes_of(a)) == {"world", "channel", "recorder"} | {
        f"agent {i}" for i in range(4)}
    rec = Record.read(a / "record.msgpack")
    local = ah.run(load(STATIC, ["run.seed=1", "run.steps=40"])).record
    assert rec.ticks_bytes() == local.ticks_bytes()
    m = json.loads((a / "metrics.json").read_text())
    assert (m["clock"], m["late_commands"], m["stale_commands"]) == ("realtime", 0, 0)


def test_the_hub_still_publishes_truth_rec_and_chan_to_a_subscriber(tmp_path: Path) -> None:
    """With the bus recorded (``--record-bus``, a subscriber of the run's
    own), the hub puts ``truth``, ``rec`` and ``chan`` on Zenoh as the three
    processes would, once a tick each; the agents' process gets its tick as
    one ``in`` message and answers with one ``out``."""
    out, mcap_path = tmp_path / "run", tmp_path / "bus.mcap"
    rc, so, se = finish(start(STATIC, out, "--hub", "--record-bus", str(mcap_path),
                              "--agents-per-process", "8"), out)
    assert rc == 0, se
    rec = Record.read(out / "record.msgpack")
    assert rec.ticks_bytes() == ah.run(load(STATIC)).record.ticks_bytes()
    counts = bus_counts(mcap_path)
    n_ticks = len(rec.ticks) - 1
    assert counts["/bus/truth"] == counts["/bus/chan"] == n_ticks, counts
    assert counts["/bus/rec"] == n_ticks + 1, counts  # and the final entry
    # the agents' whole tick as one message each way (messages/batch.py)
    assert counts["/bus/in/0-7"] == counts["/bus/out/0-7"] == n_ticks, counts
    assert not any(k.startswith(("/bus/obs/", "/bus/cmd/")) for k in counts), counts


@settings(max_examples=1, deadline=None, suppress_health_check=list(HealthCheck))
@given(payloads=st.lists(_garbage(), min_size=120, max_size=120, unique=True))
def test_garbage_on_the_hubs_keys_crashes_nothing(tmp_path_factory, payloads: list[bytes]
                                                 ) -> None:
    """A peer that is not the fleet's puts garbage on the keys the hub and
    the agents' processes read (``out``, ``in``, ``tx``, ``cmd``): nothing
    crashes, the run is the one without it, and what was refused is counted."""
    local = ah.run(load(STATIC)).metrics
    keys = ["out/0-3", "out/4-7", "in/0-3", "in/4-7", "tx/{i}", "cmd/{i}", "obs/{i}"]
    for _attempt in range(2):
        out = tmp_path_factory.mktemp("garbage")
        rc, se, sent, info = _launch_with_garbage(
            out, payloads, ("--hub", "--agents-per-process", "4"), keys)
        assert rc == 0, se
        m = json.loads((out / "metrics.json").read_text())
        assert m["completion_step"] == local["completion_step"]
        assert not any(alive(p) for p in info["nodes"].values())
        if sent > 0 and sum(m["malformed_dropped"].values()) > 0:
            return
    raise AssertionError(f"garbage never reached a node (sent {sent})")


def test_a_hub_fleet_with_an_agents_messages_held_equals_the_in_process_run(
        tmp_path: Path) -> None:
    """Lockstep, a process per agent, agent 2's messages held 30 ms for 2 s
    (a scripted delay: its packets and its command on timers of their own,
    so the command may come first). The world waits for the channel's
    inboxes before it puts the next tick's observations; the run goes on and
    is the in-process one (with the fault's start among its events)."""
    scenario = write(tmp_path, STATIC.read_text() + """
[[faults]]
kind = "delay"
node = "agent 2"
delay_ms = 30.0
at_tick = 5
duration_s = 2.0
""")
    out = tmp_path / "out"
    rc, so, se = finish(start(scenario, out, "--hub", *set_args(
        ["run.steps=80", "run.settle_steps=80"])), out, timeout_s=90)
    assert rc == 0, se
    rec = Record.read(out / "record.msgpack")
    local = ah.run(load(STATIC, ["run.steps=80", "run.settle_steps=80"])).record
    # the same ticks; the record also has the fault's start among its events
    assert len(rec.ticks) == len(local.ticks)
    for a, b in zip(rec.ticks, local.ticks, strict=True):
        ra, rb = a.record(), b.record()
        assert [e for e in ra.pop("events") if e["event"] != "net_fault"] == rb.pop("events")
        assert ra == rb, a.tick
    assert [e["tick"] for t in rec.ticks for e in t.events if e["event"] == "net_fault"] == [5]
    effects = [e for events in (rec.footer or {})["node_events"].values() for e in events
               if e["event"] == "net_fault_effect"]
    assert sum(e.get("delayed", 0) for e in effects) >= 10, effects


def test_an_unsigned_command_on_an_out_key_of_no_range_is_not_taken(tmp_path: Path) -> None:
    """A peer puts well-formed commands for AUV 3 on ``out/3`` (no agents'
    range: not a message the fleet sends) to a hub fleet: they are dropped,
    never taken for agent 3's, and the run is the in-process one."""
    import msgpack

    forged = msgpack.packb([3, 0, 1.0, 1.0, 0.0, [[], []]])
    rc, se, sent, info = _launch_with_garbage(
        tmp_path / "run", [forged], ("--hub",), ["out/3"])
    assert rc == 0, se
    assert sent > 0
    rec = Record.read(tmp_path / "run" / "record.msgpack")
    assert rec.ticks_bytes() == ah.run(load(STATIC)).record.ticks_bytes()


def test_a_stray_in_message_does_not_turn_a_fleet_without_the_hub(tmp_path: Path) -> None:
    """A peer puts well-formed but empty ``in`` messages for the agents'
    processes of a fleet without the hub: each process still answers its
    ticks on ``tx`` and ``cmd`` (the form of what completed them), and the
    run is the in-process one."""
    from auvhunt.messages import Inbox
    from auvhunt.messages.columns import in_wire

    rc, se, sent, info = _launch_with_garbage(
        tmp_path / "run", [in_wire([], []), in_wire([], [Inbox(0, 10_000, [])])],
        ("--agents-per-process", "4"), ["in/0-3", "in/4-7"])
    assert rc == 0, se
    assert sent > 0
    rec = Record.read(tmp_path / "run" / "record.msgpack")
    assert rec.ticks_bytes() == ah.run(load(STATIC)).record.ticks_bytes()


def test_a_hub_whose_start_is_aborted_keeps_a_record_that_says_why(tmp_path: Path) -> None:
    """Agents 4-7 run another seed: the world aborts the start, naming one;
    the hub's record is its header and a footer with the abort's reason
    (as the recorder's own would be), and no process is left."""
    from auvhunt.fleet.launcher import free_port

    at = f"tcp/127.0.0.1:{free_port()}"
    a, b = tmp_path / "a", tmp_path / "b"
    pa = start(STATIC, a, "--hub", "--nodes", "world,agents:0-3", "--listen", at,
               "--run-id", "hub-mixed", "--seed", "1")
    pb = start(STATIC, b, "--nodes", "agents:4-7", "--connect", at, "--run-id", "hub-mixed",
               "--seed", "2")
    rb, _, seb = finish(pb, b, timeout_s=60)
    ra, _, sea = finish(pa, a, timeout_s=60)
    assert (ra, rb) == (1, 1), (sea, seb)
    assert re.search(r"agent [4-7] \(on \S+\) runs another scenario than the world: "
                     r"run.seed", sea), sea
    rec = Record.read(a / "record.msgpack")
    assert not rec.ticks
    foot = rec.footer or {}
    assert foot.get("type") == "abort" and "runs another scenario" in foot["reason"], foot
    assert not any(alive(p) for p in [*nodes_of(a).values(), *nodes_of(b).values()])


@pytest.mark.parametrize(("extra", "said"), [
    (["--secure", "certs"], "--hub: in secure mode the channel and the recorder run in "
     "processes of their own"),
    (["--nodes", "agents:4-7", "--connect", "tcp/127.0.0.1:7447", "--run-id", "r"],
     "--hub: the channel and the recorder run in the world's process; give it to the "
     "part with the world"),
    (["FAULT"], "--hub: faults[0] (kill of channel) would hit the world, the channel "
     "and the recorder at once"),
], ids=["secure", "part-without-world", "fault-on-channel"])
def test_what_the_hub_cannot_do_is_refused_by_name(extra: list[str], said: str,
                                                   tmp_path: Path) -> None:
    """Exit 2, one line naming the option and why, before any process."""
    scenario = STATIC
    if extra == ["FAULT"]:  # a scripted kill of the channel
        scenario, extra = write(tmp_path, STATIC.read_text() + (
            '\n[[faults]]\nkind = "kill"\nnode = "channel"\nat_tick = 5\n')), []
    res = subprocess.run([sys.executable, "-m", "auvhunt", "launch", str(scenario), "--hub",
                          "--out", str(tmp_path / "out"), *extra],
                         capture_output=True, text=True, cwd=tmp_path, timeout=60)
    assert res.returncode == 2, res.stderr
    assert said in res.stderr, res.stderr
    assert not (tmp_path / "out" / "nodes.json").exists()


def test_a_node_other_than_the_world_refuses_the_hub(tmp_path: Path) -> None:
    path = write(tmp_path, STATIC.read_text())
    res = subprocess.run([sys.executable, "-m", "auvhunt", "node", "channel", "--hub",
                          "--scenario", str(path), "--run-id", "r"],
                         capture_output=True, text=True, cwd=ROOT, timeout=60)
    assert res.returncode == 2, res.stderr
    assert "--hub: only the world node hosts the hub, not the channel" in res.stderr
