"""The fleet's node logic without a network: node names, endpoints, the tick
buffer, and the channel's state machine fed samples as its bus would deliver
them (no process, no Zenoh session). The agent's and the recorder's machines:
tests/test_fleet_machines_agents.py, tests/test_fleet_machines_record.py."""

from __future__ import annotations

import pytest

from auvhunt.fleet.counters import Counters
from auvhunt.fleet.endpoints import parse_endpoint
from auvhunt.fleet.intake import TickBuffer
from auvhunt.fleet.names import NodeName, key_index, parse_alive
from auvhunt.messages import Abort, Inbox, MessageError, Outbox, Rejoin, Start
from tests.machines import (
    BASE,
    _chan,
    _channel,
    _ctl,
    _end,
    _keys,
    _scenario,
    _senders,
    _truth,
    _tx,
)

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

def test_a_listener_that_cannot_bind_is_named_in_tcp_and_in_tls() -> None:
    """Zenoh words a taken port otherwise for TLS; both give the same line
    (the TLS text as zenoh-python 1.x gave it on 2026-12-25)."""
    from auvhunt.fleet.options import open_failure

    tls = ("Can not create a new TLS listener on 127.0.0.1:17999: 127.0.0.1:17999: Address "
           "already in use (os error 98)")
    assert open_failure(tls) == ("cannot listen on tls/127.0.0.1:17999: Address already in "
                                 "use (another process listens there already)")
    assert open_failure("nothing we know").startswith("cannot open the Zenoh session: ")


def test_a_missing_node_in_secure_mode_points_to_the_access_rules_too() -> None:
    """A node whose new certificate (auvhunt certs --revoke) this host's
    names.json does not name is kept out by the rules, never seen: the
    start timeout names it, and in secure mode names.json as a cause."""
    from auvhunt.fleet.handshake import _start_failure

    want = {NodeName("agent", 3), NodeName("channel")}
    seen = {NodeName("channel")}
    assert _start_failure(want, seen, seen) == "missing agent 3"
    assert _start_failure(want, seen, seen, secure=True) == (
        "missing agent 3; in secure mode also a certificate that this host's names.json does "
        "not name (after auvhunt certs --revoke, copy names.json to every host)")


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
    """Ticks 0 and 1 wait for every agent (the fleet has just started, and
    tick 1's inboxes are the first with packets); from tick 2 on, a tick
    closes a period after its truth came, without the late."""
    sc = _scenario("run.clock=realtime", "run.realtime_factor=10")
    ch, counts, clock = _channel(sc)
    senders = _senders(ch)
    assert ch.deadline() is None  # not started
    for tick in (0, 1):
        ch.on_message("truth", f"{BASE}/truth", _truth(sc, tick), False)
        assert ch.deadline() is None  # a start-up tick: no deadline
        clock.now += 1.0  # however long its agents take
        for i in range(4):
            ch.on_message(*_tx(i, tick))
        assert ch.tick == tick + 1
    assert senders == [[0, 1, 2, 3]] * 2
    ch.on_message("truth", f"{BASE}/truth", _truth(sc, 2), False)
    assert ch.deadline() == pytest.approx(102.0 + sc.run.dt_s / 10)
    for i in (0, 1, 2):
        clock.now += 0.01
        ch.on_message(*_tx(i, 2))
    clock.now = ch.deadline() or 0.0
    step = ch.on_deadline()
    rep = _chan(step)
    assert rep["tick"] == 2 and senders == [[0, 1, 2, 3]] * 2 + [[0, 1, 2]]
    assert rep["telemetry"] == {"tick": 2, "outbox_ms": {"0": 10.0, "1": 20.0, "2": 30.0}}
    assert ch.tick == 3 and ch.deadline() is None  # tick 3's truth is not in yet
    ch.on_message(*_tx(3, 2))
    assert counts.duplicates == 0


def test_the_realtime_clock_waits_for_everyone_in_its_start_up_ticks(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """Ticks 0 and 1 have no deadline; a start-up tick that ran long moves
    the schedule after it back by as much; tick 2 on is due a period after
    it is scheduled to start (at least half a period after the world is
    ready), as the world's clock keeps it."""
    from auvhunt.engine import tick as engine_tick

    now = [100.0]
    monkeypatch.setattr(engine_tick.time, "monotonic", lambda: now[0])
    clock = engine_tick.Realtime(0.1)
    paused: list[float] = []
    clock.pause = lambda at: (paused.append(at), now.__setitem__(0, max(now[0], at)))
    clock.start()
    clock.wait_for(0)
    assert clock.deadline(0) is None and paused == [100.0]
    now[0] = 100.35  # tick 0 took 0.35 s: tick 1 starts now, not at 100.1
    clock.wait_for(1)
    assert clock.deadline(1) is None and paused[-1] == pytest.approx(100.35)
    now[0] = 100.40  # tick 1 on time: tick 2 at 100.45, due at 100.55
    clock.wait_for(2)
    assert paused[-1] == pytest.approx(100.45)
    assert clock.deadline(2) == pytest.approx(100.55)
    now[0] = 101.0  # tick 2 ran long: tick 3 is due half a period from now
    clock.wait_for(3)
    assert paused[-1] == pytest.approx(100.55)  # no wait: behind its schedule
    assert clock.deadline(3) == pytest.approx(101.05)
    assert engine_tick.Lockstep().deadline(1) is None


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
    assert step.puts[0][1] == Inbox(2, 1, [])  # a message: the bus encodes it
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




def test_a_host_is_named_by_its_address_towards_the_world_or_its_name() -> None:
    """by_host's key: the address a node reaches the world from; the host
    name where that says nothing (every interface, loopback), so that a
    world listening on 0.0.0.0 and the nodes of its machine on 127.0.0.1
    are one host."""
    import socket

    from auvhunt.fleet.endpoints import host_towards

    name = socket.gethostname()
    assert host_towards(["tcp/127.0.0.1:7447"]) == host_towards(["tcp/0.0.0.0:7447"]) == name
    assert host_towards([]) == name
    # a documentation address: the route's source address (no packet sent),
    # or the name on a machine with no route there; never a loopback one
    assert not host_towards(["tcp/192.0.2.7:7447"]).startswith("127.")


def test_a_part_names_the_scripted_faults_that_another_parts_launcher_ran() -> None:
    """metrics.json of a part with the recorder but not the nodes a kill or
    pause acts on, nor the world (whose launcher cuts links), says where
    those faults are instead of an empty list claiming none happened."""
    import auvhunt as ah
    from auvhunt.api.outcome import faults_elsewhere
    from tests.conftest import ROOT

    sc = ah.load(ROOT / "scenarios" / "deploy_faults.toml", [
        'faults=[{kind="kill", node="agent 3", at_tick=30}, {kind="cut", netns="host2", '
        'device="eth0", at_tick=30, duration_s=2.0}]'])
    here = {"channel": 1, "recorder": 2, **{f"agent {i}": 3 + i for i in range(4)}}
    assert faults_elsewhere(sc, here) == [
        "cut of host2 eth0 at tick 30: by the launcher of the part that runs the world, "
        "in its faults.json"]
    assert faults_elsewhere(sc, {"recorder": 2, "agent 4": 9}) == [
        "kill of agent 3 at tick 30: by the launcher of the part that runs agent 3, in its "
        "faults.json",
        "cut of host2 eth0 at tick 30: by the launcher of the part that runs the world, "
        "in its faults.json"]
    assert faults_elsewhere(sc, {**here, "world": 0}) == []
