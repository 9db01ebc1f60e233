"""The fleet's node logic without a network: node names, endpoints, the tick
buffer, and the agent's, channel's and recorder's state machines fed samples
as their buses would deliver them (no process, no Zenoh session)."""

from __future__ import annotations

import json
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import msgpack
import numpy as np
import pytest

from auvhunt.channel import make_channel
from auvhunt.fleet.agent_node import AgentMachine
from auvhunt.fleet.channel_node import ChannelMachine, ChannelStep
from auvhunt.fleet.counters import Counters
from auvhunt.fleet.endpoints import parse_endpoint
from auvhunt.fleet.intake import AHEAD, TickBuffer
from auvhunt.fleet.names import NodeName, key_index, parse_alive
from auvhunt.fleet.recorder_node import RecorderMachine
from auvhunt.messages import (
    Abort,
    Command,
    Control,
    End,
    Inbox,
    MessageError,
    Observation,
    Outbox,
    Packet,
    Refuse,
    Rejoin,
    Start,
    Stats,
    TickEntry,
    Truth,
)
from auvhunt.scenarios.schema import Scenario, load
from tests.conftest import STATIC

BASE = "auvhunt/r1"


# -- node names ---------------------------------------------------------------

def test_a_node_name_has_one_spelling_per_use() -> None:
    a, w = NodeName("agent", 3), NodeName("world")
    assert (a.label, a.identity, a.log_file, a.key, a.tag) == (
        "agent 3", "agent-3", "agent3.log", "agent/3", "agent 3")
    assert (w.label, w.identity, w.log_file, w.key, w.tag) == (
        "world", "world", "world.log", "world/0", "world 0")
    assert str(a) == "agent 3" and NodeName.parse("agent 3") == a
    assert NodeName.parse("recorder") == NodeName("recorder", 0)
    with pytest.raises(ValueError):
        NodeName.parse("agent x")
    # ordered as (kind, index): agent 2 before agent 10, channel before world
    assert sorted([NodeName("world"), NodeName("agent", 10), NodeName("agent", 2),
                   NodeName("channel")]) == [NodeName("agent", 2), NodeName("agent", 10),
                                             NodeName("channel"), NodeName("world")]


def test_node_names_from_keys() -> None:
    assert parse_alive(f"{BASE}/alive/agent/4") == NodeName("agent", 4)
    assert parse_alive(f"{BASE}/alive/intruder/0") is None  # not a role of ours
    assert parse_alive(f"{BASE}/alive/agent/x") is None
    assert NodeName.from_key(f"{BASE}/ready/channel/0", "ready") == NodeName("channel")
    assert NodeName.from_key(f"{BASE}/ready/channel", "ready") is None
    assert key_index(f"{BASE}/cmd/7") == 7 and key_index(f"{BASE}/cmd/x") is None


# -- endpoints ----------------------------------------------------------------

@pytest.mark.parametrize(("text", "proto", "host", "port", "bare"), [
    ("tcp/10.0.0.1:7447", "tcp", "10.0.0.1", "7447", "10.0.0.1"),
    ("tls/[::1]:7447?prio=1#iface=eth0", "tls", "[::1]", "7447", "::1"),
    ("tcp/host.example:0#x", "tcp", "host.example", "0", "host.example"),
    ("tcp/HOST", "tcp", "", "HOST", ""),
    ("nothing", "nothing", "", "", ""),
])
def test_the_endpoint_parser(text: str, proto: str, host: str, port: str, bare: str) -> None:
    e = parse_endpoint(text)
    assert (e.proto, e.host, e.port, e.bare_host) == (proto, host, port, bare)
    assert "?" not in e.address and "#" not in e.address


# -- the tick buffer ----------------------------------------------------------

def test_the_tick_buffer_keeps_the_first_of_a_tick() -> None:
    counts = Counters()
    buf: TickBuffer[str] = TickBuffer(counts, "truth", ahead=2)
    assert buf.offer(0, "a") and not buf.offer(0, "b")  # a duplicate: counted, ignored
    assert counts.duplicates == 1 and buf[0] == "a"
    assert buf.offer(2, "c")  # two ticks ahead: waits for its tick
    with pytest.raises(MessageError, match="truth too far ahead"):
        buf.offer(3, "d")  # beyond next + ahead: the caller drops it
    assert buf.take(0) == {0: "a"} and 0 not in buf and buf.next == 1
    assert not buf.offer(0, "late") and counts.duplicates == 2  # old: a duplicate
    assert buf.offer(3, "d")  # the window moved on
    assert buf.take(1) == {} and buf.next == 2 and buf[2] == "c"


def test_the_tick_buffer_by_slot_and_without_counting_old_ones() -> None:
    counts = Counters()
    buf: TickBuffer[str] = TickBuffer(counts, "outbox", count_old=False)
    assert buf.offer(0, "x0", slot=0) and buf.offer(0, "x1", slot=1)
    assert not buf.offer(0, "again", slot=1) and counts.duplicates == 1
    assert buf.held(0) == {0: "x0", 1: "x1"}
    buf.take(0)
    assert not buf.offer(0, "late", slot=2) and counts.duplicates == 1
    assert counts.as_dict() == {"dropped": 0, "duplicates": 1, "foreign_ctl": 0}


