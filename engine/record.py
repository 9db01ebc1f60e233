"""The run record: a msgpack stream, one header then one object per tick.

Append-only, so a run cut short still leaves a readable prefix. Both
runtimes write the same objects; equivalence tests compare them.
"""

# Annotations evaluated at class creation (no __future__ import): a TypedDict
# then knows its Required and NotRequired keys at run time too.
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import BinaryIO, Required, TypedDict

import msgpack
import numpy as np

from auvhunt.messages import (
    Abort,
    BeliefRow,
    End,
    Event,
    Fate,
    Fates,
    JsonMap,
    MacDrop,
    Stats,
    TelemetrySummary,
    TickEntry,
    TxRecord,
)
from auvhunt.scenarios.schema import Scenario, to_dict

FORMAT = "auvhunt-record/2"
# /1 kept every lost_range fate as a row of its own; its files read the same
READS = (FORMAT, "auvhunt-record/1")


class RecordHeader(TypedDict, total=False):
    """The record's first object (without ``format``): the whole scenario
    (its values, as ``to_dict`` gives them) and what identifies the run; for
    a drawn world (scenarios/generate.py) the concrete world is the
    scenario's, and ``world_drawn`` says how it was drawn (the generator's
    table, how many obstacles it drew)."""

    scenario: Required[JsonMap]
    name: Required[str]
    seed: Required[int]
    controller: Required[str]
    count: Required[int]
    dt_s: Required[float]
    world_drawn: JsonMap


class NodeCounts(TypedDict):
    """Every node's counts at the end of a launched run (``messages.Stats``),
    by count (node key -> n), each node's host and the events nodes other
    than the world reported (the channel's stalls)."""

    dropped: dict[str, int]
    duplicates: dict[str, int]
    foreign_ctl: dict[str, int]
    host: dict[str, str]
    node_events: dict[str, list[Event]]


class EndMap(TypedDict, total=False):
    """The world's ``end`` as a map (``messages.End``; an ``abort`` has
    ``reason`` instead)."""

    type: Required[str]  # "end" or "abort"
    final_tick: int
    completion_step: int | None
    compute_time_s: float
    events: list[Event]
    stale_commands: int
    duplicate_commands: list[int]
    late_before: list[int]
    telemetry: TelemetrySummary
    first_tick_wall: float
    end_wall: float
    impostor_commands: list[int]
    duplicate_identities: list[str]
    hosts: dict[str, str]
    reason: str


class Footer(EndMap, NodeCounts):
    """A launched run's last object (under ``footer``): the world's end, then
    every node's counts."""


def footer_of(end: End | Abort, stats: Mapping[str, Stats]) -> Footer:
    """The footer of a run the world ended with ``end``, from every node's
    ``stats`` (node key -> its counts); the end's keys first, in its order."""
    nodes = sorted(stats.items())
    counts: NodeCounts = {
        "dropped": {node: v.dropped for node, v in nodes},
        "duplicates": {node: v.duplicates for node, v in nodes},
        "foreign_ctl": {node: v.foreign_ctl for node, v in nodes},
        # a node lost for good sent no counts: its host from its 'ready'
        "host": dict(sorted({**({} if isinstance(end, Abort) else end.hosts),
                             **{node: v.host for node, v in nodes}}.items())),
        "node_events": {node: v.events for node, v in nodes if v.events}}
    if isinstance(end, Abort):
        return {"type": end.TYPE, "reason": end.reason, **counts}
    return {"type": end.TYPE, "final_tick": end.final_tick,
            "completion_step": end.completion_step, "compute_time_s": end.compute_time_s,
            "events": end.events, "stale_commands": end.stale_commands,
            "duplicate_commands": end.duplicate_commands, "late_before": end.late_before,
            "telemetry": end.telemetry, "first_tick_wall": end.first_tick_wall,
            "end_wall": end.end_wall, "impostor_commands": end.impostor_commands,
            "duplicate_identities": end.duplicate_identities, "hosts": end.hosts, **counts}


def record_header(sc: Scenario) -> RecordHeader:
    """The record's first object (with ``format``, ``RecordHeader``)."""
    head: RecordHeader = {"scenario": to_dict(sc), "name": sc.run.name, "seed": sc.run.seed,
                          "controller": sc.fleet.controller, "count": sc.fleet.count,
                          "dt_s": sc.run.dt_s}
    if sc.drawn:
        head["world_drawn"] = sc.drawn
    return head


def read_header(path: str | Path) -> RecordHeader | None:
    """The first object of a record file (without reading its ticks), None
    if the file has no readable header."""
    try:
        with open(path, "rb") as fh:
            head = next(iter(msgpack.Unpacker(fh, raw=False, max_buffer_size=1 << 24)))
    except (OSError, ValueError, StopIteration, msgpack.UnpackException):
        return None
    return head if _is_header(head) else None  # type: ignore[no-any-return]


def holds_a_tick(path: str | Path) -> bool:
    """Whether a record file holds a header and at least one tick (reading
    two objects, not the whole file)."""
    try:
        with open(path, "rb") as fh:
            objs = iter(msgpack.Unpacker(fh, raw=False, max_buffer_size=1 << 26))
            head, first = next(objs), next(objs)
    except (OSError, ValueError, StopIteration, msgpack.UnpackException):
        return False
    return _is_header(head) and isinstance(first, dict) and "tick" in first


