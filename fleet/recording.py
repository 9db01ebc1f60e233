"""A run record as an MCAP file a field team keeps: the scenes and metrics of
``scene.py``, the run's metadata, its events as ``foxglove.Log`` (with what
the launcher did, its ``faults``), every tick's commands and packets, and the
fleet's telemetry.

Log times are wall-clock for a launched run (the world's first tick, then
each tick's wall time from ``telemetry.jsonl`` beside the record, or spread
evenly to the world's end when that file is missing) and simulated time for
an in-process one, which has no wall clock.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import msgpack

from auvhunt.engine.record import Record
from auvhunt.fleet.scene import METRICS_SCHEMA, METRICS_TOPIC, SCENE_TOPIC, SceneBuilder
from auvhunt.fleet.scene import tick_metrics as scene_metrics
from auvhunt.messages import OUTCOMES, Event, JsonMap, TickEntry

EVENTS_TOPIC, COMMANDS_TOPIC = "/events", "/commands"
PACKETS_TOPIC, TELEMETRY_TOPIC = "/packets", "/telemetry"
COMMANDS_SCHEMA = {"type": "object", "title": "auvhunt commands of a tick",
                   "properties": {"tick": {"type": "integer"},
                                  "accel_mps2": {"type": ["array", "null"],
                                                 "description": "[ax, ay] per AUV"}}}
PACKETS_SCHEMA = {"type": "object", "title": "auvhunt packets of a tick",
                  "properties": {"tick": {"type": "integer"},
                                 "sent": {"type": "array", "description":
                                          "[sender, seq, start_s, airtime_s, size_bytes]"},
                                 "fates": {"type": "array", "description":
                                           "{sender, seq, receiver, outcome, created_s, "
                                           "arrival_s} of each settled reception"}}}
TELEMETRY_SCHEMA = {"type": "object", "title": "auvhunt telemetry line (docs/distributed.md)"}
# The events that are a warning in a field log; the others are information.
WARNINGS = ("collision", "safety_breach", "agent_lost", "stall", "liveliness_lost",
            "command_late", "fault")


def log_times_ns(rec: Record, telemetry: list[JsonMap]) -> tuple[list[int], str]:
    """The log time of each tick (ns) and what it is: 'wall clock' for a
    launched run, 'simulated time' otherwise."""
    first = rec.footer.get("first_tick_wall") if rec.footer else None
    end = rec.footer.get("end_wall") if rec.footer else None
    if first is None:
        return [round(float(t.t) * 1e9) for t in rec.ticks], "simulated time"
    spans = {_tick(line): float(ms) for line in telemetry
             if line.get("from") == "world" and isinstance(ms := line.get("tick_ms"),
                                                            (int, float))}
    if len(spans) >= len(rec.ticks) - 1:
        out, at = [], float(first)
        for t in rec.ticks:
            out.append(round(at * 1e9))
            at += spans.get(t.tick, 0.0) / 1000.0
        return out, "wall clock"
    last = max(len(rec.ticks) - 1, 1)
    step = (float(end if end is not None else first) - float(first)) / last
    return [round((float(first) + i * step) * 1e9) for i in range(len(rec.ticks))], \
        "wall clock"


def auvhunt_version() -> str:
    """The installed auvhunt's version ('unknown' for a tree never installed)."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("auvhunt")
    except PackageNotFoundError:
        return "unknown"


def metadata(rec: Record, record_path: Path, clock: str) -> dict[str, str]:
    """What identifies the run: scenario, its digest, seed, controller, run
    id, the version that wrote the file, the log time's clock."""
    ours = auvhunt_version()
    head = rec.header
    digest = hashlib.sha256(msgpack.packb(head["scenario"])).hexdigest()[:16]
    out = {"scenario": head["name"], "scenario_digest": digest, "seed": str(head["seed"]),
           "controller": head["controller"], "auvs": str(head["count"]),
           "dt_s": str(head["dt_s"]), "auvhunt_version": ours,
           "runtime": "distributed" if rec.footer else "in-process", "log_time": clock,
           "scenario_values": json.dumps(head["scenario"], sort_keys=True)}
    nodes = record_path.parent / "nodes.json"
    if rec.footer is None and nodes.is_file():  # a launch cut short: no footer, no wall clock
        out["runtime"] = "distributed, cut short (no footer)"
        out["log_time"] = f"{clock} (the footer of a launch that ends holds the wall clock)"
    if nodes.is_file():
        try:
            out["run_id"] = str(json.loads(nodes.read_text(encoding="utf-8"))["run_id"])
        except (ValueError, KeyError, TypeError):
            pass
    return out