# -- helpers ------------------------------------------------------------------

def _scenario(*overrides: str) -> Scenario:
    return load(STATIC, ["fleet.count=4", *overrides])


def _truth(sc: Scenario, tick: int, late_before: list[int] | None = None,
           groups: list[list[int]] | None = None) -> bytes:
    n = sc.fleet.count
    return Truth(tick, tick * sc.run.dt_s, [float(v) for i in range(n) for v in (10.0 * i, 0.0)],
                 [True] * n, late_before or [], groups or []).to_wire()


def _packet(sender: int, seq: int) -> Packet:
    return Packet(sender, seq, 0, (1000 * sender, 0), (0, 0), (0, 0), (0, 0), -1, 0)


def _tx(agent: int, tick: int) -> tuple[str, str, bytes, bool]:
    return ("tx", f"{BASE}/tx/{agent}",
            Outbox(agent, tick, [_packet(agent, tick)]).to_wire(), False)


def _ctl(msg: Control) -> tuple[str, str, bytes, bool]:
    return ("ctl", f"{BASE}/ctl", msg.to_wire(), False)


def _end(final_tick: int, n: int = 4) -> End:
    return End(final_tick, None, 0.0, [], 0, [0] * n, [], {}, 1.0, 2.0, [0] * n, [], {})


class Clock:
    def __init__(self) -> None:
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


def _channel(sc: Scenario, **kw: Any) -> tuple[ChannelMachine, Counters, Clock]:
    counts, clock = Counters(), Clock()
    machine = ChannelMachine(sc, make_channel(sc, np.random.default_rng(0)), counts,
                             clock=clock, **kw)
    return machine, counts, clock


def _senders(ch: ChannelMachine) -> list[list[int]]:
    """The senders of the packets handed to the channel model, per transmit
    call, from now on."""
    calls: list[list[int]] = []
    transmit = ch.channel.transmit

    def spy(t_s: float, packets: list[Packet], *args: Any) -> None:
        calls.append(sorted(p.sender for p in packets))
        transmit(t_s, packets, *args)
    ch.channel.transmit = spy  # type: ignore[method-assign]
    return calls


def _keys(puts: list[tuple[str, bytes]]) -> list[str]:
    return [k for k, _ in puts]


def _chan(step: ChannelStep) -> dict[str, Any]:
    """The one report of the tick a step closed, as ``chan`` carries it."""
    (rep,) = [msgpack.unpackb(r.to_wire()) for r in step.reports]
    return rep


# -- the channel --------------------------------------------------------------

def test_the_channel_closes_a_tick_once_every_agent_sent() -> None:
    sc = _scenario()
    ch, counts, _ = _channel(sc)
    senders = _senders(ch)
    step = ch.on_message("truth", f"{BASE}/truth", _truth(sc, 0), False)
    assert _keys(step.puts) == [f"inbox/{i}" for i in range(4)]  # tick 0's, empty
    for i in range(3):
        assert ch.on_message(*_tx(i, 0)).puts == []
    step = ch.on_message(*_tx(3, 0))
    # the next tick's inboxes (the agents wait for them), and the report
    # (the node publishes it after them)
    assert _keys(step.puts) == [f"inbox/{i}" for i in range(4)] and len(step.reports) == 1
    rep = _chan(step)
    assert rep["tick"] == 0 and senders == [[0, 1, 2, 3]]
    assert ch.tick == 1 and counts.as_dict() == {"dropped": 0, "duplicates": 0,
                                                 "foreign_ctl": 0}
    assert ch.deadline() is None  # lockstep: no deadline


def test_the_channel_counts_a_duplicate_and_drops_a_forgery() -> None:
    sc = _scenario()
    ch, counts, _ = _channel(sc)
    ch.on_message("truth", f"{BASE}/truth", _truth(sc, 0), False)
    assert ch.on_message("truth", f"{BASE}/truth", _truth(sc, 0), False).puts == []
    ch.on_message(*_tx(1, 0))
    ch.on_message(*_tx(1, 0))
    assert counts.duplicates == 2 and counts.dropped == 0
    # agent 2's key, agent 1's outbox: dropped, and agent 2 is still missing
    ch.on_message("tx", f"{BASE}/tx/2", Outbox(1, 0, []).to_wire(), False)
    ch.on_message("truth", f"{BASE}/truth", b"\xc1", False)  # not msgpack
    assert counts.dropped == 2 and ch.tick == 0


def test_the_channel_keeps_a_message_two_ticks_ahead_for_its_tick() -> None:
    sc = _scenario()
    ch, counts, _ = _channel(sc)
    ch.on_message("truth", f"{BASE}/truth", _truth(sc, 0), False)
    for item in (_tx(0, 2), ("truth", f"{BASE}/truth", _truth(sc, 2), False)):
        assert ch.on_message(*item).puts == []  # early: waits
    for tick in (0, 1):
        if tick:
            ch.on_message("truth", f"{BASE}/truth", _truth(sc, tick), False)
        for i in range(4):
            ch.on_message(*_tx(i, tick))
    assert ch.tick == 2
    for i in (1, 2):
        ch.on_message(*_tx(i, 2))
    step = ch.on_message(*_tx(3, 2))  # agent 0's early outbox counted for tick 2
    assert _chan(step)["tick"] == 2 and ch.tick == 3
    assert counts.as_dict()["duplicates"] == 0 and counts.dropped == 0
    # with a window of one tick, two ahead is too far: dropped
    ch2, counts2, _ = _channel(sc, ahead=1)
    ch2.on_message("truth", f"{BASE}/truth", _truth(sc, 0), False)
    ch2.on_message(*_tx(0, 2))
    ch2.on_message("truth", f"{BASE}/truth", _truth(sc, 2), False)
    assert counts2.dropped == 2 and 2 not in ch2.truths


