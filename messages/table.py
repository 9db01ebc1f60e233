"""The payload table of docs/distributed.md, made from the message classes
(tests/test_messages.py checks that the document has it as made here)."""

from __future__ import annotations

from auvhunt.messages import batch, columns
from auvhunt.messages.control import (
    ChannelTelemetry,
    Ready,
    Stats,
    WorldTelemetry,
    control_docs,
)
from auvhunt.messages.maps import WireMap
from auvhunt.messages.reports import ChannelReport, TickEntry, Truth
from auvhunt.messages.wire import Command, Inbox, Observation, Outbox

HEAD = "| key | msgpack | fields |\n|---|---|---|\n"


def _row(keys: list[str], kind: str, fields: str) -> str:
    return f"| {', '.join(f'`{k}`' for k in keys)} | {kind} | {fields} |\n"


def _map(cls: type[WireMap]) -> str:
    return _row([cls.KEY], "map", cls.field_docs())


def _field(cls: type[WireMap], holder: str) -> str:
    """A map that travels as a field of another message, not on a key."""
    return (f"| `telemetry` of `{holder}` (a field, not a key) | map or nil | "
            f"{cls.field_docs()} |\n")


def payload_markdown() -> str:
    """Every wire key's row, in the order of a tick: key, msgpack type, fields."""
    return HEAD + "".join([
        _map(Truth),
        _row([Observation.KEY], "array", Observation.FIELDS),
        _row([Inbox.KEY, Outbox.KEY], "array", Inbox.FIELDS),
        _row([Command.KEY], "array", Command.FIELDS),
        _row(list(batch.KEYS), "array", batch.FIELDS),
        _row(["in/<a>-<b>"], "array", columns.IN_FIELDS),
        _row(["out/<a>-<b>"], "array", columns.OUT_FIELDS),
        _map(TickEntry),
        _map(ChannelReport),
        _row(["ctl"], "map", control_docs()),
        _map(Ready),
        _map(Stats),
        _field(WorldTelemetry, "rec"),
        _field(ChannelTelemetry, "chan"),
    ])
