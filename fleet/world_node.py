"""The world node: the truth, the sensing, and the lockstep clock of the fleet.

Per tick k: publish ``truth`` (time, positions, who is active), each active
agent's ``obs/<i>`` and the record entry of tick k-1 on ``rec``; wait for every
active agent's ``cmd/<i>`` of tick k; integrate to t_{k+1}. (The last
regular entry leaves with the final one; under the real-time clock each
entry leaves as soon as its tick is over.) An agent whose
liveliness token vanishes is marked lost: its AUV keeps its last command
('hold') or brakes ('stop'), as ``fleet.on_agent_loss`` says, and the event goes
into the record. An agent heard again is called back and re-admitted
(fleet/rejoin.py). A vanished channel or recorder stops the run: every node is
told to abort, and the record so far stays readable.

Under the real-time clock (``run.clock = "realtime"``) tick k starts at
t0 + k dt / realtime_factor of wall time and waits for commands only until
the next tick starts: an agent not in by then is late (a ``command_late``
event), its AUV holds its last command, and a command that comes later is
counted as stale and dropped. With ``fleet.command_timeout_s`` the vehicle
brakes instead once its latest command is that old. Nothing is late when
every agent keeps up, and the record is then the lockstep one.
"""

from __future__ import annotations

import contextlib
import time
from pathlib import Path
from typing import cast

from auvhunt.engine.tick import Exchanged, Realtime, Ticks, clock_of
from auvhunt.fleet.batching import Group
from auvhunt.fleet.bus import (
    Bus,
    NodeError,
    NodeOptions,
    open_bus,
    say,
)
from auvhunt.fleet.handshake import differences, pin_answer, wait_for_fleet
from auvhunt.fleet.hub import Hub, HubBus
from auvhunt.fleet.machine import Put
from auvhunt.fleet.names import NodeName, key_index, parse_alive
from auvhunt.fleet.netfaults import event_of, scheduled
from auvhunt.fleet.rejoin import Rejoins
from auvhunt.fleet.telemetry import Telemetry
from auvhunt.fleet.trace import mark
from auvhunt.messages import (
    Abort,
    Command,
    End,
    Event,
    MessageError,
    Observation,
    Ready,
    Refuse,
    TickEntry,
    Truth,
    WorldTelemetry,
)
from auvhunt.scenarios.schema import Scenario
from auvhunt.scenarios.seeding import ROLE_WORLD, stream
from auvhunt.world.world import World, WorldState


def main(sc: Scenario, opts: NodeOptions, hub_record: Path | None = None) -> int:
    """Run the world node of ``opts.run_id`` to the end of the episode; with
    ``hub_record``, the hub (fleet/hub.py): the channel and the recorder in
    this process, the record written there."""
    with open_bus(opts, "world", make=HubBus if hub_record else Bus) as bus:
        if hub_record is None:
            return _run(sc, bus, None)
        hub = Hub(sc, cast(HubBus, bus), hub_record)
        try:
            return _run(sc, bus, hub)
        finally:
            hub.close()  # after an abort, with its footer