def test_the_channel_closes_without_an_agent_the_world_found_late() -> None:
    sc = _scenario()
    ch, counts, _ = _channel(sc)
    senders = _senders(ch)
    ch.on_message("truth", f"{BASE}/truth", _truth(sc, 0), False)
    for i in range(3):
        ch.on_message(*_tx(i, 0))
    assert ch.tick == 0  # agent 3 missing: lockstep waits
    # the world's next truth says agent 3 was late in tick 0
    step = ch.on_message("truth", f"{BASE}/truth", _truth(sc, 1, late_before=[3]), False)
    assert _chan(step)["tick"] == 0 and ch.tick == 1
    assert senders == [[0, 1, 2]]
    # its outbox of the closed tick comes later: ignored, not a duplicate
    ch.on_message(*_tx(3, 0))
    assert counts.as_dict() == {"dropped": 0, "duplicates": 0, "foreign_ctl": 0}


def test_under_the_realtime_clock_a_late_agent_misses_its_tick() -> None:
    """Tick 0 waits for every agent (the fleet has just started); from tick
    1 on, a tick closes a period after its truth came, without the late."""
    sc = _scenario("run.clock=realtime", "run.realtime_factor=10")
    ch, counts, clock = _channel(sc)
    senders = _senders(ch)
    assert ch.deadline() is None  # not started
    ch.on_message("truth", f"{BASE}/truth", _truth(sc, 0), False)
    assert ch.deadline() is None  # tick 0: no deadline
    for i in range(4):
        ch.on_message(*_tx(i, 0))
    assert ch.tick == 1 and senders == [[0, 1, 2, 3]]
    clock.now += 1.0
    ch.on_message("truth", f"{BASE}/truth", _truth(sc, 1), False)
    assert ch.deadline() == pytest.approx(101.0 + sc.run.dt_s / 10)
    for i in (0, 1, 2):
        clock.now += 0.01
        ch.on_message(*_tx(i, 1))
    clock.now = ch.deadline() or 0.0
    step = ch.on_deadline()
    rep = _chan(step)
    assert rep["tick"] == 1 and senders == [[0, 1, 2, 3], [0, 1, 2]]
    assert rep["telemetry"] == {"tick": 1, "outbox_ms": {"0": 10.0, "1": 20.0, "2": 30.0}}
    assert ch.tick == 2 and ch.deadline() is None  # tick 2's truth is not in yet
    ch.on_message(*_tx(3, 1))
    assert counts.duplicates == 0


def test_the_channel_finishes_the_ticks_before_the_end_then_stops() -> None:
    sc = _scenario()
    ch, _, _ = _channel(sc)
    assert ch.on_message(*_ctl(Start())).ready
    ch.on_message("truth", f"{BASE}/truth", _truth(sc, 0), False)
    # the 'end' overtook tick 0's last outboxes: not finished yet
    step = ch.on_message(*_ctl(_end(1)))
    assert step.end is None and not ch.finished
    for i in range(4):
        ch.on_message(*_tx(i, 0))
    assert ch.finished
    ch2, _, _ = _channel(sc)
    assert ch2.on_message(*_ctl(Abort("x"))).end == Abort("x")


def test_a_lost_agent_gets_no_inbox_and_is_not_waited_for() -> None:
    sc = _scenario()
    ch, _, _ = _channel(sc)
    ch.on_message("alive", f"{BASE}/alive/agent/2", b"", True)
    step = ch.on_message("truth", f"{BASE}/truth", _truth(sc, 0), False)
    assert _keys(step.puts) == ["inbox/0", "inbox/1", "inbox/3"]
    for i in (0, 1, 3):
        ch.on_message(*_tx(i, 0))
    assert ch.tick == 1


def test_a_called_back_agent_gets_its_inboxes_again_from_the_tick_named() -> None:
    sc = _scenario()
    ch, _, _ = _channel(sc)
    ch.on_message("alive", f"{BASE}/alive/agent/2", b"", True)
    ch.on_message("truth", f"{BASE}/truth", _truth(sc, 0), False)
    for i in (0, 1, 3):
        ch.on_message(*_tx(i, 0))
    assert ch.tick == 1
    # called back for tick 1, whose inboxes went out already: an empty one now
    step = ch.on_message(*_ctl(Rejoin(2, 1)))
    assert _keys(step.puts) == ["inbox/2"]
    assert Inbox.from_wire(step.puts[0][1]) == Inbox(2, 1, [])
    step = ch.on_message("truth", f"{BASE}/truth", _truth(sc, 1), False)
    for i in (0, 1, 2, 3):  # active again in tick 1's truth: its packets are waited for
        step = ch.on_message(*_tx(i, 1))
    assert "inbox/2" in _keys(step.puts) and ch.tick == 2


