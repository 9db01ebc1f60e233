"""The wire messages: every message that crosses a boundary between the
world, the channel, the brains and the fleet's nodes, each with its msgpack
form: ``wire`` (observations, commands, packets), ``reports`` (truth, the
record's tick entry, the channel's report), ``control`` (``ctl``, ``ready``,
``stats``, telemetry); ``payload_markdown`` is their table in
docs/distributed.md."""

from auvhunt.messages.control import (
    Abort,
    ChannelTelemetry,
    Control,
    End,
    NetFault,
    Ready,
    Refuse,
    Rejoin,
    Spread,
    Start,
    Stats,
    TelemetrySummary,
    WorldTelemetry,
    control_from_wire,
    is_final,
)
from auvhunt.messages.maps import Sizes, valid_events
from auvhunt.messages.reports import (
    OUTCOMES,
    ChannelReport,
    Fate,
    Fates,
    MacDrop,
    Outcome,
    RangeLoss,
    TickEntry,
    Truth,
    TxRecord,
)
from auvhunt.messages.table import payload_markdown
from auvhunt.messages.values import Event, Json, JsonMap, Row, Scalar, Value
from auvhunt.messages.wire import (
    NO_TARGET,
    BeliefRow,
    Command,
    Contacts,
    Inbox,
    MessageError,
    Observation,
    Outbox,
    Packet,
    PacketBatch,
    TargetFix,
    inbox_wire,
    m_to_cm,
    make_packet,
    s_to_ms,
    valid_belief,
)

__all__ = ["NO_TARGET", "OUTCOMES", "Abort", "NetFault", "Refuse", "Rejoin", "BeliefRow",
           "ChannelReport", "ChannelTelemetry",
           "Command", "Contacts", "Control", "End", "Event", "Fate", "Fates", "Inbox", "Json",
           "JsonMap",
           "MacDrop", "MessageError", "Observation", "Outbox", "Outcome", "Packet", "PacketBatch",
           "RangeLoss", "Ready", "Row", "Scalar", "Sizes", "Spread", "Start", "Stats", "TargetFix",
           "TelemetrySummary", "TickEntry", "Truth", "TxRecord", "Value", "WorldTelemetry",
           "control_from_wire", "inbox_wire", "is_final", "m_to_cm", "make_packet",
           "payload_markdown", "s_to_ms", "valid_belief", "valid_events"]