def read_telemetry(record_path: Path) -> list[JsonMap]:
    """The lines of ``telemetry.jsonl`` beside the record (none if missing)."""
    path = record_path.parent / "telemetry.jsonl"
    if not path.is_file():
        return []
    lines = []
    for text in path.read_text(encoding="utf-8").splitlines():
        try:
            line = json.loads(text)
        except ValueError:
            continue  # a line cut by a killed recorder
        if isinstance(line, dict) and isinstance(line.get("tick"), int):
            lines.append(line)
    return lines


def _tick(line: JsonMap) -> int:
    """A telemetry line's tick (read_telemetry keeps only lines that have one)."""
    tick = line["tick"]
    return tick if isinstance(tick, int) else -1


def launcher_faults(record_path: Path) -> dict[int, list[Event]]:
    """What the launcher did to the run's nodes and links (its ``faults``
    in ``metrics.json`` beside a launched record), by tick."""
    path = record_path.parent / "metrics.json"
    try:
        faults = json.loads(path.read_text(encoding="utf-8")).get("faults", [])
    except (OSError, ValueError, AttributeError):
        return {}
    out: dict[int, list[Event]] = {}
    for e in faults if isinstance(faults, list) else []:
        if isinstance(e, dict) and isinstance(e.get("tick"), int) and "event" in e:
            out.setdefault(e["tick"], []).append(e)  # type: ignore[arg-type]
    return out


def packets(entry: TickEntry) -> JsonMap:
    return {"tick": entry.tick,
            "sent": [list(s) for s in entry.sent],
            "fates": [{"sender": f.sender, "seq": f.seq, "receiver": f.receiver,
                       "outcome": OUTCOMES[f.outcome], "created_s": f.created_s,
                       "arrival_s": f.arrival_s} for f in entry.fates]}


def event_text(e: Event) -> str:
    rest = ", ".join(f"{k} {v}" for k, v in e.items() if k not in ("tick", "event"))
    return f"tick {e['tick']}: {e['event']}" + (f" ({rest})" if rest else "")


def export_mcap(record_path: Path, out: Path) -> int:
    """Write a record as an MCAP file (``/scene``, ``/metrics``, ``/events``,
    ``/commands``, ``/packets``, ``/telemetry`` and the run's metadata);
    returns the ticks written."""
    import foxglove
    from foxglove.channels import LogChannel, SceneUpdateChannel
    from foxglove.messages import Log, LogLevel, Timestamp

    rec = Record.read(record_path)
    telemetry = read_telemetry(record_path)
    faults = launcher_faults(record_path) if rec.footer else {}
    times, clock = log_times_ns(rec, telemetry)
    at = {t.tick: ns for t, ns in zip(rec.ticks, times, strict=True)}
    builder = SceneBuilder(rec.header)
    ctx = foxglove.Context()
    with foxglove.open_mcap(out, allow_overwrite=True, context=ctx) as writer:
        writer.write_metadata("auvhunt", metadata(rec, record_path, clock))
        scene = SceneUpdateChannel(SCENE_TOPIC, context=ctx)
        events = LogChannel(EVENTS_TOPIC, context=ctx)
        json_channels = {topic: foxglove.Channel(topic, schema=schema,
                                                 message_encoding="json", context=ctx)
                         for topic, schema in ((METRICS_TOPIC, METRICS_SCHEMA),
                                               (COMMANDS_TOPIC, COMMANDS_SCHEMA),
                                               (PACKETS_TOPIC, PACKETS_SCHEMA),
                                               (TELEMETRY_TOPIC, TELEMETRY_SCHEMA))
                         if topic != TELEMETRY_TOPIC or telemetry}
        for tick, t_ns in zip(rec.ticks, times, strict=True):
            scene.log(builder.update(tick), log_time=t_ns)
            json_channels[METRICS_TOPIC].log(scene_metrics(tick, builder.n), log_time=t_ns)
            json_channels[COMMANDS_TOPIC].log({"tick": tick.tick, "accel_mps2": tick.accel},
                                              log_time=t_ns)
            json_channels[PACKETS_TOPIC].log(packets(tick), log_time=t_ns)
            for e in [*tick.events, *faults.get(tick.tick, [])]:
                level = LogLevel.Warning if e["event"] in WARNINGS else LogLevel.Info
                events.log(Log(timestamp=Timestamp.from_epoch_secs(t_ns / 1e9), level=level,
                               message=event_text(e), name=e["event"]), log_time=t_ns)
        for line in telemetry:
            when = at.get(_tick(line))
            if when is not None:
                json_channels[TELEMETRY_TOPIC].log(line, log_time=when)
    return len(rec.ticks)
