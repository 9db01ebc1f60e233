"""The hub: the channel and the recorder in the world's process.

``auvhunt launch S --hub`` (``auvhunt node world --hub --record FILE``)
runs the channel's and the recorder's machines (``ChannelMachine``,
``RecorderMachine``) inside the world node, on its thread: what the world
publishes for them (``truth``, the tick entries of ``rec``, ``ctl``)
reaches them as the objects it made, in order, and the channel's reports
(``chan``) go to the recorder the same way. Only the agents' messages cross
Zenoh (in lockstep one ``in`` and one ``out`` message a tick for each
process of several agents, messages/batch.py), against seven messages and
two more processes without it. ``truth``, ``rec`` and
``chan`` are still published for a subscriber of the run's own (a viewer,
the bus recording, the launcher's fault session), and encoded only when one
listens. The record is the one the three processes write.
"""

from __future__ import annotations

import contextlib
import time
from collections import deque
from collections.abc import Callable
from pathlib import Path
from typing import Any

from auvhunt.channel import make_channel
from auvhunt.fleet.batching import Group
from auvhunt.fleet.bus import Bus, say
from auvhunt.fleet.channel_node import ChannelMachine, ChannelStep
from auvhunt.fleet.counters import Counters
from auvhunt.fleet.machine import Put
from auvhunt.fleet.names import NodeName, parse_alive
from auvhunt.fleet.recorder_node import (
    RecorderMachine,
    RecorderStep,
    RecordFiles,
    collect_stats,
)
from auvhunt.fleet.trace import mark
from auvhunt.fleet.watch import Sample
from auvhunt.messages import (
    Abort,
    ChannelReport,
    Control,
    End,
    MessageError,
    NetFault,
    Stats,
    TickEntry,
    Truth,
)
from auvhunt.scenarios.schema import Scenario
from auvhunt.scenarios.seeding import ROLE_CHANNEL, stream


class HubBus(Bus):
    """The world's bus when it hosts the hub: its 'ctl' reaches the hub's
    machines too, and the agents' packets (``tx``), the agents' counts
    (``stats``) and the channel's real-time deadlines are the hub's, not
    the world's. Under the real-time clock the world serves the hub while
    it waits for a tick's start (``pause_until``)."""

    hub: Hub

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.kept: deque[Sample] = deque()  # the world's samples that came meanwhile

    def put_ctl(self, msg: Control | NetFault) -> None:
        super().put_ctl(msg)
        if not isinstance(msg, NetFault):
            self.hub.control(msg)

    def pause_until(self, at: float) -> None:
        """Serve the hub until ``time.monotonic()`` reaches ``at``; the
        world's samples wait for its next ``get``."""
        self.serve_until(lambda: False, at)

    def serve_until(self, done: Callable[[], bool], at: float | None = None) -> None:
        """Serve the hub until ``done()`` (asked after each of its samples)
        or until ``at`` (``time.monotonic()``); the world's samples wait for
        its next ``get``."""
        while not done():
            item = self._serve(self.opts.stall_timeout_s, at, done)
            if item is None:
                return
            self.kept.append(item)

    def _next(self, wait: float, until: float | None) -> Sample | None:
        return self.kept.popleft() if self.kept else self._serve(wait, until)

    def _serve(self, wait: float, until: float | None,
               done: Callable[[], bool] = lambda: False) -> Sample | None:
        """The world's next sample, or None once ``until`` has come or
        ``done()`` holds after a sample of the hub's own; the hub's samples
        and deadlines are handled on the way."""
        while True:
            due = self.hub.channel.deadline()
            if due is not None and time.monotonic() >= due:
                if self.q.empty() and not self._parts:
                    # the channel's tick is up, and every packet that came
                    # before is in: it closes with them
                    self.hub.channel_step(self.hub.channel.on_deadline())
                    if done():
                        return None
                    continue
                due = None  # first the samples that came in time
            channel_first = due is not None and (until is None or due < until)
            item = super()._next(wait, due if channel_first else until)
            if item is None:
                if channel_first:
                    continue
                return None  # the world's own deadline
            if not self.hub.sample(item):
                return item
            if done():
                return None


