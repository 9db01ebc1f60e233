"""The fleet's control messages: the world's ``ctl`` (``Start``, ``End``,
``Abort``; signed by the fleet, fleet/keys.py), each node's answer
``Ready`` and its counts ``Stats``, and the wall-clock telemetry of the
world and the channel (carried in ``rec`` and ``chan``)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar, Self, TypedDict

from auvhunt.messages.maps import (
    ANY,
    MessageError,
    Sizes,
    WireMap,
    agent_ids,
    bools_n,
    event_list,
    mapping,
    ms_by_agent,
    nat,
    number,
    one_range,
    optional,
    sized,
    text,
    unpack,
    wire,
)
from auvhunt.messages.values import Event, JsonMap


class Spread(TypedDict):
    """Wall times of one kind (ms): mean, 95th percentile, max; None when none came."""

    mean: float | None
    p95: float | None
    max: float | None


class TelemetrySummary(TypedDict, total=False):
    """The world's telemetry over a run (fleet/telemetry.py), in its ``end``:
    when each agent's commands reached it (by agent id), the ticks' wall
    time, and its events (stalls, liveliness). ``End`` checks only that it
    is a map: a reader takes each key with a default."""

    command_arrival_ms: dict[str, Spread]
    tick_ms: Spread
    events: list[Event]


class ControlMessage(WireMap):
    """A ``ctl`` message: a map whose first key ``type`` says which."""

    KEY = "ctl"
    TYPE: ClassVar[str]

    def to_map(self) -> dict[str, Any]:
        return {"type": self.TYPE, **super().to_map()}

    @classmethod
    def from_map(cls, obj: Any, sizes: Sizes = ANY) -> Self:
        if not isinstance(obj, dict) or obj.get("type") != cls.TYPE:
            raise MessageError(f"ctl: expected a map of type {cls.TYPE!r}")
        return super().from_map({k: v for k, v in obj.items() if k != "type"}, sizes)


def node_labels(v: Any, _: Sizes = ANY) -> list[str]:
    """A list of node labels ('agent 3', 'channel', ...)."""
    if not isinstance(v, list) or not all(isinstance(x, str) for x in v):
        raise MessageError(f"expected a list of node names, got {v!r}")
    return list(v)


@dataclass(frozen=True, slots=True)
class Start(ControlMessage):
    """The world's start call, repeated until every node answers ``Ready``."""

    TYPE = "start"


@dataclass(frozen=True, slots=True)
class End(ControlMessage):
    """The world's end of the run; the recorder keeps it in the footer."""

    TYPE = "end"

    final_tick: int = wire("the final entry's tick", nat)
    completion_step: int | None = wire("nil: not completed", optional(nat))
    compute_time_s: float = wire("CPU time in the brains, over the run", number)
    events: list[Event] = wire("the record's, over the run", event_list)
    stale_commands: int = wire("real-time clock: came after their tick", nat)
    duplicate_commands: list[int] = wire("per agent", sized(nat, lambda s: s.n))
    late_before: list[int] = wire("agents late in the final tick", agent_ids)
    telemetry: TelemetrySummary = wire("the world's summary: `command_arrival_ms`, "
                                     "`tick_ms`, `events`", mapping)
    first_tick_wall: float = wire("Unix time, s", number)
    end_wall: float = wire("Unix time, s", number)
    impostor_commands: list[int] = wire("per agent: commands not signed with the key "
                                        "its `ready` pinned", sized(nat, lambda s: s.n))
    duplicate_identities: list[str] = wire("nodes that answered with a second command "
                                           "key, or (secure mode) whose commands "
                                           "came unsigned: a second peer of theirs",
                                           node_labels)
    hosts: dict[str, str] = wire("node key -> its host, from its `ready` (a node lost "
                                 "for good sends no counts at the end)", mapping)


@dataclass(frozen=True, slots=True)
class Abort(ControlMessage):
    """The world stops the run; every node says why and exits 1."""

    TYPE = "abort"

    reason: str = wire("", text)


@dataclass(frozen=True, slots=True)
class Rejoin(ControlMessage):
    """The world's call to an agent it had lost and hears again (a restarted
    process, a host whose link came back): answer ``Ready`` and take up the
    ticks again from the first observation that comes; the channel hands out
    the agent's inboxes again from ``tick``."""

    TYPE = "rejoin"

    agent: int = wire("the agent called back", nat)
    tick: int = wire("the earliest tick it may be active again", nat)


@dataclass(frozen=True, slots=True)
class Refuse(ControlMessage):
    """The world's answer to an agent it called back but will not take again
    (its ``ready`` runs another scenario): that agent ends, saying why, and
    exits 1; every other node lets it pass."""

    TYPE = "refuse"

    agent: int = wire("the agent refused", nat)
    reason: str = wire("why, for its log", text)