def _run(sc: Scenario, bus: Bus, hub: Hub | None) -> int:
    """The world's part of the run on ``bus`` (and the hub's, if given)."""
    n = sc.fleet.count
    tel = Telemetry(sc.run.clock == "realtime")
    intake = Intake(n, tel)
    _join(sc, bus, hub, intake)
    ticks = Ticks(sc, World(sc, stream(sc.run.seed, ROLE_WORLD)), clock_of(sc))
    if hub is not None and isinstance(ticks.clock, Realtime):
        ticks.clock.pause = cast(HubBus, bus).pause_until  # the channel works meanwhile
    # Wall-clock stamps for benchmarks only: nothing is decided on them
    # (the real-time clock paces the ticks by its own).
    first_tick_wall = time.time()

    faults = scheduled(sc)  # network faults, by the tick they begin
    entries = Entries(bus, hold=sc.run.clock != "realtime", hub=hub)
    lines: dict[int, WorldTelemetry] = {}  # tick -> its telemetry, sent with its entry

    def exchange(ticks: Ticks, s: WorldState, observations: list[Observation]) -> Exchanged:
        tel.start()
        regained = [ticks.regain(i, s.tick) for i in intake.rejoins.due(s.tick)]
        for e in regained:
            say("world", 0, "event", f"agent {e['agent']} re-admitted at tick {s.tick}")
        for call in intake.rejoins.calls(s.tick, time.monotonic()):
            bus.put_ctl(call)
        begun = faults.pop(s.tick, [])
        if begun:
            entries.send()  # the tick before's entry, before these faults apply
        for f in begun:  # before this tick's messages, so that they are judged
            bus.put_ctl(f)
            bus.net.start(f)
        mark("w_start", s.tick)  # benchmarks/tick_trace.py
        _put_tick(bus, hub, ticks, s, observations, intake.batches(n))
        mark("obs_out", s.tick)
        entries.send()  # the tick before's, while the agents think
        mark("rec_done", s.tick)
        # who a lockstep tick waits for: an agent lost while it waits (its
        # lease ran out) is what a stall waited for, not nobody (the
        # real-time clock waits for nobody past its deadline)
        expected = ticks.active.tolist()
        got = _collect(bus, ticks, s.tick, ticks.clock.deadline(s.tick), intake)
        mark("cmd_last", s.tick)
        got.events[:0] = regained
        tel.events += regained
        for f in begun:
            got.events.append(event_of(f))
            tel.events.append(event_of(f))
        active = ticks.active.tolist()
        seen = len(tel.events)
        waited = active if sc.run.clock == "realtime" else expected
        lines[s.tick] = tel.end(s.tick, active, [i for i in range(n)
                                                 if waited[i] and i not in got.commands])
        for e in tel.events[seen:]:
            say("world", 0, "event", _event_line(e))
        return got

    def emit(entry: TickEntry) -> None:
        entry.telemetry = lines.pop(entry.tick, None)
        entries.add(entry)

    try:
        ticks.run(exchange, emit)
    except BaseException:
        entries.send_quietly()  # what the world recorded, however it ends
        raise
    bus.publish_stats()
    end = End(ticks.world.state.tick, ticks.completion_step, ticks.compute_s,
              ticks.events, intake.stale, intake.duplicates, ticks.late,
              tel.summary(), first_tick_wall, time.time(),
              bus.auth.impostor_counts(n), bus.auth.duplicate_identities(),
              {**intake.hosts, "world/0": bus.host()})
    bus.put_ctl(end)
    # Then withdraw the token, the sign that the 'end' was the world's
    # (fleet/watch.py), a moment later: liveliness travels apart from data and
    # must not overtake the 'end'.
    time.sleep(0.05)
    bus.withdraw()
    if hub is not None:
        hub.finish(end)  # the last ticks' records, the nodes' counts (they come now)
    time.sleep(0.2)  # let the last messages leave before the session closes
    return 0


def _join(sc: Scenario, bus: Bus, hub: Hub | None, intake: Intake) -> None:
    """Subscribe, declare, announce, and wait for the fleet (``wait_for_fleet``):
    the hosts and the agents' processes it answered with go to ``intake``."""
    k, n = bus.keys, sc.fleet.count
    bus.listen("cmd/*", "ready/**", *(("tx/*", "out/*", "stats/**") if hub else ()),
               liveliness=True)
    mine = [k(f"obs/{i}") for i in range(n)] + (
        [k("truth"), k("rec"), k("ctl")] if hub is None else [*hub.inbox_keys(), k("ctl")])
    bus.declare(*mine, k("stats/world/0"))
    bus.announce()
    wait_for_fleet(bus, n, mine, tap=bool(sc.faults), hosts=intake.hosts,
                   groups=intake.groups, hub=hub is not None)