class Hub:
    """The channel's and the recorder's machines of the run, fed by the
    world's node, and the record's files."""

    def __init__(self, sc: Scenario, bus: HubBus, record: Path) -> None:
        self.bus = bus
        bus.hub = self
        self.n = sc.fleet.count
        self.channel = ChannelMachine(sc, make_channel(sc, stream(sc.run.seed, ROLE_CHANNEL)),
                                      Counters())
        self.recorder = RecorderMachine(sc, Counters())
        self.held: list[ChannelReport] = []  # the channel's reports, not yet recorded
        self.inboxes: list[Put] = []  # the channel's, for the next 'in'
        self.footed = False  # the footer written
        self.files = RecordFiles(record, self.recorder)

    def inbox_keys(self) -> list[str]:
        """The channel's publishers that must reach the agents before the start."""
        return [self.bus.keys(f"inbox/{i}") for i in range(self.n)]

    def truth(self, tr: Truth) -> None:
        """The world's truth of a tick: to the channel, and on ``truth`` for
        a subscriber of its own."""
        self._also_out("truth", tr.to_wire)
        try:
            self.channel_step(self.channel.on_truth(tr))
        except MessageError:  # too far ahead of the channel's tick: counted
            self.channel.counts.drop()

    def entry(self, entry: TickEntry) -> None:
        """A tick entry of the world: to the recorder, and on ``rec``; and
        the channel's reports held till now."""
        self._also_out("rec", entry.to_wire)
        try:
            self.record(self.recorder.on_entry(entry))
        except MessageError:  # too far ahead of the record: counted
            self.recorder.counts.drop()
        self.reports()

    def reports(self) -> None:
        """The channel's reports, to the recorder and on ``chan``: held
        from the close of their tick (on the way to the agents' next
        observations) until the world's entry goes out (while they think)."""
        while self.held:
            report = self.held.pop(0)
            self._also_out("chan", report.to_wire)
            try:
                self.record(self.recorder.on_report(report))
            except MessageError:
                self.recorder.counts.drop()

    def control(self, msg: Control) -> None:
        """The world's 'ctl', to both machines."""
        self.channel_step(self.channel.on_control(msg))
        self.record(self.recorder.on_control(msg))

    def sample(self, item: Sample) -> bool:
        """A sample of the world's bus: whether it was the hub's alone (an
        agent's packets or counts); the channel also hears every token."""
        tag, key, payload, deleted = item
        if tag == "tx":
            mark("tx_in", self.channel.tick)  # benchmarks/tick_trace.py
            self.channel_step(self.channel.on_message(tag, key, payload, deleted))
            return True
        if tag == "stats":
            self.recorder.on_stats(payload)
            return True
        if tag == "alive":
            who = parse_alive(key)
            if who is not None and who.kind in ("channel", "recorder"):
                if not deleted:  # the hub's own are in this process
                    say("world", 0, "warning", f"a {who.label} node joined run "
                        f"{self.bus.opts.run_id}, which runs its {who.kind} in the world's "
                        "process (--hub); it is ignored")
                return True
            self.channel_step(self.channel.on_message(tag, key, payload, deleted))
        return False

    def send_tick(self, tick: int, observations: list[Put],
                  batches: list[Group]) -> None:
        """The world's observations of ``tick``; in lockstep with the
        channel's inboxes of that tick, one ``in`` message for each process
        of ``batches`` (fleet/batching.py), once the channel has handed them
        out (it is waiting for the agents' last packets, which are on their
        way: their commands are in)."""
        if self.channel.period is not None:  # real time: the inboxes went at once
            self.bus.publish(observations, batches)
            return
        self.bus.serve_until(lambda: self.channel.tick >= tick)
        puts, self.inboxes = [*observations, *self.inboxes], []
        self.bus.publish(puts, batches, mixed="in")
        mark("inbox_out", tick)

    def channel_step(self, step: ChannelStep) -> None:
        """What the channel's machine handed back: its inboxes (in lockstep
        held for the tick's ``in`` messages, ``send_tick``; under the real-time
        clock out at once), its reports to the recorder (and on ``chan``),
        its events logged."""
        if self.channel.period is None:
            self.inboxes += step.puts
        else:
            self.bus.publish(step.puts, self.channel.groups)
            if step.puts:
                mark("inbox_out", self.channel.tick)
        self.held += step.reports
        for line in step.events:
            say("world", 0, "event", f"channel: {line}")

    def record(self, step: RecorderStep) -> None:
        """What the recorder's machine handed back, written."""
        self.files.write(step)

    def _also_out(self, kind: str, wire: Callable[[], bytes]) -> None:
        """Publish ``kind`` for the run's other subscribers, if any listens."""
        pub = self.bus.put_publisher(self.bus.keys(kind))
        if pub.matching_status.matching:  # type: ignore[attr-defined]
            pub.put(wire())

    def finish(self, end: End | Abort) -> None:
        """After the world's 'end': the channel's last ticks and the record's
        last entries (the agents' last packets may still be on their way),
        then every node's counts and the footer."""
        if not isinstance(end, Abort):
            self.bus.serve_until(self._all_recorded)
        self._footer()

    def _all_recorded(self) -> bool:
        """The channel's held reports recorded; whether every tick is."""
        self.reports()
        return self.channel.finished and self.recorder.finished

    def _footer(self) -> None:
        """The record's footer: the world's 'end' or 'abort' and every node's
        counts (the agents' as they come, for a few seconds)."""
        rec, own = self.recorder, self.bus.stats()
        rec.stats[NodeName("world").key] = own
        c = self.channel.counts
        rec.stats[NodeName("channel").key] = Stats(
            "channel", 0, c.dropped, c.duplicates, c.foreign_ctl, own.host,
            self.channel.tel.summary()["events"])
        collect_stats(self.bus, rec, self.n + 2)  # the agents', as they come
        self.files.footer(rec.footer(NodeName("recorder"), own.host))
        self.footed = True

    def close(self) -> None:
        """The record's files closed; after the world's 'abort', with the
        footer (a run cut short otherwise leaves its readable prefix)."""
        if isinstance(self.recorder.end, Abort) and not self.footed:
            with contextlib.suppress(Exception):
                self.reports()
                # the world's token goes first: the sign, to a node without
                # the run key, that the 'abort' was the world's (fleet/watch.py)
                time.sleep(0.05)
                self.bus.withdraw()
                self._footer()
        self.files.close()

