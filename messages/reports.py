"""What the world and the channel report each tick: the truth (``truth``),
the record's tick entry (``rec``, and the in-process record's objects) and
the channel's report (``chan``: packet fates, transmissions, MAC drops),
whose rows are read by name (``Fate``, ``TxRecord``, ``MacDrop``)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal, NamedTuple

import numpy as np

from auvhunt.messages.control import ChannelTelemetry, WorldTelemetry
from auvhunt.messages.fates import (
    DELIVERED,
    LOST_COLLISION,
    LOST_HALF_DUPLEX,
    LOST_IMPAIRMENT,
    LOST_RANGE,
    LOST_SNR,
    Fate,
    Fates,
    FatesMap,
    RangeLoss,
)
from auvhunt.messages.maps import (
    ANY,
    Check,
    MessageError,
    Sizes,
    WireMap,
    agent_id,
    agent_ids,
    agent_ranges,
    beliefs,
    boolean,
    bools_n,
    event_list,
    floats_2n,
    nat,
    nested,
    nothing,
    number,
    optional,
    sized,
    to_map_or_none,
    wire,
)
from auvhunt.messages.values import Event, JsonMap

__all__ = ["DELIVERED", "LOST_COLLISION", "LOST_HALF_DUPLEX", "LOST_IMPAIRMENT", "LOST_RANGE",
           "LOST_SNR", "OUTCOMES", "ChannelReport", "Fate", "Fates", "MacDrop", "Outcome",
           "RangeLoss", "TickEntry", "Truth", "TxRecord"]

Outcome = Literal["delivered", "lost_range", "lost_snr", "lost_collision", "lost_half_duplex",
                  "lost_impairment"]
OUTCOMES: tuple[Outcome, ...] = ("delivered", "lost_range", "lost_snr", "lost_collision",
                                 "lost_half_duplex", "lost_impairment")


class TxRecord(NamedTuple):
    """A packet put on the air (for the record and the 'sent' count)."""

    sender: int
    seq: int
    start_s: float
    airtime_s: float
    size_bytes: int


class MacDrop(NamedTuple):
    """A packet the MAC dropped before it went on the air."""

    sender: int
    seq: int


def outcome(v: Any, _: Sizes = ANY) -> int:
    if not (isinstance(v, int) and not isinstance(v, bool) and 0 <= v < len(OUTCOMES)):
        raise MessageError(f"expected an outcome code below {len(OUTCOMES)}, got {v!r}")
    return v


def rows(kind: type[Any], *checks: Check) -> Check:
    """A list of rows, each a list of len(checks) values, kept as ``kind``."""
    def one(r: Any, s: Sizes) -> Any:
        if not isinstance(r, list) or len(r) != len(checks):
            raise MessageError(f"a {kind.__name__} row is not a list of {len(checks)}")
        return kind(*(c(x, s) for c, x in zip(checks, r, strict=True)))
    return sized(one)


def listed(rows_: list[Any]) -> list[list[Any]]:
    return [list(r) for r in rows_]


def _fates(v: Any, s: Sizes) -> Fates:
    """``Fates.to_wire()``'s map: fate rows (6 values) and runs of range
    losses (5 values), their times by index. Checked field by field inline:
    the recorder reads one every tick, and the generic row checks cost it
    several microseconds a row."""
    if not (isinstance(v, dict) and len(v) == 2 and isinstance(v.get("times"), list)
            and isinstance(v.get("rows"), list)):
        raise MessageError("expected a map of times and rows")
    times = [number(t) for t in v["times"]]
    nt = len(times)
    n = s.n if s.n is not None else 1 << 62
    out = Fates()
    for r in v["rows"]:
        if type(r) is not list or len(r) not in (5, 6):
            raise MessageError(f"a fate row {r!r} is not a list of 6 (a fate) or 5 (a run)")
        if len(r) == 6:
            sender, seq, receiver, code, made, got = r
            _ids_ok(r, (sender, receiver), seq, n)
            if type(code) is not int or not 0 <= code < len(OUTCOMES):
                raise MessageError(f"expected an outcome code below {len(OUTCOMES)}, "
                                   f"got {code!r}")
            if type(made) is not int or not 0 <= made < nt or not (
                    got is None or (type(got) is int and 0 <= got < nt)):
                raise MessageError(f"expected an index of times, got {r[4:]!r}")
            out.append(Fate(sender, seq, receiver, code, times[made],
                            None if got is None else times[got]))
        else:
            sender, seq, first, last, made = r
            _ids_ok(r, (sender, first, last), seq, n)
            if type(made) is not int or not 0 <= made < nt:
                raise MessageError(f"expected an index of times, got {made!r}")
            if not first <= last or sender in (first, last):
                raise MessageError(f"a range-loss run {r!r} ends at its sender or is empty")
            out.add_run(sender, seq, first, last, times[made])
    return out


def _ids_ok(row: list[Any], agents: tuple[Any, ...], seq: Any, n: int) -> None:
    """A fate row's agent ids (below ``n``) and sequence number (``type is
    int``: a boolean is not one)."""
    for a in agents:
        if type(a) is not int or not 0 <= a < n:
            raise MessageError(f"expected an agent id, got {a!r} in {row!r}")
    if type(seq) is not int or seq < 0:
        raise MessageError(f"expected a non-negative integer, got {seq!r} in {row!r}")


def _fate_rows(f: Fates | list[Fate]) -> FatesMap:
    return Fates.of(f).to_wire()
SENT = rows(TxRecord, agent_id, nat, number, number, nat)
MAC_DROPPED = rows(MacDrop, agent_id, nat)

FATES_DOC = ("map: `times` (s, each once) and `rows`: [sender, seq, receiver, outcome (0 "
             "delivered, then `OUTCOMES` of messages/reports.py), made, arrived or nil] "
             "per fate, [sender, seq, first, last, made] per run of lost_range at "
             "receivers first..last but the sender; made and arrived index `times`")
SENT_DOC = "[sender, seq, start (s), airtime (s), bytes]"
MAC_DOC = "[sender, seq]"


@dataclass(slots=True)
class Truth(WireMap):
    """The world's truth at the start of a tick, for the channel."""

    KEY = "truth"

    tick: int = wire("", nat)
    t: float = wire("s", number)
    pos: list[float] = wire("2n floats: x0, y0, x1, ...; m", floats_2n)
    active: list[bool] = wire("n booleans", bools_n)
    late_before: list[int] = wire("agents late in the tick before", agent_ids)
    groups: list[list[int]] = wire("[[first, last], ...]: the processes that host "
                                   "several agents (`--agents-per-process`), whose "
                                   "`obs` and `inbox` travel as one batch", agent_ranges)

    @property
    def spans(self) -> list[tuple[int, int]]:
        """``groups`` as (first, last) pairs."""
        return [(a, b) for a, b in self.groups]

    @property
    def pos_m(self) -> np.ndarray:
        """(n, 2) positions."""
        return np.asarray(self.pos, dtype=float).reshape(-1, 2)

    @property
    def active_mask(self) -> np.ndarray:
        return np.asarray(self.active, dtype=bool)


