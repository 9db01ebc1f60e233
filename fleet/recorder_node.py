"""The recorder node: writes the run's record from what crosses Zenoh.

The world's tick entries (``rec``) are merged with the channel's fates and
transmissions (``chan``), one object per tick, in order, flushed as it goes
(a run cut short leaves a readable prefix); the world's ``end`` (or
``abort``) and every node's counts close it as a footer. The world's and the
channel's per-tick telemetry (wall-clock arrival times, carried in ``rec``
and ``chan``) go to ``telemetry.jsonl`` beside the record, one JSON object
per line.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

import msgpack

from auvhunt.engine.record import Footer, footer_of, pack_header, record_header
from auvhunt.fleet.bus import Bus, NodeOptions, open_bus
from auvhunt.fleet.counters import Counters
from auvhunt.fleet.intake import AHEAD, TickBuffer
from auvhunt.fleet.machine import Step
from auvhunt.fleet.names import NodeName
from auvhunt.messages import (
    Abort,
    ChannelReport,
    ChannelTelemetry,
    Control,
    End,
    JsonMap,
    MessageError,
    Refuse,
    Rejoin,
    Sizes,
    Start,
    Stats,
    TickEntry,
    WorldTelemetry,
    control_from_wire,
)
from auvhunt.scenarios.schema import Scenario


@dataclass
class RecorderStep(Step):
    """A ``Step`` with what to write: record objects (ticks, in order) and
    lines of ``telemetry.jsonl``."""

    entries: list[JsonMap] = field(default_factory=list)
    telemetry: list[str] = field(default_factory=list)


class RecorderMachine:
    """The record of one run, fed the samples of ``rec``, ``chan``, ``ctl``
    and ``stats/**``."""

    def __init__(self, sc: Scenario, counts: Counters, ahead: int = AHEAD) -> None:
        self.sc = sc
        self.sizes = Sizes(sc.fleet.count, len(sc.obstacles))
        self.counts = counts
        self.world: TickBuffer[TickEntry] = TickBuffer(counts, "tick entry", ahead)
        self.chan: TickBuffer[ChannelReport] = TickBuffer(counts, "channel report", ahead)
        self.stats: dict[str, Stats] = {}  # node key -> its counts
        self.end: End | Abort | None = None  # the world's 'end' or 'abort'
        self.next_tick = 0
        self.wrote_final = False

    def header(self, packer: msgpack.Packer) -> bytes:
        """The record's first object, packed."""
        return pack_header(packer, record_header(self.sc))

    @property
    def finished(self) -> bool:
        """The world has ended the run and, unless it aborted, its final
        entry is written ('end' travels on another key than the entries and
        may overtake them)."""
        return self.end is not None and (isinstance(self.end, Abort) or self.wrote_final)

    def on_message(self, tag: str, payload: bytes) -> RecorderStep:
        """One sample; then every tick whose parts are all in, in order."""
        step = RecorderStep()
        try:
            if tag == "rec":
                return self.on_entry(TickEntry.from_wire(payload, self.sizes))
            if tag == "chan":
                return self.on_report(ChannelReport.from_wire(payload, self.sizes))
            if tag == "stats":
                self._take_stats(payload)
            elif tag == "ctl":
                return self.on_control(control_from_wire(payload, self.sizes))
        except (MessageError, ValueError):  # json: NaN too
            self.counts.drop()
        return step

    def on_entry(self, entry: TickEntry) -> RecorderStep:
        """The world's entry of a tick, decoded; then what can be written."""
        return self._offer(self.world, entry, "world")

    def on_report(self, rep: ChannelReport) -> RecorderStep:
        """The channel's report of a tick, decoded; then what can be written."""
        return self._offer(self.chan, rep, "channel")

    def _offer(self, buffer: TickBuffer[Any], part: TickEntry | ChannelReport,
               origin: str) -> RecorderStep:
        step = RecorderStep()
        if buffer.offer(part.tick, part):
            _telemetry(step, part.telemetry, origin)
        self._write(step)
        return step

    def on_control(self, msg: Control) -> RecorderStep:
        """The world's 'ctl', decoded: its start call, or its 'end' or 'abort'."""
        step = RecorderStep()
        if isinstance(msg, Start):
            step.ready = True
        elif not isinstance(msg, Rejoin | Refuse):  # for an agent
            self.end = msg
        self._write(step)
        return step

    def _write(self, step: RecorderStep) -> None:
        while self.next_tick in self.world and (
                self.world[self.next_tick].final or self.next_tick in self.chan):
            entry = self.world.take(self.next_tick)[0]
            part = self.chan.take(self.next_tick).get(0)
            if part is not None:
                entry = dataclasses.replace(entry, fates=part.fates, sent=part.sent,
                                            mac_dropped=part.mac_dropped)
            step.entries.append(entry.record())
            self.next_tick += 1
            if entry.final:
                self.wrote_final = True
                break

    def on_stats(self, payload: bytes) -> None:
        """One node's counts, after the end; a malformed one is counted."""
        try:
            self._take_stats(payload)
        except MessageError:
            self.counts.drop()

    def _take_stats(self, payload: bytes) -> None:
        """One node's counts (``Bus.publish_stats``), checked."""
        st = Stats.from_wire(payload)
        self.stats[NodeName(st.role, st.index).key] = st

    def footer(self, own: NodeName, host: str) -> dict[str, Footer]:
        """The record's last object (``engine.record.Footer``): the world's
        'end' (or 'abort') and, by count, every node's counts (this one's
        too, with ``host``)."""
        assert self.end is not None
        c = self.counts
        self.stats[own.key] = Stats(own.kind, own.index, c.dropped, c.duplicates,
                                    c.foreign_ctl, host, [])
        return {"footer": footer_of(self.end, self.stats)}



def _telemetry(step: RecorderStep, tel: WorldTelemetry | ChannelTelemetry | None,
               origin: str) -> None:
    """A line of ``telemetry.jsonl``, from the node ``origin``."""
    if tel is not None:
        line = {**tel.to_map(), "from": origin}
        step.telemetry.append(json.dumps(line, allow_nan=False) + "\n")


class RecordFiles:
    """A run's record and its ``telemetry.jsonl``, written as the recorder's
    machine hands them over, each object flushed as it goes (a run cut short
    leaves a readable prefix); for a ``with`` block."""

    def __init__(self, path: Path, machine: RecorderMachine) -> None:
        self.packer = msgpack.Packer()
        path.parent.mkdir(parents=True, exist_ok=True)
        # the header is written under another name and the file renamed: a
        # reader that finds ``path`` (a test, a live view) finds a record
        part = path.with_name(path.name + ".part")
        self.fh: IO[bytes] = open(part, "wb")  # noqa: SIM115 (closed by close())
        self.tel: IO[str] = open(path.with_name("telemetry.jsonl"), "w",  # noqa: SIM115
                                 encoding="utf-8")
        self.put(machine.header(self.packer))
        os.replace(part, path)

    def write(self, step: RecorderStep) -> None:
        """A step's telemetry lines and record objects."""
        for line in step.telemetry:
            self.tel.write(line)
        if step.telemetry:
            self.tel.flush()
        for entry in step.entries:
            self.fh.write(self.packer.pack(entry))
        if step.entries:
            self.fh.flush()

    def footer(self, footer: dict[str, Footer]) -> None:
        """The record's last object."""
        self.put(self.packer.pack(footer))

    def put(self, packed: bytes) -> None:
        self.fh.write(packed)
        self.fh.flush()

    def close(self) -> None:
        for f in (self.fh, self.tel):
            with contextlib.suppress(OSError):
                f.close()

    def __enter__(self) -> RecordFiles:
        return self

    def __exit__(self, *_: object) -> None:
        self.close()


def main(sc: Scenario, opts: NodeOptions, out_path: Path) -> int:
    """Record run ``opts.run_id`` into ``out_path`` until the world ends it."""
    with open_bus(opts, "recorder") as bus:
        k = bus.keys
        bus.listen("rec", "chan", "ctl", "stats/**")
        bus.declare(k("ready/recorder/0"), k("stats/recorder/0"))
        bus.announce()
        machine = RecorderMachine(sc, bus.counts)
        with RecordFiles(out_path, machine) as files:
            while not machine.finished:
                tag, _, payload, _ = bus.get()
                step = machine.on_message(tag, payload)
                if step.ready:
                    bus.ready([])
                files.write(step)
            collect_stats(bus, machine, sc.fleet.count + 2)
            files.footer(machine.footer(bus.name, bus.host()))
            end = machine.end
            assert end is not None
            return bus.aborted(end) if isinstance(end, Abort) else 0


def collect_stats(bus: Bus, machine: RecorderMachine, expected: int,
                  quiet_s: float = 3.0, limit_s: float = 10.0) -> None:
    """Wait for the other nodes' counts: until every one is in, ``quiet_s``
    pass without one (a lost node sends none), or ``limit_s`` in all; a
    node slow to end on a busy machine still gets in while others come."""
    now = time.monotonic()
    end, last = now + limit_s, now
    while len(machine.stats) < expected:
        wait = min(end, last + quiet_s) - time.monotonic()
        if wait <= 0:
            return
        item = bus.poll(max(0.01, wait))
        if item is None:
            return
        if item[0] == "stats":
            machine.on_stats(item[2])
            last = time.monotonic()
