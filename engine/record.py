"""The run record: a msgpack stream, one header then one object per tick.

Append-only, so a run cut short still leaves a readable prefix. Both
runtimes write the same objects; equivalence tests compare them.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, BinaryIO

import msgpack
import numpy as np

from auvhunt.messages import Fate, MacDrop, TickEntry, TxRecord
from auvhunt.scenarios.schema import Scenario, to_dict

FORMAT = "auvhunt-record/1"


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


def tick_entry(tick: int, t_s: float, pos_m: np.ndarray, vel_mps: np.ndarray,
               target_m: np.ndarray, target_vel_mps: np.ndarray, obstacles_m: np.ndarray,
               accel_mps2: np.ndarray | None, fates: list[Fate], active: np.ndarray,
               events: list[Any] | None = None, sent: list[TxRecord] | None = None,
               mac_dropped: list[MacDrop] | None = None,
               beliefs: list[Any] | None = None, final: bool = False) -> TickEntry:
    """One tick of truth, commands, channel activity and beliefs
    (``TickEntry.record()`` is the record's object), as msgpack types.

    ``fates`` are those settled at this tick, ``sent`` the packets that went
    on the air, ``mac_dropped`` those the MAC dropped; ``beliefs`` per AUV
    [[neighbour id, x, y]..., [target x, y]] what its controller used.
    """
    return TickEntry(
        tick, float(t_s), _flat(pos_m), _flat(vel_mps), _flat(target_m),
        _flat(target_vel_mps), _flat(obstacles_m),
        None if accel_mps2 is None else _flat(accel_mps2), list(fates), list(sent or []),
        list(mac_dropped or []), beliefs or [], [bool(a) for a in active],
        list(events or []), final)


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
            fh.write(packer.pack(t.record()))

    def ticks_bytes(self) -> bytes:
        """The ticks as the file holds them (msgpack), for comparing two runs bit for bit."""
        return b"".join(msgpack.packb(t.record()) for t in self.ticks)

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
        ticks = [TickEntry.from_record(o) for o in objs[1:] if isinstance(o, dict) and "tick" in o]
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
