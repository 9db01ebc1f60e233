"""The channel node: the emulated acoustic medium between agent processes.

Per tick k: collect the world's ``truth`` (positions, who is active) and every
active agent's ``tx/<i>`` of tick k; schedule them; settle receptions up to
t_{k+1} and hand out every live agent's ``inbox/<i>`` of tick k+1 (an empty one
too, so the agent knows the tick is complete; a lost agent the world calls
back gets them again) at once, then report tick k's fates and transmissions
on ``chan``: an inbox depends only on what was sent before, so it is ready
before the world asks, and the tick's critical path loses a hop. The channel
object sees the same calls in the same order as in-process (deliver t_0,
transmit t_0, deliver t_1, ...). Under the real-time
clock a tick closes without the outboxes of the agents the world found late
in it (its next ``truth``, or its ``end``, lists them), or when its time is
up (a period after its ``truth`` came), whichever is first: a late host's
packets then miss their tick, and the other agents' inboxes do not wait.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

from auvhunt.channel import make_channel
from auvhunt.channel.base import Channel
from auvhunt.engine.tick import STARTUP_TICKS
from auvhunt.fleet.batching import Group
from auvhunt.fleet.bus import NodeOptions, open_bus, say
from auvhunt.fleet.counters import Counters
from auvhunt.fleet.intake import AHEAD, TickBuffer
from auvhunt.fleet.machine import Step
from auvhunt.fleet.names import key_index, parse_alive
from auvhunt.fleet.telemetry import Telemetry
from auvhunt.fleet.trace import mark
from auvhunt.messages import (
    Abort,
    ChannelReport,
    ChannelTelemetry,
    Control,
    End,
    Fates,
    Inbox,
    MessageError,
    Outbox,
    Packet,
    Rejoin,
    Sizes,
    Start,
    Truth,
    control_from_wire,
)
from auvhunt.scenarios.schema import Scenario
from auvhunt.scenarios.seeding import ROLE_CHANNEL, stream


@dataclass
class ChannelStep(Step):
    """A ``Step`` with the reports of the ticks it closed (for ``chan``)."""

    reports: list[ChannelReport] = field(default_factory=list)


class ChannelMachine:
    """The channel's ticks, fed the samples of ``truth``, ``tx/*``, ``ctl``
    and liveliness; ``clock`` is the wall clock of its telemetry and of the
    real-time clock's deadlines (``time.monotonic``)."""

    def __init__(self, sc: Scenario, channel: Channel, counts: Counters,
                 clock: Callable[[], float] = time.monotonic, ahead: int = AHEAD) -> None:
        self.n, self.dt = sc.fleet.count, sc.run.dt_s
        self.channel = channel
        self.counts = counts
        self.clock = clock
        # Under the real-time clock a tick is closed when its time is up (a
        # period after its truth came), with the packets in by then: a host
        # whose packets are late must not hold back the others' inboxes.
        self.period = (sc.run.dt_s / sc.run.realtime_factor if sc.run.clock == "realtime"
                       else None)
        self.lost: set[int] = set()
        self.late_in: dict[int, set[int]] = {}  # tick -> agents late in it (real-time clock)
        self.truths: TickBuffer[Truth] = TickBuffer(counts, "truth", ahead)
        # an outbox for a tick already closed is a late agent's: no duplicate
        self.outboxes: TickBuffer[Outbox] = TickBuffer(counts, "outbox", ahead,
                                                       count_old=False)
        self.heard: dict[int, float] = {}  # tick -> when its truth came (clock)
        self.outbox_ms: dict[int, dict[str, float]] = {}  # tick -> agent -> ms after that
        self.tel = Telemetry(realtime=False)  # how long each tick waited for packets
        self.tick = 0  # the tick being collected
        self.fates = Fates()  # settled up to the tick's start, reported with it
        self.started = False
        self.end_tick: int | None = None  # set by 'end': report every tick before it, then go
        # the processes hosting several agents, as the latest closed tick's
        # truth lists them: their inboxes go as one batch (Bus.publish)
        self.groups: list[Group] = []

    @property
    def finished(self) -> bool:
        """Every tick before the world's final one is reported."""
        return self.end_tick is not None and self.tick >= self.end_tick

    def deadline(self) -> float | None:
        """When the current tick's time is up (the real-time clock, once its
        truth came; on ``clock``), None while it may wait: always in the
        clock's start-up ticks, which wait for every agent (engine/tick.py:
        Realtime)."""
        due = (self.heard.get(self.tick) if self.period is not None and self.started
               and self.tick >= STARTUP_TICKS else None)
        return None if due is None or self.period is None else due + self.period

    def on_message(self, tag: str, key: str, payload: bytes | Outbox,
                   deleted: bool) -> ChannelStep:
        """One sample (``alive``, ``ctl``, ``truth`` or ``tx``: bytes, or for
        ``tx`` decoded already); then every tick that is complete is closed."""
        step = ChannelStep()
        if tag == "alive":
            who = parse_alive(key)
            if deleted and who and who.kind == "agent":
                self.lost.add(who.index)
        elif tag == "ctl":
            assert type(payload) is bytes  # only a process's 'out' is decoded by the bus
            try:
                msg = control_from_wire(payload, Sizes(self.n))
            except MessageError:
                self.counts.drop()
                return step
            return self.on_control(msg)
        elif tag == "truth":
            assert type(payload) is bytes
            try:
                return self.on_truth(Truth.from_wire(payload, Sizes(self.n)))
            except MessageError:
                self.counts.drop()
        elif tag == "tx":
            self._on_outbox(key, payload)
        self._advance(step, closing=False)
        return step

    def on_deadline(self) -> ChannelStep:
        """The real-time clock: the tick's time is up, close it with what came."""
        step = ChannelStep()
        self._advance(step, closing=True)
        return step

    def on_control(self, msg: Control) -> ChannelStep:
        """The world's 'ctl', decoded: 'abort' (``step.end``: the node ends),
        'start', 'rejoin' or 'end'; then every tick that is complete is closed."""
        step = ChannelStep()
        if isinstance(msg, Start):
            step.ready = True
        elif isinstance(msg, Rejoin):
            # a lost agent called back: its inboxes again, from that tick (an
            # empty one for a tick handed out already: it was out then)
            self.lost.discard(msg.agent)
            # its process may have been started anew, alone: its own keys
            # until the world's truth lists it again
            self.groups = [g for g in self.groups if not g[0] <= msg.agent <= g[1]]
            step.puts += [(f"inbox/{msg.agent}", Inbox(msg.agent, t, []))
                          for t in range(msg.tick, self.tick + 1)]
        elif isinstance(msg, Abort):
            step.end = msg
            return step
        elif isinstance(msg, End):
            # 'end' may overtake the last outboxes (another key):
            # finish the ticks the world completed first.
            self.end_tick = msg.final_tick
            self.late_in[self.end_tick - 1] = set(msg.late_before)
        self._advance(step, closing=False)
        return step

    def on_truth(self, tr: Truth) -> ChannelStep:
        """The world's truth of a tick, decoded; then every tick that is
        complete is closed."""
        step = ChannelStep()
        if self.truths.offer(tr.tick, tr):
            self.heard[tr.tick] = self.clock()
            # the world's list of agents late in the tick before
            self.late_in[tr.tick - 1] = set(tr.late_before)
        self._advance(step, closing=False)
        return step

    def _on_outbox(self, key: str, payload: bytes | Outbox) -> None:
        i = key_index(key)
        try:
            out = payload if isinstance(payload, Outbox) else Outbox.from_wire(payload)
            if i is None or out.agent != i or not 0 <= i < self.n or any(
                    p.sender != i for p in out.packets):
                raise MessageError("sender does not match its key")
            if self.outboxes.offer(out.tick, out, slot=i) and out.tick in self.heard:
                self.outbox_ms.setdefault(out.tick, {})[str(i)] = round(
                    (self.clock() - self.heard[out.tick]) * 1000.0, 3)
        except MessageError:
            self.counts.drop()

    def _hand_out(self, k_next: int, step: ChannelStep) -> Fates:
        """deliver(t_k) and the inboxes of tick k: they depend only on what
        was transmitted before, so they go out before the world asks."""
        inboxes, settled = self.channel.deliver(k_next * self.dt)
        for i in range(self.n):
            if i not in self.lost:  # encoded as they leave, each packet once
                step.puts.append((f"inbox/{i}", Inbox(i, k_next, inboxes[i])))
        return settled

    def _advance(self, step: ChannelStep, closing: bool) -> None:
        """Close ticks as far as the buffers allow (the first one even without
        every packet when ``closing``)."""
        if not self.started and 0 in self.truths:
            # the world has started: tick 0's inboxes
            self.groups = self.truths[0].spans
            self.fates, self.started = self._hand_out(0, step), True
        while self.started and self.tick in self.truths:
            tick = self.tick
            tr = self.truths[tick]
            have = self.outboxes.held(tick)
            need = [i for i in range(self.n) if tr.active[i] and i not in self.lost]
            if tick in self.late_in:  # real-time clock: late agents send nothing
                need = [i for i in need if i not in self.late_in[tick]]
            if any(i not in have for i in need) and not closing:
                break
            closing = False
            packets = [p for i in sorted(have) if i in need for p in have[i].packets]
            report = self._close(tick, tr, packets, step)
            self.groups = tr.spans
            self.tick += 1
            self.fates = self._hand_out(self.tick, step)
            # published after the inboxes: they are on the agents' way to
            # their next tick, the report only on the recorder's
            step.reports.append(report)

    def _close(self, tick: int, tr: Truth, packets: list[Packet],
               step: ChannelStep) -> ChannelReport:
        """Transmit tick ``tick``'s packets; its report (for ``chan``, with
        its telemetry)."""
        self.channel.transmit(tr.t, packets, tr.pos_m, tr.active_mask)
        sent, dropped = self.channel.take_sent()
        waits = self.outbox_ms.pop(tick, {})
        seen = len(self.tel.events)
        self.tel.observe(tick, self.clock() - self.heard.get(tick, self.clock()),
                         {int(a): t for a, t in waits.items()}, [])
        for e in self.tel.events[seen:]:
            step.events.append(f"stall at ticks {e['tick']}-{e['until_tick']}: "
                               f"{e['wall_s']:.2f} s waiting for the packets of "
                               f"{', '.join(e['waited_for']) or 'no agent'}")
        self.truths.take(tick)
        self.heard.pop(tick, None)
        self.outboxes.take(tick)
        self.late_in.pop(tick, None)
        return ChannelReport(tick, self.fates, sent, dropped, ChannelTelemetry(tick, waits))