def as_read(header: RecordHeader) -> RecordHeader:
    """A header as a file gives it back (lists where it held tuples)."""
    return msgpack.unpackb(msgpack.packb(header))  # type: ignore[no-any-return]


def pack_header(packer: msgpack.Packer, header: RecordHeader) -> bytes:
    """The record's first object as the file holds it (``format`` first)."""
    return packer.pack({"format": FORMAT, **header})


def scenario_number(header: RecordHeader, table: str, key: str,
                    default: float | None = None) -> float:
    """The number ``table.key`` of the scenario a record was made of
    (``default`` when the record's scenario has none)."""
    part = header["scenario"].get(table)
    value = part.get(key, default) if isinstance(part, dict) else default
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"the record's scenario has no number {table}.{key}")
    return float(value)


def obstacle_radii_m(header: RecordHeader) -> list[float]:
    """The radius of each obstacle of the scenario a record was made of."""
    obstacles = header["scenario"].get("obstacles")
    radii = [o.get("radius_m") for o in obstacles if isinstance(o, dict)] if isinstance(
        obstacles, list) else []
    return [float(r) for r in radii if isinstance(r, (int, float))]


def _flat(a: np.ndarray) -> list[float]:
    return np.asarray(a, dtype=float).ravel().tolist()  # type: ignore[no-any-return]


def tick_entry(tick: int, t_s: float, pos_m: np.ndarray, vel_mps: np.ndarray,
               target_m: np.ndarray, target_vel_mps: np.ndarray, obstacles_m: np.ndarray,
               accel_mps2: np.ndarray | None, fates: list[Fate] | Fates, active: np.ndarray,
               events: list[Event] | None = None, sent: list[TxRecord] | None = None,
               mac_dropped: list[MacDrop] | None = None,
               beliefs: list[BeliefRow] | None = None, final: bool = False) -> TickEntry:
    """One tick of truth, commands, channel activity and beliefs
    (``TickEntry.record()`` is the record's object), as msgpack types.

    ``fates`` are those settled at this tick, ``sent`` the packets that went
    on the air, ``mac_dropped`` those the MAC dropped; ``beliefs`` per AUV
    [[neighbour id, x, y]..., [target x, y]] what its controller used.
    """
    return TickEntry(
        tick, float(t_s), _flat(pos_m), _flat(vel_mps), _flat(target_m),
        _flat(target_vel_mps), _flat(obstacles_m),
        None if accel_mps2 is None else _flat(accel_mps2), Fates.of(fates), list(sent or []),
        list(mac_dropped or []), beliefs or [], [bool(a) for a in active],
        list(events or []), final)


def _is_header(obj: object) -> bool:
    return isinstance(obj, dict) and obj.get("format") in READS


@dataclass
class Record:
    """A run: its header (the scenario and what identifies the run), its
    ticks, and for a launched fleet the footer (how the run ended)."""

    header: RecordHeader
    ticks: list[TickEntry] = field(default_factory=list)
    footer: Footer | None = None  # how the run ended (distributed runs)
    # read from a file that ends inside an object (cut short while written)
    cut: bool = field(default=False, compare=False)

    def write(self, path: str | Path) -> None:
        with open(path, "wb") as fh:
            self.write_to(fh)

    def write_to(self, fh: BinaryIO) -> None:
        packer = msgpack.Packer()
        fh.write(pack_header(packer, self.header))
        for t in self.ticks:
            fh.write(packer.pack(t.record()))

    def ticks_bytes(self) -> bytes:
        """The ticks as the file holds them (msgpack), for comparing two runs bit for bit."""
        return b"".join(msgpack.packb(t.record()) for t in self.ticks)

    @classmethod
    def read(cls, path: str | Path) -> "Record":
        """Read a record; a truncated last object is ignored (``cut`` says so)."""
        with open(path, "rb") as fh:
            unpacker = msgpack.Unpacker(fh, raw=False)
            objs, end = [], 0
            try:
                for obj in unpacker:
                    objs.append(obj)
                    end = unpacker.tell()  # the end of the last whole object
            except (msgpack.exceptions.ExtraData, msgpack.exceptions.FormatError,
                    msgpack.exceptions.StackError, ValueError):
                pass
            cut = end < os.fstat(fh.fileno()).st_size
        if not objs or not _is_header(objs[0]):
            raise ValueError(f"{path}: not an auvhunt record")
        header = objs[0]  # the file's own, as the ticks are (unchecked)
        del header["format"]
        ticks = [TickEntry.from_record(o) for o in objs[1:] if isinstance(o, dict) and "tick" in o]
        footer = next((o["footer"] for o in objs[1:] if isinstance(o, dict)
                       and "footer" in o), None)
        return cls(header, ticks, footer, cut)

    # Arrays over the run: index 0..K are the states at t_0..t_K.
    def array(self, key: str, width: int = 2) -> np.ndarray:
        rows = [getattr(t, key) for t in self.ticks]
        return np.array(rows, dtype=float).reshape(len(rows), -1, width)

    @property
    def positions(self) -> np.ndarray:
        return self.array("pos")

    @property
    def velocities(self) -> np.ndarray:
        return self.array("vel")

    @property
    def targets(self) -> np.ndarray:
        return np.array([t.target for t in self.ticks], dtype=float)

    @property
    def obstacles(self) -> np.ndarray:
        return self.array("obstacles")