def test_the_world_calls_a_lost_agent_back_and_admits_it_after_its_answer() -> None:
    from auvhunt.fleet.rejoin import CALL_EVERY_S, LEAD_TICKS, Rejoins

    r = Rejoins()
    r.on_back(3)  # never lost: nothing to do
    assert r.calls(5, 0.0) == []
    r.on_lost(3)
    r.on_back(3)
    assert r.calls(10, 100.0) == [Rejoin(3, 10 + LEAD_TICKS)]
    assert r.calls(11, 100.0 + CALL_EVERY_S / 2) == []  # not again so soon
    assert r.calls(12, 100.0 + CALL_EVERY_S) == [Rejoin(3, 12 + LEAD_TICKS)]
    assert not r.answered(2, 12)  # not called
    assert r.answered(3, 12) and r.admit == {3: 12 + LEAD_TICKS}
    assert r.due(13) == [] and r.due(14) == [3] and r.lost == set()
    # an answer long after the tick named: active from the next tick
    r.on_lost(1)
    r.on_back(1)
    r.calls(20, 200.0)
    assert r.answered(1, 40) and r.admit == {1: 41}
    # lost again before it was due: called again only once it is back
    r.on_lost(1)
    assert r.admit == {} and r.calls(50, 300.0) == []
    # an answer with another scenario: refused, and not called again
    r.on_back(1)
    r.calls(60, 400.0)
    r.refuse(1)
    assert r.calls(61, 500.0) == [] and not r.answered(1, 62)


# -- the agent ----------------------------------------------------------------

class FakeBrain:
    def __init__(self) -> None:
        self.steps: list[tuple[int, int]] = []

    def step(self, obs: Observation, packets: list[Packet]) -> tuple[Any, list[Packet]]:
        self.steps.append((obs.tick, len(packets)))
        return SimpleNamespace(accel_mps2=(0.5, -0.5), belief=[[], []]), [
            _packet(obs.agent, obs.tick)]


def _obs(agent: int, tick: int) -> bytes:
    z = np.zeros((0, 2))
    return Observation(agent, tick, float(tick), np.zeros(2), np.zeros(2), z, z,
                       None).to_wire()


def _inbox(agent: int, tick: int, packets: int = 0) -> bytes:
    return Inbox(agent, tick, [_packet(9, s) for s in range(packets)]).to_wire()


def test_the_agent_steps_each_tick_once_in_order() -> None:
    counts, brain = Counters(), FakeBrain()
    agent = AgentMachine(1, brain, counts)  # type: ignore[arg-type]
    assert agent.on_message("obs", _obs(1, 0)).puts == []
    step = agent.on_message("inbox", _inbox(1, 0, packets=2))
    assert _keys(step.puts) == ["tx/1", "cmd/1"]  # the packets first
    cmd = Command.from_wire(step.puts[1][1])
    assert (cmd.agent, cmd.tick, cmd.accel_mps2) == (1, 0, (0.5, -0.5))
    assert Outbox.from_wire(step.puts[0][1]).tick == 0
    # tick 2 complete first (two ahead): waits for tick 1
    agent.on_message("obs", _obs(1, 2))
    assert agent.on_message("inbox", _inbox(1, 2)).puts == []
    agent.on_message("inbox", _inbox(1, 1))
    step = agent.on_message("obs", _obs(1, 1))
    assert [Command.from_wire(p).tick for k, p in step.puts if k == "cmd/1"] == [1, 2]
    assert brain.steps == [(0, 2), (1, 0), (2, 0)]
    # a duplicate of a tick stepped, and one of a tick waiting
    agent.on_message("obs", _obs(1, 1))
    agent.on_message("obs", _obs(1, 3))
    agent.on_message("obs", _obs(1, 3))
    assert counts.duplicates == 2 and counts.dropped == 0


def test_the_agent_drops_what_is_not_its_own_or_too_far_ahead() -> None:
    counts = Counters()
    agent = AgentMachine(1, FakeBrain(), counts)  # type: ignore[arg-type]
    agent.on_message("obs", _obs(2, 0))  # another agent's
    agent.on_message("inbox", b"\x01")  # malformed
    agent.on_message("obs", _obs(1, AHEAD))  # AHEAD past the last stepped (-1): too far
    assert counts.dropped == 3
    assert agent.on_message("obs", _obs(1, AHEAD - 1)).puts == [] and counts.dropped == 3


def test_an_agent_the_world_will_not_take_back_ends_and_the_others_go_on() -> None:
    """The world's 'refuse' of agent 1 (it came back with another scenario)
    ends agent 1 with the world's reason; agent 2 lets it pass, and so do
    the recorder and the channel (it is no end of the run)."""
    refuse = _ctl(Refuse(1, "it runs another scenario than the world: run.seed"))[2]
    one = AgentMachine(1, FakeBrain(), Counters())  # type: ignore[arg-type]
    step = one.on_message("ctl", refuse)
    assert step.end == Refuse(1, "it runs another scenario than the world: run.seed")
    two = AgentMachine(2, FakeBrain(), Counters())  # type: ignore[arg-type]
    assert two.on_message("ctl", refuse).end is None
    sc = _scenario()
    rec = RecorderMachine(sc, Counters())
    rec.on_message("ctl", refuse)
    assert rec.end is None
    ch, counts, _ = _channel(sc)
    assert ch.on_message(*_ctl(Refuse(1, "another scenario"))).end is None
    assert counts.dropped == 0


