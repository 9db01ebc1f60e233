"""Messages that travel as msgpack maps: one dataclass per key, its fields
the map's keys in order, each with its doc and its check.

A ``WireMap`` gives ``to_wire`` (the map, in field order, as msgpack),
``from_wire`` (decode, then check every key: a missing, unknown or malformed
one is a MessageError that names it) and the row of the payload table of
docs/distributed.md (``messages.payload_markdown``). Checks that depend on
the fleet take its ``Sizes`` (``n`` AUVs, ``m`` obstacles; None: any size).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, ClassVar, Self

import msgpack

from auvhunt.messages.values import Event
from auvhunt.messages.wire import MessageError, valid_belief


@dataclass(frozen=True, slots=True)
class Sizes:
    """What a payload's sizes are checked against: ``n`` AUVs, ``m``
    obstacles (None: not checked)."""

    n: int | None = None
    m: int | None = None


ANY = Sizes()  # sizes not checked

Check = Callable[[Any, Sizes], Any]  # the value as the class keeps it, or MessageError


def wire(doc: str, check: Check, encode: Callable[[Any], Any] | None = None,
         compare: bool = True, default: Any = dataclasses.MISSING) -> Any:
    """A field of a map message: ``doc`` for the payload table, ``check`` for
    ``from_wire``, ``encode`` (if the class keeps it otherwise) for ``to_wire``;
    ``compare=False`` for what says how it travelled, not what it holds;
    ``default`` for a field the class may be made without (it still travels)."""
    return dataclasses.field(metadata={"doc": doc, "check": check, "encode": encode},
                             compare=compare, default=default)


def unpack(data: bytes, what: str) -> Any:
    """The msgpack object in ``data``, or MessageError."""
    try:
        return msgpack.unpackb(data, raw=False)
    except Exception as exc:  # msgpack raises several unrelated types
        raise MessageError(f"{what}: not msgpack: {exc}") from None


class WireMap:
    """A message that is a msgpack map (see the module's docstring)."""

    KEY: ClassVar[str]  # its key under auvhunt/<run>/, as the payload table names it

    def to_map(self) -> dict[str, Any]:
        """The map as it goes on the wire, keys in field order."""
        out = {}
        for f in dataclasses.fields(self):  # type: ignore[arg-type]
            v, enc = getattr(self, f.name), f.metadata["encode"]
            out[f.name] = v if enc is None else enc(v)
        return out

    def to_wire(self) -> bytes:
        return msgpack.packb(self.to_map())  # type: ignore[no-any-return]

    @classmethod
    def from_map(cls, obj: Any, sizes: Sizes = ANY) -> Self:
        """Check a decoded map; MessageError names the first thing wrong."""
        what = cls.KEY
        if not isinstance(obj, dict):
            raise MessageError(f"{what}: expected a map, got {type(obj).__name__}")
        names = [f.name for f in dataclasses.fields(cls)]  # type: ignore[arg-type]
        missing = [k for k in names if k not in obj]
        unknown = sorted(map(str, set(obj) - set(names)))
        if missing or unknown:
            raise MessageError(f"{what}: " + "; ".join(
                ([f"missing {', '.join(missing)}"] if missing else [])
                + ([f"unknown {', '.join(unknown)}"] if unknown else [])))
        values = {}
        for f in dataclasses.fields(cls):  # type: ignore[arg-type]
            try:
                values[f.name] = f.metadata["check"](obj[f.name], sizes)
            except MessageError as exc:
                raise MessageError(f"{what}.{f.name}: {exc}") from None
        return cls(**values)

    @classmethod
    def from_wire(cls, data: bytes, sizes: Sizes = ANY) -> Self:
        return cls.from_map(unpack(data, cls.KEY), sizes)

    @classmethod
    def field_docs(cls) -> str:
        """The fields as the payload table gives them: `name` (doc); ..."""
        return "; ".join(f"`{f.name}` ({f.metadata['doc']})" if f.metadata["doc"]
                         else f"`{f.name}`"
                         for f in dataclasses.fields(cls))  # type: ignore[arg-type]


# -- checks -------------------------------------------------------------------

def _is_int(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def nat(v: Any, _: Sizes = ANY) -> int:
    """A non-negative integer."""
    if not (_is_int(v) and v >= 0):
        raise MessageError(f"expected a non-negative integer, got {v!r}")
    return int(v)


def agent_id(v: Any, sizes: Sizes) -> int:
    """An agent id of the fleet."""
    if not (_is_int(v) and v >= 0 and (sizes.n is None or v < sizes.n)):
        raise MessageError(f"expected an agent id, got {v!r}")
    return int(v)


def number(v: Any, _: Sizes = ANY) -> float:
    """A finite float."""
    if not (isinstance(v, float) and math.isfinite(v)):
        raise MessageError(f"expected a finite float, got {v!r}")
    return v


def text(v: Any, _: Sizes = ANY) -> str:
    if not isinstance(v, str):
        raise MessageError(f"expected a string, got {v!r}")
    return v


def boolean(v: Any, _: Sizes = ANY) -> bool:
    if not isinstance(v, bool):
        raise MessageError(f"expected a boolean, got {v!r}")
    return v


def nested(cls: type[WireMap]) -> Check:
    """None, or a map that ``cls`` takes (its errors named within the field)."""
    def check(v: Any, s: Sizes) -> Any:
        if v is None:
            return None
        try:
            return cls.from_map(v, s)
        except MessageError as exc:
            msg = str(exc)
            for own in (f"{cls.KEY}.", f"{cls.KEY}: "):
                msg = msg.removeprefix(own)
            raise MessageError(msg) from None
    return check


def to_map_or_none(v: WireMap | None) -> dict[str, Any] | None:
    return None if v is None else v.to_map()


def optional(check: Check) -> Check:
    """None, or what ``check`` takes."""
    return lambda v, s: None if v is None else check(v, s)


def sized(check: Check, size: Callable[[Sizes], int | None] = lambda s: None) -> Check:
    """A list of values that ``check`` takes, ``size(sizes)`` of them when
    that is known."""
    def run(v: Any, s: Sizes) -> list[Any]:
        want = size(s)
        if not isinstance(v, list) or (want is not None and len(v) != want):
            raise MessageError(f"expected a list of {'some' if want is None else want}")
        return [check(x, s) for x in v]
    return run


def per_agent(s: Sizes) -> int | None:
    return None if s.n is None else 2 * s.n


floats_2n = sized(number, per_agent)
bools_n = sized(boolean, lambda s: s.n)
agent_ids = sized(agent_id)


def agent_range(v: Any, s: Sizes) -> list[int]:
    """[first, last]: the agents first .. last (first < last) of one process."""
    if not (isinstance(v, list) and len(v) == 2):
        raise MessageError(f"expected [first, last] agent ids, got {v!r}")
    first, last = agent_id(v[0], s), agent_id(v[1], s)
    if first >= last:
        raise MessageError(f"expected first < last, got {v!r}")
    return [first, last]


def one_range(v: Any, s: Sizes) -> list[int]:
    """[] (a process of one agent) or [first, last] (``agent_range``)."""
    return [] if v == [] else agent_range(v, s)


agent_ranges = sized(agent_range)


def mapping(v: Any, _: Sizes = ANY) -> dict[str, Any]:
    """A map with string keys (kept as it is)."""
    if not isinstance(v, dict) or not all(isinstance(k, str) for k in v):
        raise MessageError("expected a map with string keys")
    return v


def ms_by_agent(v: Any, s: Sizes) -> dict[str, float]:
    """{agent id as a string: ms}."""
    m = mapping(v, s)
    for k, x in m.items():
        if not (k.isdigit() and (s.n is None or int(k) < s.n)):
            raise MessageError(f"{k!r} is not an agent id")
        number(x)
    return m


def valid_events(events: Any) -> bool:
    """A list of events, each a map with a ``tick`` and an ``event`` name."""
    return isinstance(events, list) and all(
        isinstance(e, dict) and _is_int(e.get("tick")) and e["tick"] >= 0
        and isinstance(e.get("event"), str) for e in events)


def event_list(v: Any, _: Sizes = ANY) -> list[Event]:
    if not valid_events(v):
        raise MessageError("expected events: maps with a tick and an event name")
    return v  # type: ignore[no-any-return]


def beliefs(v: Any, s: Sizes) -> list[Any]:
    """Every AUV's belief (none on the final entry), as ``Command.belief``."""
    if not (isinstance(v, list) and (s.n is None or len(v) in (0, s.n))
            and all(valid_belief(b, s.n) for b in v)):
        raise MessageError("expected a belief per AUV")
    return v


def nothing(v: Any, _: Sizes = ANY) -> list[Any]:
    """An empty list (what another node's message fills in)."""
    if v != []:
        raise MessageError("expected an empty list")
    return []