def main(sc: Scenario, opts: NodeOptions) -> int:
    """Run the channel node of ``opts.run_id`` until the world ends the run."""
    n = sc.fleet.count
    with open_bus(opts, "channel") as bus:
        k = bus.keys
        bus.listen("truth", "tx/*", "ctl", liveliness=True)
        mine = [k(f"inbox/{i}") for i in range(n)] + [k("chan")]
        bus.declare(*mine, k("ready/channel/0"), k("stats/channel/0"))
        bus.announce()
        machine = ChannelMachine(sc, make_channel(sc, stream(sc.run.seed, ROLE_CHANNEL)),
                                 bus.counts)
        while not machine.finished:
            due = machine.deadline()
            item = bus.get() if due is None else bus.get_before(due)
            if item is not None and item[0] == "tx":
                mark("tx_in", machine.tick)  # benchmarks/tick_trace.py
            step = machine.on_deadline() if item is None else machine.on_message(*item)
            if step.ready:
                bus.ready(mine)
            bus.publish(step.puts, machine.groups)
            if step.puts:
                mark("inbox_out", machine.tick)
            bus.publish([("chan", r.to_wire()) for r in step.reports])
            for line in step.events:
                say("channel", 0, "event", line)
            if isinstance(step.end, Abort):  # the world's 'abort'
                bus.publish_stats()
                return bus.aborted(step.end)
        bus.publish_stats(machine.tel.summary()["events"])
        return 0