def test_a_called_back_agent_takes_up_the_ticks_at_the_first_after_its_gap() -> None:
    """Agent 1 stepped ticks 0-1, was lost, and is called back: it answers,
    drops what it held, and steps tick 40, the first observation after the
    gap (tick 2's inbox, the channel's before the loss, is dropped
    uncounted). A restarted agent (nothing stepped) does the same."""
    counts, brain = Counters(), FakeBrain()
    agent = AgentMachine(1, brain, counts)  # type: ignore[arg-type]
    for t in (0, 1):
        agent.on_message("obs", _obs(1, t))
        agent.on_message("inbox", _inbox(1, t))
    agent.on_message("inbox", _inbox(1, 2))
    # without a call back a gap is waited out (observations come in order)
    assert agent.on_message("obs", _obs(1, 39)).puts == [] and agent.done == 1
    step = agent.on_message("ctl", _ctl(Rejoin(1, 38))[2])
    assert step.ready and step.events and agent.on_message("ctl", _ctl(Rejoin(2, 38))[2]
                                                         ).events == []
    agent.on_message("inbox", _inbox(1, 40))
    step = agent.on_message("obs", _obs(1, 40))
    assert [Command.from_wire(p).tick for k, p in step.puts if k == "cmd/1"] == [40]
    step = agent.on_message("inbox", _inbox(1, 41))
    assert agent.on_message("obs", _obs(1, 41)).puts and agent.done == 41
    assert brain.steps == [(0, 0), (1, 0), (40, 0), (41, 0)]
    assert counts.dropped == counts.duplicates == 0
    fresh = AgentMachine(2, FakeBrain(), Counters())  # type: ignore[arg-type]
    assert fresh.on_message("ctl", _ctl(Rejoin(2, 70))[2]).ready
    fresh.on_message("inbox", _inbox(2, 72))
    assert fresh.on_message("obs", _obs(2, 72)).puts and fresh.done == 72


def test_the_agent_answers_start_and_ends_on_end_or_abort() -> None:
    agent = AgentMachine(0, FakeBrain(), Counters())  # type: ignore[arg-type]
    assert agent.on_message("ctl", _ctl(Start())[2]).ready
    assert agent.on_message("ctl", _ctl(_end(3))[2]).end == _end(3)
    assert agent.on_message("ctl", _ctl(Abort("r"))[2]).end == Abort("r")
    other = msgpack.packb({"type": "other"})
    assert agent.on_message("ctl", other).end is None and agent.counts.dropped == 1


# -- the recorder -------------------------------------------------------------

def _entry(sc: Scenario, tick: int, final: bool = False) -> bytes:
    n, m = sc.fleet.count, len(sc.obstacles)
    return TickEntry(tick, float(tick), [0.0] * (2 * n), [0.0] * (2 * n), [0.0, 0.0],
                     [0.0, 0.0], [0.0] * (2 * m), None if final else [0.0] * (2 * n), [], [],
                     [], [[[], []]] * n, [True] * n, [], final).to_wire()


def _report(tick: int) -> bytes:
    return msgpack.packb({"tick": tick,
                          "fates": {"times": [0.0, 0.1], "rows": [[0, tick, 1, 0, 0, 1]]},
                          "sent": [[0, tick, 0.0, 0.1, 40]], "mac_dropped": [],
                          "telemetry": None})


def _stats(role: str, index: int, dropped: int = 0) -> bytes:
    return Stats(role, index, dropped, 0, 0, "h", []).to_wire()


def test_the_recorder_writes_each_tick_once_both_parts_are_in() -> None:
    sc = _scenario()
    counts = Counters()
    rec = RecorderMachine(sc, counts)
    assert rec.on_message("rec", _entry(sc, 0)).entries == []
    step = rec.on_message("chan", _report(0))
    (entry,) = step.entries
    assert entry["tick"] == 0 and entry["fates"] == {"times": [0.0, 0.1],
                                                     "rows": [[0, 0, 1, 0, 0, 1]]}
    assert "final" not in entry
    # two ahead waits; a duplicate is counted
    rec.on_message("rec", _entry(sc, 2, final=True))
    rec.on_message("rec", _entry(sc, 2, final=True))
    rec.on_message("chan", _report(0))  # of a tick written: a duplicate too
    assert counts.duplicates == 2
    rec.on_message("chan", _report(1))
    step = rec.on_message("rec", _entry(sc, 1))
    assert [e["tick"] for e in step.entries] == [1, 2]  # the final needs no report
    assert rec.wrote_final and not rec.finished  # no 'end' yet
    rec.on_message("rec", b"\x92\x01")  # not a map: dropped
    assert counts.dropped == 1