class Entries:
    """The record entries on their way to ``rec``. In lockstep (``hold``) a
    tick's entry leaves once the next tick's observations are out, so that
    encoding it is not on the way from the agents' commands to their next
    observations (an entry is a copy: what integrating changes next is not
    in it); the final one takes the last with it. The real-time clock sends
    each at once, a period sooner."""

    def __init__(self, bus: Bus, hold: bool, hub: Hub | None = None) -> None:
        self.bus, self.hold, self.hub = bus, hold, hub
        self.held: list[TickEntry] = []

    def add(self, entry: TickEntry) -> None:
        self.held.append(entry)
        if not self.hold or entry.final:
            self.send()

    def send(self) -> None:
        """Every entry held, in order."""
        while self.held:
            if self.hub is None:
                self.bus.put(self.bus.keys("rec"), self.held[0].to_wire())
            else:
                self.hub.entry(self.held[0])
            self.held.pop(0)

    def send_quietly(self) -> None:
        """``send`` on the way out of a failed run: a bus that fails too
        must not hide why the run did."""
        with contextlib.suppress(Exception):
            self.send()


class Intake:
    """What the world has taken from the agents: the tick of each agent's
    latest command, and what it refused: commands that came after their tick
    had ended (stale, real-time clock) and further commands for a tick that
    already had one (duplicates: the first valid command of a tick counts,
    so a peer that repeats an agent's key cannot replace its command)."""

    def __init__(self, n: int, tel: Telemetry) -> None:
        self.tel = tel
        self.taken = [-1] * n
        self.stale = 0
        self.duplicates = [0] * n
        self.rejoins = Rejoins()
        self.hosts: dict[str, str] = {}  # node key -> host, from its 'ready'
        self.groups: dict[int, Group] = {}  # agent -> its process's agents

    def batches(self, n: int) -> list[Group]:
        """The processes whose agents get their messages as one batch: those
        that host several agents (``--agents-per-process``), each listed when
        the latest 'ready' of every agent first .. last came from it."""
        spans = sorted(set(self.groups.values()))
        return [g for g in spans if all(self.groups.get(i) == g
                                        for i in range(g[0], g[1] + 1)) and g[1] < n]


def _put_tick(bus: Bus, hub: Hub | None, ticks: Ticks, s: WorldState,
              observations: list[Observation], batches: list[Group]) -> None:
    """The tick's truth (to the hub's channel, if it has one), then each
    active agent's observation (one batch for each of ``batches``): the
    truth first, so that no agent's packets reach the channel before it."""
    tr = Truth(s.tick, s.t_s, s.pos_m.ravel().tolist(), ticks.active.tolist(), ticks.late,
               [list(g) for g in batches])
    puts: list[Put] = [(f"obs/{i}", obs) for i, obs in enumerate(observations)
                       if ticks.active[i]]
    if hub is None:
        bus.put(bus.keys("truth"), tr.to_wire())
        bus.publish(puts, batches)
    else:
        hub.truth(tr)
        hub.send_tick(s.tick, puts, batches)