@dataclass(slots=True)
class ChannelReport(WireMap):
    """What the channel did in one tick: the fates it settled by the tick's
    start, the packets it put on the air and those its MAC dropped."""

    KEY = "chan"

    tick: int = wire("", nat)
    fates: Fates = wire(FATES_DOC, _fates, _fate_rows)
    sent: list[TxRecord] = wire(SENT_DOC, SENT, listed)
    mac_dropped: list[MacDrop] = wire(MAC_DOC, MAC_DROPPED, listed)
    telemetry: ChannelTelemetry | None = wire(
        "the channel's wall-clock telemetry of the tick (map, below), for "
        "`telemetry.jsonl`; nil when there is none; not in the record",
        nested(ChannelTelemetry), to_map_or_none, compare=False, default=None)


def _no_fates(v: Any, s: Sizes) -> Fates:
    if v != {"times": [], "rows": []}:
        raise MessageError("expected no fates (empty times and rows)")
    return Fates()


def _obstacles(s: Sizes) -> int | None:
    return None if s.m is None else 2 * s.m


@dataclass(slots=True)
class TickEntry(WireMap):
    """One tick of the record: truth, commands, channel activity, beliefs
    and events. On ``rec`` the world sends it with ``final`` and without the
    channel's part (the recorder merges the tick's ``chan``); ``record()`` is
    the object the record keeps."""

    KEY = "rec"

    tick: int = wire("", nat)
    t: float = wire("s", number)
    pos: list[float] = wire("2n, m", floats_2n)
    vel: list[float] = wire("2n, m/s", floats_2n)
    target: list[float] = wire("2, m", sized(number, lambda s: 2))
    target_vel: list[float] = wire("2, m/s", sized(number, lambda s: 2))
    obstacles: list[float] = wire("2m, m", sized(number, _obstacles))
    accel: list[float] | None = wire("2n commands, m/s^2; nil on the final entry",
                                     optional(floats_2n))
    fates: Fates = wire("empty here; in the record, as on `chan`", _no_fates,
                        _fate_rows)
    sent: list[TxRecord] = wire("[] here; in the record, as on `chan`", nothing, listed)
    mac_dropped: list[MacDrop] = wire("[] here; in the record, as on `chan`", nothing,
                                      listed)
    beliefs: list[Any] = wire("n, as on `cmd`; [] on the final entry", beliefs)
    active: list[bool] = wire("n booleans", bools_n)
    events: list[Event] = wire(
        "maps with `tick` and `event`: `agent_lost`, `command_late`, `collision`, "
        "`safety_breach`", event_list)
    final: bool = wire("the episode's last entry; not in the record", boolean,
                       compare=False)
    telemetry: WorldTelemetry | None = wire(
        "the world's wall-clock telemetry of the tick (map, below), for "
        "`telemetry.jsonl`; nil on the final entry; not in the record",
        nested(WorldTelemetry), to_map_or_none, compare=False, default=None)

    def record(self) -> JsonMap:
        """The record's object of this tick (the map without ``final`` and
        ``telemetry``)."""
        out = self.to_map()
        del out["final"], out["telemetry"]
        return out

    @classmethod
    def from_record(cls, d: dict[str, Any]) -> TickEntry:
        """A tick as a record file holds it (written by ``record()``; read
        back as the file's own, unchecked), its rows read by name."""
        return cls(d["tick"], d["t"], d["pos"], d["vel"], d["target"], d["target_vel"],
                   d["obstacles"], d["accel"], Fates.from_wire(d["fates"]),
                   [TxRecord(*x) for x in d["sent"]], [MacDrop(*x) for x in d["mac_dropped"]],
                   d["beliefs"], d["active"], d["events"], False)