def test_the_recorders_end_waits_for_the_final_entry_then_the_footer() -> None:
    sc = _scenario()
    counts = Counters()
    rec = RecorderMachine(sc, counts)
    rec.on_message("ctl", _ctl(_end(0))[2])
    assert not rec.finished  # the 'end' overtook the final entry
    rec.on_message("stats", _stats("agent", 1, dropped=2))
    rec.on_stats(msgpack.packb({"role": "agent"}))  # malformed: counted
    step = rec.on_message("rec", _entry(sc, 0, final=True))
    assert [e["tick"] for e in step.entries] == [0] and rec.finished
    rec.on_stats(_stats("world", 0))
    foot = rec.footer(NodeName("recorder"), "here")["footer"]
    assert foot["type"] == "end" and foot["final_tick"] == 0
    assert foot["dropped"] == {"agent/1": 2, "recorder/0": 1, "world/0": 0}
    assert foot["host"] == {"agent/1": "h", "recorder/0": "here", "world/0": "h"}
    rec2 = RecorderMachine(sc, Counters())
    rec2.on_message("ctl", _ctl(Abort("r"))[2])
    assert rec2.finished  # an abort ends at once


def test_the_recorders_telemetry_lines() -> None:
    """The world's and the channel's telemetry ride in their tick's ``rec``
    and ``chan``: one line each for ``telemetry.jsonl``, none for a second
    copy of the tick or for the final entry (nil); a malformed one drops
    its message, named."""
    sc = _scenario()
    rec = RecorderMachine(sc, Counters())
    chan = msgpack.unpackb(_report(0))
    step = rec.on_message("chan", msgpack.packb(
        {**chan, "telemetry": {"tick": 0, "outbox_ms": {"1": 2.5}}}))
    assert step.telemetry == ['{"tick": 0, "outbox_ms": {"1": 2.5}, "from": "channel"}\n']
    entry = msgpack.unpackb(_entry(sc, 0))
    line = {"tick": 0, "tick_ms": 1.5, "arrival_ms": {"0": 1.0}, "late": [], "active":
            [True] * sc.fleet.count}
    step = rec.on_message("rec", msgpack.packb({**entry, "telemetry": line}))
    assert [json.loads(t) for t in step.telemetry] == [{**line, "from": "world"}]
    assert len(step.entries) == 1 and "telemetry" not in step.entries[0]
    again = rec.on_message("rec", msgpack.packb({**entry, "telemetry": line}))
    assert again.telemetry == [] and rec.counts.duplicates == 1
    bad = rec.on_message("chan", msgpack.packb(
        {**msgpack.unpackb(_report(1)), "telemetry": {"tick": 1, "outbox_ms": {"1": "x"}}}))
    assert bad.telemetry == [] and rec.counts.dropped == 1
    assert rec.on_message("rec", _entry(sc, 1, final=True)).telemetry == []
    assert rec.on_message("ctl", _ctl(Start())[2]).ready



def test_a_lockstep_stall_names_only_the_agents_that_came_in_its_second_half() -> None:
    """Ticks of 1 ms, then one of 4 s in which agents 0-3 came within 20 ms
    (a few normal ticks: the world's own hiccup, not theirs) and agents 4-7
    at 3.9 s: the stall names agents 4-7 only."""
    from auvhunt.fleet.telemetry import Telemetry

    tel = Telemetry(realtime=False)
    for t in range(10):
        tel.observe(t, 0.001, {a: 0.5 for a in range(8)}, [])
    tel.observe(10, 4.0, {**{a: 20.0 for a in range(4)}, **{a: 3900.0 for a in range(4, 8)}},
                [])
    tel.observe(11, 0.001, {a: 0.5 for a in range(8)}, [])
    (stall,) = tel.summary()["events"]
    assert stall["waited_for"] == ["agent 4", "agent 5", "agent 6", "agent 7"], stall


def test_the_fleets_signature_is_hmac_sha256() -> None:
    """'ctl' and commands are signed with HMAC-SHA256, as docs/distributed.md
    says: RFC 4231's test case 2 (key "Jefe"), so that a node written in
    another language can check them."""
    from auvhunt.fleet.keys import ctl_mac, signed
    mac = ctl_mac(b"Jefe", b"what do ya want for nothing?")
    assert mac.hex() == ("5bdcc146bf60754e6a042426089575c7"
                         "5a003f089d2739839dec58b964ec3843")
    assert signed(b"Jefe", b"what do ya want for nothing?", mac)
    assert not signed(b"Jefe", b"what do ya want for nothing!", mac)


