"""The run record: a msgpack stream, one header then one object per tick.

Append-only, so a run cut short still leaves a readable prefix. Both
runtimes write the same objects; equivalence tests compare them.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, BinaryIO

import msgpack
import numpy as np

from auvhunt.channel.base import OUTCOMES, Fate, MacDrop, TxRecord
from auvhunt.messages import valid_belief
from auvhunt.scenarios.schema import Scenario, to_dict

FORMAT = "auvhunt-record/1"


TICK_KEYS = ("tick", "t", "pos", "vel", "target", "target_vel", "obstacles", "accel", "fates",
             "sent", "mac_dropped", "beliefs", "active", "events")


def record_header(sc: Scenario) -> dict[str, Any]:
    """The record's first object (with ``format``): the whole scenario and
    what identifies the run; for a drawn world (scenarios/generate.py), the
    concrete world is the scenario's, and ``world_drawn`` says how it was
    drawn (the generator's table, how many obstacles it drew)."""
    head = {"scenario": to_dict(sc), "name": sc.run.name, "seed": sc.run.seed,
            "controller": sc.fleet.controller, "count": sc.fleet.count,
            "dt_s": sc.run.dt_s}
    if sc.drawn:
        head["world_drawn"] = sc.drawn
    return head


def _flat(a: np.ndarray) -> list[float]:
    return np.asarray(a, dtype=float).ravel().tolist()  # type: ignore[no-any-return]


Belief = list[Any]  # one AUV's [[[neighbour id, x, y], ...], [] or [target x, y]] (m)
Event = dict[str, Any]  # {"tick": k, "event": name, ...what the event says}


@dataclass
class TickEntry:
    """One tick of the record: truth, commands, channel activity and beliefs.

    Positions and velocities are flat, 2n floats x0, y0, x1, ... (m, m/s);
    ``accel`` the commands of the tick (None in the final state's entry);
    ``fates`` the receptions settled at this tick, ``sent`` the packets that
    went on the air, ``mac_dropped`` those the MAC dropped; ``beliefs`` per
    AUV what its controller used; ``events`` what happened (contacts, lost
    agents, stalls), each with its tick.
    """

    tick: int
    t: float  # s
    pos: list[float]
    vel: list[float]
    target: list[float]
    target_vel: list[float]
    obstacles: list[float]
    accel: list[float] | None
    fates: list[Fate]
    sent: list[TxRecord]
    mac_dropped: list[MacDrop]
    beliefs: list[Belief]
    active: list[bool]
    events: list[Event]

    def to_wire(self) -> dict[str, Any]:
        """As msgpack takes it, keys in ``TICK_KEYS`` order (the rows pack as arrays)."""
        return {key: getattr(self, key) for key in TICK_KEYS}

    @classmethod
    def from_wire(cls, d: dict[str, Any]) -> TickEntry:
        """From a decoded record object (its rows as lists)."""
        return cls(d["tick"], d["t"], d["pos"], d["vel"], d["target"], d["target_vel"],
                   d["obstacles"], d["accel"], [Fate(*f) for f in d["fates"]],
                   [TxRecord(*x) for x in d["sent"]], [MacDrop(*x) for x in d["mac_dropped"]],
                   d["beliefs"], d["active"], d["events"])


def tick_entry(tick: int, t_s: float, pos_m: np.ndarray, vel_mps: np.ndarray,
               target_m: np.ndarray, target_vel_mps: np.ndarray, obstacles_m: np.ndarray,
               accel_mps2: np.ndarray | None, fates: Sequence[Fate], active: np.ndarray,
               events: list[Event] | None = None, sent: Sequence[TxRecord] = (),
               mac_dropped: Sequence[MacDrop] = (),
               beliefs: list[Belief] | None = None) -> TickEntry:
    """One tick's entry from the world's state arrays and the channel's rows."""
    return TickEntry(tick, float(t_s), _flat(pos_m), _flat(vel_mps), _flat(target_m),
                     _flat(target_vel_mps), _flat(obstacles_m),
                     None if accel_mps2 is None else _flat(accel_mps2), list(fates), list(sent),
                     list(mac_dropped), beliefs or [], [bool(a) for a in active],
                     list(events or []))


@dataclass
class Record:
    """A run: its header (the scenario and what identifies the run), its
    ticks, and for a launched fleet the footer (how the run ended)."""

    header: dict[str, Any]
    ticks: list[TickEntry] = field(default_factory=list)
    footer: dict[str, Any] | None = None  # how the run ended (distributed runs)

    def write(self, path: str | Path) -> None:
        with open(path, "wb") as fh:
            self.write_to(fh)

    def write_to(self, fh: BinaryIO) -> None:
        packer = msgpack.Packer()
        fh.write(packer.pack({"format": FORMAT, **self.header}))
        for t in self.ticks:
            fh.write(packer.pack(t.to_wire()))

    def ticks_bytes(self) -> bytes:
        """The ticks as the file holds them (msgpack), for comparing two runs bit for bit."""
        return b"".join(msgpack.packb(t.to_wire()) for t in self.ticks)

    @classmethod
    def read(cls, path: str | Path) -> Record:
        """Read a record; a truncated last object is ignored."""
        with open(path, "rb") as fh:
            unpacker = msgpack.Unpacker(fh, raw=False)
            objs = []
            try:
                for obj in unpacker:
                    objs.append(obj)
            except (msgpack.exceptions.ExtraData, msgpack.exceptions.FormatError,
                    msgpack.exceptions.StackError, ValueError):
                pass
        if not objs or not isinstance(objs[0], dict) or objs[0].get("format") != FORMAT:
            raise ValueError(f"{path}: not an auvhunt record")
        header = dict(objs[0])
        header.pop("format")
        ticks = [TickEntry.from_wire(o) for o in objs[1:] if isinstance(o, dict) and "tick" in o]
        footer = next((o["footer"] for o in objs[1:] if isinstance(o, dict)
                       and "footer" in o), None)
        return cls(header, ticks, footer)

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


def _floats(v: Any, n: int | None = None) -> bool:
    return (isinstance(v, list) and (n is None or len(v) == n)
            and all(isinstance(x, float) and math.isfinite(x) for x in v))


def _int(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool) and v >= 0


def _num(v: Any) -> bool:
    return isinstance(v, float) and math.isfinite(v)


def valid_events(events: Any) -> bool:
    """A list of events, each a map with a ``tick`` and an ``event`` name."""
    return isinstance(events, list) and all(
        isinstance(e, dict) and _int(e.get("tick")) and isinstance(e.get("event"), str)
        for e in events)


def valid_world_entry(e: Any, n: int, m: int) -> bool:
    """Whether a decoded 'rec' message is a well-formed tick entry of this run,
    down to every field the metrics read."""
    if not isinstance(e, dict) or set(e) != {*TICK_KEYS, "final"}:
        return False
    return (_int(e["tick"]) and _num(e["t"])
            and _floats(e["pos"], 2 * n) and _floats(e["vel"], 2 * n)
            and _floats(e["target"], 2) and _floats(e["target_vel"], 2)
            and _floats(e["obstacles"], 2 * m)
            and (e["accel"] is None or _floats(e["accel"], 2 * n))
            and isinstance(e["active"], list) and len(e["active"]) == n
            and all(isinstance(a, bool) for a in e["active"])
            and isinstance(e["final"], bool) and valid_events(e["events"])
            and isinstance(e["beliefs"], list) and len(e["beliefs"]) in (0, n)
            and all(valid_belief(b, n) for b in e["beliefs"])
            and e["fates"] == [] and e["sent"] == [] and e["mac_dropped"] == [])


def valid_channel_report(r: Any, n: int) -> bool:
    """Whether a decoded 'chan' message is a well-formed channel report:
    fates [sender, seq, receiver, outcome, created s, arrival s or None],
    sent [sender, seq, start s, airtime s, bytes], MAC drops [sender, seq]."""
    if not isinstance(r, dict) or set(r) != {"tick", "fates", "sent", "mac_dropped"}:
        return False

    def rows(v: Any, width: int) -> bool:
        return isinstance(v, list) and all(isinstance(x, list) and len(x) == width
                                           and _int(x[0]) and x[0] < n and _int(x[1])
                                           for x in v)
    return (_int(r["tick"]) and rows(r["fates"], 6) and rows(r["sent"], 5)
            and rows(r["mac_dropped"], 2)
            and all(_int(f[2]) and f[2] < n and _int(f[3]) and f[3] < len(OUTCOMES)
                    and _num(f[4]) and (f[5] is None or _num(f[5])) for f in r["fates"])
            and all(_num(x[2]) and _num(x[3]) and _int(x[4]) for x in r["sent"]))