def _collect(bus: Bus, ticks: Ticks, tick: int, deadline: float | None,
             intake: Intake) -> Exchanged:
    """Every live agent's first valid command of ``tick``, until ``deadline``
    (the real-time clock; lockstep waits for all). A vanished agent is marked
    lost; a vanished channel or recorder stops the run."""
    n, active = len(ticks.active), ticks.active
    got: dict[int, Command] = {}
    events: list[Event] = []
    while any(active[i] and i not in got for i in range(n)):
        item = bus.get() if deadline is None else bus.get_before(deadline)
        if item is None:  # the tick is over: who is not in is late
            break
        tag, key, payload, deleted = item
        if tag == "ready":  # after the start: a rejoin's answer, or a second peer's
            _take_ready(bus, NodeName.from_key(key, "ready"), payload, intake, tick)
            continue
        if tag == "alive":
            who = parse_alive(key)
            if who is not None and who.kind not in ("world", "launcher"):
                say("world", 0, "event", _event_line(
                    intake.tel.liveliness(who.kind, who.index, lost=deleted, tick=tick)))
            if who and who.kind == "agent" and 0 <= who.index < n:
                _agent_alive(bus, ticks, who.index, deleted, tick, intake, events)
            elif deleted and who and who.kind in ("channel", "recorder"):
                # The fleet cannot go on without its medium or its record:
                # stop every node now, not at a stall timeout.
                reason = f"the {who.kind} node vanished at tick {tick}{bus.expiry_note()}"
                bus.put_ctl(Abort(reason))
                raise NodeError(reason)
            continue
        idx = key_index(key)
        if tag != "cmd":  # no other key of the world's carries a command
            bus.counts.drop()
            continue
        try:  # decoded and checked already when it came in a process's 'out'
            cmd = payload if isinstance(payload, Command) else Command.from_wire(payload, n)
        except MessageError:
            bus.counts.drop()
            continue
        if idx != cmd.agent or cmd.tick > tick or not 0 <= cmd.agent < n:
            bus.counts.drop()
            continue
        if not active[idx]:  # lost, or called back but not active yet
            intake.stale += 1
            continue
        if cmd.tick <= intake.taken[idx]:
            intake.duplicates[idx] += 1
        elif cmd.tick < tick:
            intake.stale += 1  # a late agent catching up: its tick is gone
        else:
            got[idx] = cmd
            mark("cmd_in", tick)
            intake.taken[idx] = tick
            intake.tel.arrived(idx)
    return Exchanged(got, sum(c.compute_s for c in got.values()), events)


def _agent_alive(bus: Bus, ticks: Ticks, agent: int, deleted: bool, tick: int,
                 intake: Intake, events: list[Event]) -> None:
    """An agent's token vanished (it is lost; its command key forgotten, since
    a restarted process makes a new one) or came back (it is called back)."""
    if deleted:
        if ticks.active[agent]:
            events.append(ticks.lose(agent, tick))
            if note := bus.expiry_note():
                say("world", 0, "warning", f"agent {agent} lost at tick {tick}{note}")
        intake.rejoins.on_lost(agent)
        intake.groups.pop(agent, None)  # a restarted process says its own in its 'ready'
        bus.auth.release(agent)
    elif not ticks.active[agent]:
        intake.rejoins.on_back(agent)


def _take_ready(bus: Bus, who: NodeName | None, payload: bytes, intake: Intake,
                tick: int) -> None:
    """A ``ready`` that came after the start: a called-back agent's answer
    (its scenario checked, its new key pinned, its AUV due), or a node's
    second answer."""
    try:
        answer = Ready.from_wire(payload)
    except MessageError:
        bus.counts.drop()
        return
    if who is None:
        return
    if who.kind == "agent" and who.index in intake.rejoins.calling:
        if answer.digest != bus.opts.scenario_digest:
            differs = differences(bus.opts.scenario_values, answer.values)
            say("world", 0, "warning", f"{who.label} answered the call back with another "
                f"scenario: {differs}; not re-admitted (start it again with the launch's "
                "scenario)")
            intake.rejoins.refuse(who.index)
            bus.put_ctl(Refuse(who.index, f"it runs another scenario than the world: "
                               f"{differs}; start it again with the launch's scenario"))
            return
        pin_answer(bus, who, answer, intake.hosts, intake.groups)
        if intake.rejoins.answered(who.index, tick):
            say("world", 0, "event", f"{who.label} answered the call back at tick {tick}: "
                f"active again from tick {intake.rejoins.admit[who.index]}")
        return
    pin_answer(bus, who, answer, intake.hosts, intake.groups)


def _event_line(e: Event) -> str:
    """A telemetry event as one log line."""
    if e["event"] == "stall":
        waited = ", ".join(e["waited_for"]) or "no agent (the world itself, or the channel)"
        return (f"stall at ticks {e['tick']}-{e['until_tick']}: {e['wall_s']:.2f} s "
                f"(a tick takes {1000 * (e['median_tick_s'] or 0):.1f} ms); waited for "
                f"{waited}")
    return f"{e['event'].replace('_', ' ')} at tick {e['tick']}: {e['node']}"