def test_the_world_believes_no_command_of_an_agent_before_its_key() -> None:
    """A peer that puts agent 3's command before agent 3's 'ready' reached
    the world (a stolen certificate, a race at the start) is refused there;
    once the key is pinned only its signature counts; other nodes pin
    nothing and pass every command on to their own checks."""
    from auvhunt.fleet.auth import CommandAuth
    from auvhunt.fleet.keys import ctl_mac
    key = bytes(range(16))
    cmd = Command(3, 0, (9.0, 9.0), 0.0, [[], []]).to_wire()
    world = CommandAuth(secure=True, pins=True)
    assert not world.admits("auvhunt/r/cmd/3", cmd, None)
    assert world.pin(NodeName("agent", 0), key.hex())
    assert not world.admits("auvhunt/r/cmd/3", cmd, None)  # agent 3 still without a key
    assert world.pin(NodeName("agent", 3), key.hex())
    def mark(raw: bytes) -> SimpleNamespace:  # a sample's attachment
        return SimpleNamespace(to_bytes=lambda: raw)
    assert not world.admits("auvhunt/r/cmd/3", cmd, mark(b"intruder"))
    assert world.admits("auvhunt/r/cmd/3", cmd, mark(ctl_mac(key, cmd)))
    assert world.impostor_counts(4) == [0, 0, 0, 1]
    world.release(3)  # lost: what it still sends is the intake's to count as stale
    assert world.admits("auvhunt/r/cmd/3", cmd, None)
    other = CommandAuth(secure=True)
    assert other.admits("auvhunt/r/cmd/3", cmd, None)


def test_a_profiled_node_leaves_its_profile_and_cpu_seconds(tmp_path: Path) -> None:
    """``AUVHUNT_PROFILE=DIR`` (benchmarks/fleet_profile.py): the node's role
    runs under cProfile and leaves DIR/agent3.prof, readable by pstats, and
    DIR/agent3.json with its CPU and wall seconds; its exit code is kept."""
    import json
    import pstats

    from auvhunt.fleet.nodes import _profiled

    def role() -> int:
        return sum(i * i for i in range(200_000)) % 7 + 2

    rc = _profiled(tmp_path / "p", NodeName("agent", 3), role)
    assert rc == sum(i * i for i in range(200_000)) % 7 + 2
    row = json.loads((tmp_path / "p" / "agent3.json").read_text())
    assert row["node"] == "agent 3" and row["user_s"] > 0 and row["wall_s"] > 0
    names = {f[2] for f in pstats.Stats(str(tmp_path / "p" / "agent3.prof")).stats}
    assert "role" in names


def test_agents_are_grouped_into_processes_by_runs_of_consecutive_ids() -> None:
    """``--agents-per-process K``: up to K consecutive agents per process,
    every other node alone; a part with a gap in its ids splits there."""
    from auvhunt.fleet.names import agent_groups, all_nodes_of

    head = [("world", 0, None), ("channel", 0, None), ("recorder", 0, None)]
    assert agent_groups(all_nodes_of(10), 4) == head + [
        ("agent", 0, 3), ("agent", 4, 7), ("agent", 8, 9)]
    assert agent_groups(all_nodes_of(3), 1) == head + [("agent", i, None) for i in range(3)]
    part = [("agent", 2), ("agent", 3), ("agent", 5), ("agent", 6), ("agent", 7)]
    assert agent_groups(part, 2) == [("agent", 2, 3), ("agent", 5, 6), ("agent", 7, 7)]
    assert agent_groups([*part, ("viewer", 0)], 8)[-1] == ("viewer", 0, None)


def test_a_process_of_agents_exits_1_when_any_of_them_was_refused_or_aborted() -> None:
    """The exit code of a process of several agents: 0 only when the world
    ended the run for all; 1 when it refused any (each reason said)."""
    from auvhunt.fleet.agent_node import _exit_code

    class Quiet:
        def aborted(self, msg: Abort) -> int:
            return 1

    bus = Quiet()
    assert _exit_code(bus, {0: _end(3), 1: _end(3)}) == 0  # type: ignore[arg-type]
    assert _exit_code(bus, {0: _end(3), 1: Refuse(1, "another scenario")}) == 1  # type: ignore[arg-type]
    assert _exit_code(bus, {0: Abort("stop"), 1: _end(3)}) == 1  # type: ignore[arg-type]


# -- batches: the agents of one process (--agents-per-process) ---------------

def test_a_processes_messages_go_as_one_batch_and_come_back_as_its_agents_samples() -> None:
    from auvhunt.fleet.batching import gathered, split
    puts = [(f"{kind}/{i}", bytes([i, j])) for i in range(4)
            for j, kind in enumerate(("cmd", "tx"))] + [("chan", b"c")]
    signs = {"cmd/0": b"s0", "cmd/1": b"s1"}
    out = gathered(puts, [(0, 1)], lambda key, _: signs.get(key))
    assert _keys(out) == ["cmd/0-1", "tx/0-1", "cmd/2", "tx/2", "cmd/3", "tx/3", "chan"]
    marks: list[tuple[str, bytes, bytes | None]] = []

    def admits(key: str, payload: bytes, mark: bytes | None) -> bool:
        marks.append((key, payload, mark))
        return True

    back = split(("cmd", f"{BASE}/{out[0][0]}", out[0][1], False), Counters(), admits)
    assert back == [("cmd", f"{BASE}/cmd/0", bytes([0, 0]), False),
                    ("cmd", f"{BASE}/cmd/1", bytes([1, 0]), False)]
    assert [m[2] for m in marks] == [b"s0", b"s1"]  # each part signed as alone
    assert gathered(puts, [], lambda k, p: None) == puts  # no group: as they were


