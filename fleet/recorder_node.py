"""The recorder node: writes the run's record from what crosses Zenoh.

The world's tick entries (``rec``) are merged with the channel's fates and
transmissions (``chan``), one object per tick, in order, flushed as it goes
(a run cut short leaves a readable prefix); the world's ``end`` (or
``abort``) and every node's counts close it as a footer. The world's and the
channel's per-tick telemetry (``tel/*``, wall-clock arrival times) go to
``telemetry.jsonl`` beside the record, one JSON object per line.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

import msgpack

from auvhunt.engine.record import (
    FORMAT,
    record_header,
    valid_channel_report,
    valid_events,
    valid_world_entry,
)
from auvhunt.fleet.bus import AHEAD, Bus, NodeOptions, decode_map, open_bus
from auvhunt.messages import MessageError
from auvhunt.scenarios.schema import Scenario


def main(sc: Scenario, opts: NodeOptions, out_path: Path) -> int:
    """Record run ``opts.run_id`` into ``out_path`` until the world ends it."""
    n, m = sc.fleet.count, len(sc.obstacles)
    with open_bus(opts, "recorder") as bus:
        k = bus.keys
        bus.subscribe(k("rec"), "rec")
        bus.subscribe(k("chan"), "chan")
        bus.subscribe(k("ctl"), "ctl")
        bus.subscribe(k("stats/**"), "stats")
        bus.subscribe(k("tel/*"), "tel")
        bus.declare(k("ready/recorder/0"), k("stats/recorder/0"))
        bus.announce()
        world: dict[int, dict[str, Any]] = {}
        chan: dict[int, dict[str, Any]] = {}
        stats: dict[str, dict[str, Any]] = {}
        end: dict[str, Any] | None = None
        next_tick = 0
        wrote_final = False
        packer = msgpack.Packer()
        out_path.parent.mkdir(parents=True, exist_ok=True)
        tel_path = out_path.with_name("telemetry.jsonl")
        with open(out_path, "wb") as fh, open(tel_path, "w", encoding="utf-8") as tel:
            fh.write(packer.pack({"format": FORMAT, **record_header(sc)}))
            fh.flush()
            while True:
                tag, key, payload, _ = bus.get()
                try:
                    if tag == "rec":
                        entry = decode_map(payload, ("tick", "pos", "final"))
                        if not valid_world_entry(entry, n, m):
                            raise MessageError("malformed tick entry")
                        if entry["tick"] > next_tick + AHEAD:
                            raise MessageError("tick entry too far ahead")
                        if entry["tick"] < next_tick or entry["tick"] in world:
                            bus.duplicates += 1  # the first of a tick counts
                            continue
                        world[entry["tick"]] = entry
                    elif tag == "chan":
                        rep = decode_map(payload, ("tick", "fates", "sent", "mac_dropped"))
                        if not valid_channel_report(rep, n):
                            raise MessageError("malformed channel report")
                        if rep["tick"] > next_tick + AHEAD:
                            raise MessageError("channel report too far ahead")
                        if rep["tick"] < next_tick or rep["tick"] in chan:
                            bus.duplicates += 1
                            continue
                        chan[rep["tick"]] = rep
                    elif tag == "stats":
                        _take_stats(payload, stats)
                    elif tag == "tel":
                        line = decode_map(payload, ("tick",))
                        line["from"] = key.rsplit("/", 1)[1]
                        tel.write(json.dumps(line, allow_nan=False) + "\n")
                        tel.flush()
                    elif tag == "ctl":
                        msg = decode_map(payload, ("type",))
                        if msg["type"] == "start":
                            bus.ready([])
                        elif msg["type"] in ("end", "abort"):
                            end = msg
                except (MessageError, TypeError, ValueError):  # json: NaN or bytes too
                    bus.dropped += 1
                    continue
                # write every tick whose parts are all in, in order
                while next_tick in world and (world[next_tick]["final"] or next_tick in chan):
                    entry = world.pop(next_tick)
                    final = entry.pop("final")
                    part = chan.pop(next_tick, None)
                    if part is not None:
                        for f in ("fates", "sent", "mac_dropped"):
                            entry[f] = part[f]
                    fh.write(packer.pack(entry))
                    fh.flush()
                    next_tick += 1
                    if final:
                        wrote_final = True
                        break
                # 'end' travels on another key than the entries and may overtake
                # them: finish only once the final entry is written.
                if end is not None and (end["type"] == "abort" or wrote_final):
                    _collect_stats(bus, stats, sc.fleet.count + 2)
                    stats[f"recorder/{bus.index}"] = {"dropped": bus.dropped,
                                                      "duplicates": bus.duplicates,
                                                      "foreign_ctl": bus.foreign_ctl,
                                                      "host": bus.host()}
                    fh.write(packer.pack({"footer": {**end, **_by_count(stats)}}))
                    fh.flush()
                    return bus.aborted(end) if end["type"] == "abort" else 0


COUNTS = ("dropped", "duplicates", "foreign_ctl")


def _take_stats(payload: bytes, stats: dict[str, dict[str, Any]]) -> None:
    """One node's counts (``Bus.publish_stats``), checked."""
    st = decode_map(payload, ("role", "index", *COUNTS))
    values = [st[c] for c in COUNTS]
    if not (isinstance(st["role"], str) and isinstance(st["index"], int) and all(
            isinstance(v, int) and not isinstance(v, bool) and v >= 0 for v in values)):
        raise MessageError("malformed stats")
    events = st.get("events", [])
    if not valid_events(events):
        raise MessageError("malformed stats events")
    stats[f"{st['role']}/{st['index']}"] = {**dict(zip(COUNTS, values, strict=True)),
                                            "host": str(st.get("host", "")),
                                            "events": events}


def _by_count(stats: dict[str, dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """{node: {count: n}} as the footer keeps it: {count: {node: n}}, and
    each node's host."""
    out = {c: {node: v.get(c, 0) for node, v in sorted(stats.items())}
           for c in (*COUNTS, "host")}
    out["node_events"] = {node: v["events"] for node, v in sorted(stats.items())
                          if v.get("events")}
    return out


def _collect_stats(bus: Bus, stats: dict[str, dict[str, Any]], expected: int,
                   grace_s: float = 3.0) -> None:
    """Wait (bounded) for the other nodes' counts."""
    deadline = time.monotonic() + grace_s
    while len(stats) < expected and time.monotonic() < deadline:
        item = bus.poll(max(0.01, deadline - time.monotonic()))
        if item is None:
            return
        if item[0] != "stats":
            continue
        try:
            _take_stats(item[2], stats)
        except (MessageError, TypeError, ValueError):
            bus.dropped += 1