@dataclass(frozen=True, slots=True)
class NetFault(ControlMessage):
    """The world's start of a scripted network fault (a scenario's 'delay',
    'loss' or 'partition'); every node's bus applies it to what it receives,
    for ``duration_s`` of its own wall clock (fleet/netfaults.py)."""

    TYPE = "fault"

    tick: int = wire("the tick it begins", nat)
    kind: str = wire("`delay`, `loss` or `partition`", text)
    nodes: list[str] = wire("delay, loss: the senders it touches; partition: one side",
                            node_labels)
    duration_s: float = wire("s, wall clock", number)
    delay_ms: float = wire("delay: how long each message is held", number)
    probability: float = wire("loss: the share of messages dropped", number)


# Every 'ctl' type; a node's own code sees only Start, End, Abort, Rejoin and
# Refuse (a node's bus takes a NetFault before it, fleet/bus.py).
CONTROLS: tuple[type[ControlMessage], ...] = (Start, End, Abort, Rejoin, Refuse, NetFault)
Control = Start | End | Abort | Rejoin | Refuse
NODE_CONTROLS: tuple[type[ControlMessage], ...] = (Start, End, Abort, Rejoin, Refuse)


def control_from_wire(data: bytes, sizes: Sizes = ANY) -> Control:
    """The ``ctl`` message in ``data``; MessageError names what is wrong."""
    obj = unpack(data, "ctl")
    kind = control_kind(obj)
    for c in NODE_CONTROLS:
        if c.TYPE == kind:
            return c.from_map(obj, sizes)  # type: ignore[return-value]
    raise MessageError(f"ctl: unknown type {kind!r} (expected one of "
                       f"{', '.join(c.TYPE for c in NODE_CONTROLS)})")


def control_kind(obj: Any) -> str | None:
    """The ``type`` of a decoded ``ctl`` map, None if it has none."""
    kind = obj.get("type") if isinstance(obj, dict) else None
    return kind if isinstance(kind, str) else None


def is_final(payload: bytes) -> bool:
    """Whether a ``ctl`` payload says 'end' or 'abort' (only its type is read:
    the node's own decoding counts a malformed one)."""
    try:
        return control_kind(unpack(payload, "ctl")) in (End.TYPE, Abort.TYPE)
    except MessageError:
        return False


def control_docs() -> str:
    """The ``ctl`` row's fields for the payload table."""
    parts = [f"`{c.TYPE}`" + (f" (with {c.field_docs()})" if c.field_docs() else "")
             for c in CONTROLS]
    return ("`type`: " + ", ".join(parts[:-1]) + f" or {parts[-1]}; signed with the run "
            "key (below) as the sample's attachment")


@dataclass(frozen=True, slots=True)
class Ready(WireMap):
    """A node's answer to the world's start call."""

    KEY = "ready/<role>/<i>"

    digest: str = wire("of the node's scenario", text)
    values: JsonMap = wire("the scenario, to name what differs", mapping)
    cmd_key: str = wire("an agent's key that signs each of its `cmd` (hex, made at "
                        "start-up; '' for the other nodes)", text)
    host: str = wire("the node's host as the world sees it (its address towards the "
                     "world)", text)
    group: list[int] = wire("[first, last]: the agents its process hosts "
                            "(`--agents-per-process`); [] for a process of one", one_range)


@dataclass(frozen=True, slots=True)
class Stats(WireMap):
    """A node's counts of what it refused, at the end (the record's footer)."""

    KEY = "stats/<role>/<i>"

    role: str = wire("", text)
    index: int = wire("", nat)
    dropped: int = wire("malformed or too far ahead", nat)
    duplicates: int = wire("a second message of a key and tick", nat)
    foreign_ctl: int = wire("a 'ctl' the world did not send", nat)
    host: str = wire("the address it reached the world from", text)
    events: list[Event] = wire("its telemetry events: the channel's stalls",
                                        event_list)

    def counts(self) -> dict[str, int]:
        return {"dropped": self.dropped, "duplicates": self.duplicates,
                "foreign_ctl": self.foreign_ctl}


@dataclass(frozen=True, slots=True)
class WorldTelemetry(WireMap):
    """The world's wall-clock view of one tick (``telemetry.jsonl``); it
    travels inside the tick's ``rec`` entry, not as a message of its own."""

    KEY = "rec.telemetry"

    tick: int = wire("", nat)
    tick_ms: float = wire("the exchange's wall time", number)
    arrival_ms: dict[str, float] = wire("{agent: ms after the tick's start when its "
                                        "command came}", ms_by_agent)
    late: list[int] = wire("agents not in by the deadline", agent_ids)
    active: list[bool] = wire("n booleans", bools_n)


@dataclass(frozen=True, slots=True)
class ChannelTelemetry(WireMap):
    """How long the channel waited for one tick's packets (``telemetry.jsonl``);
    it travels inside the tick's ``chan`` report."""

    KEY = "chan.telemetry"

    tick: int = wire("", nat)
    outbox_ms: dict[str, float] = wire("{agent: ms after the tick's `truth` reached the "
                                       "channel when its packets came}", ms_by_agent)
