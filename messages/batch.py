"""Several agents' messages as one sample: with ``launch --agents-per-process``
the agents ``a`` .. ``b`` of one process get their observations and inboxes,
and send their commands and packets, as one message each per tick on
``obs/<a>-<b>``, ``inbox/<a>-<b>``, ``cmd/<a>-<b>`` and ``tx/<a>-<b>``
instead of one per agent: a distributed tick is a chain of small messages,
and most of a message's cost is the message itself, not what it holds
(docs/benchmarks.md, section 5).

Each part is one agent's message exactly as it travels on the agent's own
key, with the signature its sample's attachment would carry there (``cmd``;
nil for the others): the receiving bus splits a batch back into the samples
of the agents' own keys (fleet/bus.py), so the nodes see what they would
see from one process per agent.

A world that hosts the channel (``launch --hub``, fleet/hub.py) sends a
process of agents its tick as one message, ``in/<a>-<b>``: the agents'
observations and inboxes together; a process that got its tick so answers
with one, ``out/<a>-<b>``: its agents' packets and commands. These two hold
columns, not parts (messages/columns.py)."""

from __future__ import annotations

from typing import Any

import msgpack

from auvhunt.messages.maps import unpack
from auvhunt.messages.wire import MessageError

KINDS = ("obs", "inbox", "cmd", "tx")  # the per-agent keys that travel in batches
KEYS = tuple(f"{kind}/<a>-<b>" for kind in KINDS)
FIELDS = ("[[agent, its message as on `<kind>/<agent>` (bytes), its signature as "
          "there (bytes; `cmd` only) or nil], ...], the agents a .. b of one process "
          "(`--agents-per-process`); the world's `truth` lists these processes")

# a process's whole tick as one message, in columns (messages/columns.py)
MIXED = {"in": ("obs", "inbox"), "out": ("tx", "cmd")}

Part = tuple[int, bytes, bytes | None]


def batch_wire(parts: list[Part]) -> bytes:
    """The parts as one payload, in order."""
    return msgpack.packb([[agent, payload, sign] for agent, payload, sign in parts])


def batch_parts(data: bytes, first: int, last: int) -> list[Part]:
    """The parts of a batch put on ``<kind>/<first>-<last>``; MessageError for
    a malformed one or a part of an agent outside ``first`` .. ``last``."""
    return _parts(unpack(data, "batch"), first, last)


def _parts(raw: Any, first: int, last: int) -> list[Part]:
    if not isinstance(raw, list):
        raise MessageError("batch: expected an array of parts")
    parts: list[Part] = []
    for part in raw:
        if not (type(part) is list and len(part) == 3 and type(part[1]) is bytes
                and (part[2] is None or type(part[2]) is bytes)):
            raise MessageError("batch: a part is not [agent, bytes, bytes or nil]")
        agent = part[0]
        if type(agent) is not int or not first <= agent <= last:  # a bool is no int here
            raise MessageError(f"batch: agent {agent!r} is not in {first}-{last}")
        parts.append((agent, part[1], part[2]))
    return parts
