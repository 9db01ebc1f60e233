"""The agent's state machine fed samples as its bus would deliver them, the
agents of one process (``--agents-per-process``): their grouping, exit code
and batches (no process, no Zenoh session)."""

from __future__ import annotations

import msgpack
import numpy as np
import pytest

from auvhunt.fleet.agent_node import AgentMachine
from auvhunt.fleet.auth import CommandAuth
from auvhunt.fleet.counters import Counters
from auvhunt.fleet.intake import AHEAD
from auvhunt.fleet.keys import ctl_mac
from auvhunt.fleet.names import NodeName, key_index
from auvhunt.fleet.recorder_node import RecorderMachine
from auvhunt.messages import (
    Abort,
    Command,
    Contacts,
    Inbox,
    Observation,
    Outbox,
    Refuse,
    Rejoin,
    Start,
    TargetFix,
)
from tests.machines import (
    BASE,
    FakeBrain,
    _channel,
    _ctl,
    _end,
    _inbox,
    _keys,
    _obs,
    _packet,
    _scenario,
    _truth,
    _tx,
)

# -- the agent ----------------------------------------------------------------

def test_the_agent_steps_each_tick_once_in_order() -> None:
    counts, brain = Counters(), FakeBrain()
    agent = AgentMachine(1, brain, counts)  # type: ignore[arg-type]
    assert agent.on_message("obs", _obs(1, 0)).puts == []
    step = agent.on_message("inbox", _inbox(1, 0, packets=2))
    assert _keys(step.puts) == ["tx/1", "cmd/1"]  # the packets first
    cmd, out = step.puts[1][1], step.puts[0][1]  # messages: the bus encodes them
    assert isinstance(cmd, Command) and isinstance(out, Outbox)
    assert (cmd.agent, cmd.tick, cmd.accel_mps2) == (1, 0, (0.5, -0.5))
    assert out.tick == 0 and Outbox.from_wire(out.to_wire()) == out
    # tick 2 complete first (two ahead): waits for tick 1
    agent.on_message("obs", _obs(1, 2))
    assert agent.on_message("inbox", _inbox(1, 2)).puts == []
    agent.on_message("inbox", _inbox(1, 1))
    step = agent.on_message("obs", _obs(1, 1))
    assert [p.tick for k, p in step.puts if k == "cmd/1"] == [1, 2]  # type: ignore[union-attr]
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
    assert [p.tick for k, p in step.puts if k == "cmd/1"] == [40]  # type: ignore[union-attr]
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


def _observation(agent: int, tick: int, obstacles: int, target: bool,
                 contacts: bool) -> Observation:
    g = np.random.default_rng(agent)
    o = g.normal(size=(obstacles, 2))
    fix = TargetFix(g.normal(size=2), g.normal(size=2), 1.5, 0.25) if target else None
    return Observation(agent, tick, 0.5 * tick, g.normal(size=2), g.normal(size=2), o, -o,
                       fix, Contacts([(1.0, 2.0, 0.5, -0.5, 0.4)]) if contacts else None)


def test_a_processes_in_goes_as_columns_and_comes_back_as_its_agents_messages() -> None:
    """``in`` (the hub, messages/columns.py): the observations and inboxes of
    a group as one message, each packet once; taken apart into the agents'
    own samples, decoded, equal to what was put."""
    from auvhunt.fleet.batching import gathered, split
    shared, own = _packet(5, 1), _packet(6, 2)
    obs = [_observation(0, 3, 2, True, False), _observation(1, 3, 0, False, True),
           _observation(2, 3, 1, True, True)]
    boxes = [Inbox(0, 3, [shared, own]), Inbox(1, 3, [shared]), Inbox(1, 2, []),
             Inbox(2, 3, [own])]
    puts = [*[(f"obs/{o.agent}", o) for o in obs], *[(f"inbox/{b.agent}", b) for b in boxes]]
    out = gathered(puts, [(0, 1)], lambda key, _: None, mixed="in")
    assert _keys(out) == ["in/0-1", "obs/2", "inbox/2"]
    assert Observation.from_wire(out[1][1]) == obs[2]  # the others' own keys, as bytes
    back = split(("in", f"{BASE}/in/0-1", out[0][1], False), Counters(), lambda *a: True)
    assert [(t, k) for t, k, _, _ in back] == [
        ("obs", f"{BASE}/obs/0"), ("obs", f"{BASE}/obs/1"),
        ("inbox", f"{BASE}/inbox/0"), ("inbox", f"{BASE}/inbox/1"), ("inbox", f"{BASE}/inbox/1")]
    assert [m for _, _, m, _ in back] == [obs[0], obs[1], *boxes[:3]]
    assert back[2][2].packets[0] is back[3][2].packets[0]  # decoded once for both
    # what the agents step on is what the per-agent message gives
    for o in (m for t, _, m, _ in back if t == "obs"):
        ref = Observation.from_wire(o.to_wire())
        assert (o.obstacles_m.shape, o.t_s, type(o.t_s)) == (ref.obstacles_m.shape, ref.t_s,
                                                               float)