def test_a_batch_part_of_another_agent_or_not_signed_by_its_agent_is_refused() -> None:
    from auvhunt.fleet.auth import CommandAuth
    from auvhunt.fleet.batching import split
    from auvhunt.fleet.keys import ctl_mac
    from auvhunt.messages.batch import batch_wire
    counts = Counters()
    stray = batch_wire([(0, b"a", None), (5, b"b", None)])
    assert split(("tx", f"{BASE}/tx/0-1", stray, False), counts, lambda *a: True) == []
    assert counts.dropped == 1
    assert split(("tx", f"{BASE}/tx/0-1", b"\xc1", False), counts, lambda *a: True) == []
    assert counts.dropped == 2
    auth = CommandAuth(secure=False, pins=True)
    keys = {i: bytes([i]) * 16 for i in (0, 1)}
    for i, key in keys.items():
        assert auth.pin(NodeName("agent", i), key.hex())
    forged = batch_wire([(0, b"go", ctl_mac(keys[0], b"go")),
                         (1, b"go", ctl_mac(keys[0], b"go"))])  # agent 1's under 0's key
    got = split(("cmd", f"{BASE}/cmd/0-1", forged, False), counts, auth.admits)
    assert [key_index(g[1]) for g in got] == [0]
    assert auth.impostor_counts(2) == [0, 1]


def test_a_processes_whole_tick_goes_as_one_message_and_comes_back_as_its_samples() -> None:
    """``in`` and ``out`` (the hub, messages/batch.py): a group's messages of
    every kind as one, a batch per kind; taken apart into the agents' own
    samples, each tagged by its kind, a command's signature checked."""
    from auvhunt.fleet.batching import gathered, split
    puts = [(f"{kind}/{i}", bytes([i, j])) for i in range(3)
            for j, kind in enumerate(("tx", "cmd"))]
    out = gathered(puts, [(0, 1)], lambda key, _: b"s" if key.startswith("cmd") else None,
                   mixed="out")
    assert _keys(out) == ["out/0-1", "tx/2", "cmd/2"]
    marks: list[str] = []

    def admits(key: str, payload: bytes, mark: bytes | None) -> bool:
        marks.append(key)
        return mark == b"s"

    back = split(("out", f"{BASE}/{out[0][0]}", out[0][1], False), Counters(), admits)
    assert back == [("tx", f"{BASE}/tx/0", bytes([0, 0]), False),
                    ("tx", f"{BASE}/tx/1", bytes([1, 0]), False),
                    ("cmd", f"{BASE}/cmd/0", bytes([0, 1]), False),
                    ("cmd", f"{BASE}/cmd/1", bytes([1, 1]), False)]
    assert marks == [f"{BASE}/cmd/0", f"{BASE}/cmd/1"]


def test_an_in_or_out_message_with_a_kind_it_does_not_carry_is_refused() -> None:
    from auvhunt.fleet.batching import split
    from auvhunt.messages.batch import mixed_wire
    counts = Counters()
    wrong = mixed_wire([("cmd", [(0, b"go", None)])])  # a command on the world's 'in'
    assert split(("in", f"{BASE}/in/0-1", wrong, False), counts, lambda *a: True) == []
    stray = mixed_wire([("obs", [(4, b"o", None)])])  # an agent outside 0-1
    assert split(("in", f"{BASE}/in/0-1", stray, False), counts, lambda *a: True) == []
    assert split(("out", f"{BASE}/out/0-1", b"\x93", False), counts, lambda *a: True) == []
    assert counts.dropped == 3


def test_the_channel_batches_the_inboxes_of_the_processes_the_truth_lists() -> None:
    # tick k+1's inboxes go out as tick k closes, batched as tick k's truth says
    sc = _scenario()
    ch, _, _ = _channel(sc)
    step = ch.on_message("truth", f"{BASE}/truth", _truth(sc, 0, groups=[[0, 1]]), False)
    assert ch.groups == [(0, 1)] and _keys(step.puts) == [f"inbox/{i}" for i in range(4)]
    ch.on_message("truth", f"{BASE}/truth", _truth(sc, 1, groups=[[0, 1], [2, 3]]), False)
    for i in range(4):
        ch.on_message(*_tx(i, 0))
    assert ch.tick == 1 and ch.groups == [(0, 1)]
    ch.on_message("truth", f"{BASE}/truth", _truth(sc, 2), False)
    for i in range(4):
        ch.on_message(*_tx(i, 1))
    assert ch.tick == 2 and ch.groups == [(0, 1), (2, 3)]
    ch.on_message(*_ctl(Rejoin(3, 2)))  # maybe started anew alone: its own keys
    assert ch.groups == [(0, 1)]
    for i in range(4):
        ch.on_message(*_tx(i, 2))
    assert ch.tick == 3 and ch.groups == []  # tick 2's truth lists none


def test_the_world_lists_a_process_once_every_agent_of_it_answered_from_it() -> None:
    from auvhunt.fleet.telemetry import Telemetry
    from auvhunt.fleet.world_node import Intake
    intake = Intake(4, Telemetry(False))
    intake.groups = {0: (0, 1), 1: (0, 1), 2: (2, 3)}
    assert intake.batches(4) == [(0, 1)]
    intake.groups[3] = (2, 3)
    assert intake.batches(4) == [(0, 1), (2, 3)]
