"""The wire messages: every message that crosses a boundary between world,
channel and brains (``auvhunt.messages.wire``), each with its msgpack form."""

from auvhunt.messages.wire import (
    NO_TARGET,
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

__all__ = ["NO_TARGET", "Command", "Contacts", "Inbox", "MessageError", "Observation", "Outbox",
           "Packet", "PacketBatch", "TargetFix", "inbox_wire", "m_to_cm", "make_packet", "s_to_ms",
           "valid_belief"]