def test_a_processes_out_carries_a_signature_of_each_command_over_the_whole() -> None:
    from auvhunt.fleet.batching import gathered, split
    cmds = [Command(i, 4, (0.5 * i, -0.25), 0.001, [[[1 - i, 1.0, 2.0]], [3.0, 4.0]])
            for i in (0, 1)]
    puts = [(k, m) for i in (0, 1) for k, m in ((f"tx/{i}", Outbox(i, 4, [_packet(i, 4)])),
                                                (f"cmd/{i}", cmds[i]))]
    keys = {f"cmd/{i}": bytes([i + 1]) * 16 for i in (0, 1)}
    out = gathered(puts, [(0, 1)], lambda key, body: ctl_mac(keys[key], body), mixed="out")
    assert _keys(out) == ["out/0-1"]
    auth = CommandAuth(secure=False, pins=True)
    for i in (0, 1):
        assert auth.pin(NodeName("agent", i), keys[f"cmd/{i}"].hex())
    back = split(("out", f"{BASE}/out/0-1", out[0][1], False), Counters(), auth.admits, 4)
    assert [(t, m) for t, _, m, _ in back] == [("tx", Outbox(0, 4, [_packet(0, 4)])),
                                               ("tx", Outbox(1, 4, [_packet(1, 4)])),
                                               ("cmd", cmds[0]), ("cmd", cmds[1])]
    # the body changed (one command's acceleration): neither signature holds
    body, signs = msgpack.unpackb(out[0][1])
    fields = msgpack.unpackb(body)
    fields[3][0] = 9.0
    forged = msgpack.packb([msgpack.packb(fields), signs])
    back = split(("out", f"{BASE}/out/0-1", forged, False), Counters(), auth.admits, 4)
    assert [t for t, *_ in back] == ["tx", "tx"] and auth.impostor_counts(2) == [1, 1]


def test_a_forged_out_of_many_commands_costs_one_check_per_agent() -> None:
    """A peer's ``out`` of thousands of commands of one agent: each agent's
    signature is checked once, over the body's digest (not once per command
    over the whole body), and none of them is taken."""
    from auvhunt.fleet.batching import split
    from auvhunt.messages.columns import digest, out_wire
    cmds = [Command(0, t, (0.0, 0.0)) for t in range(5000)]
    data = out_wire([], cmds, lambda *_: b"forged")
    checked: list[tuple[str, bytes]] = []

    def admits(key: str, mark: bytes, sign: bytes | None) -> bool:
        checked.append((key, mark))
        return False

    assert split(("out", f"{BASE}/out/0-1", data, False), Counters(), admits, 8) == []
    body = msgpack.unpackb(data)[0]
    assert checked == [(f"{BASE}/cmd/0", digest(body))]


def test_an_agent_beyond_the_fleet_is_refused_whatever_the_key_range() -> None:
    from auvhunt.messages import MessageError
    from auvhunt.messages.columns import out_from_wire, out_wire
    data = out_wire([], [Command(9, 0, (0.0, 0.0))], lambda *_: None)
    assert out_from_wire(data, 8, 9)[1][0][1].agent == 9  # no fleet size: the key's range
    with pytest.raises(MessageError):
        out_from_wire(data, 8, 9, n_agents=9)


def test_an_in_or_out_message_that_is_malformed_is_refused_whole() -> None:
    """Each of these is dropped and counted, nothing of it delivered."""
    from auvhunt.fleet.batching import gathered, split
    from auvhunt.messages.columns import in_wire
    counts = Counters()
    good = msgpack.unpackb(in_wire([_observation(0, 1, 1, True, True)],
                                   [Inbox(0, 1, [_packet(3, 1)])]))

    def bent(at: int, value: object) -> bytes:
        raw = [list(c) if isinstance(c, list) else c for c in good]
        raw[at] = value
        return msgpack.packb(raw)

    bad = [
        bent(0, [4]),  # an agent outside 0-1
        bent(0, [True]),  # a bool is no agent
        bent(3, [float("nan"), 0.0]),  # a position that is not finite
        bent(5, [2]),  # more obstacles than the message holds
        bent(9, [[0.0, 0.0, 0.0, 0.0, -1.0]]),  # a negative contact radius
        bent(10, [[3, 1, 0, 0, 0, 0, 0, 0, 0, 0, 0, -1]]),  # a packet of 12 integers
        bent(11, [[0, 1, [1]]]),  # an inbox naming a packet the message lacks
        msgpack.packb([1, 2]),
        b"\xc1",
    ]
    for data in bad:
        assert split(("in", f"{BASE}/in/0-1", data, False), counts, lambda *a: True) == []
    cmd = Command(3, 0, (0.0, 0.0))
    (out,) = gathered([("cmd/3", cmd)], [(2, 3)], lambda *a: None, mixed="out")
    # agent 3 in a fleet of 3: beyond it, whatever the key's range says
    assert split(("out", f"{BASE}/{out[0]}", out[1], False), counts, lambda *a: True, 3) == []
    assert split(("out", f"{BASE}/out/0-1", b"\x93", False), counts, lambda *a: True) == []
    assert counts.dropped == len(bad) + 2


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
