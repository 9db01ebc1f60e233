"""What a node's state machine hands back to its Zenoh loop.

A node (agent, channel, recorder) is a class fed the samples its bus
delivers, one at a time, that returns a ``Step``: what to publish, what to
log, whether to answer the world's start call and whether the world has
ended the run. Its ``main`` only moves samples in and steps out, so the
logic runs without a network (tests/test_fleet_machines*.py).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

from auvhunt.messages import Abort, End, Refuse


class Message(Protocol):
    def to_wire(self) -> bytes: ...


# What a node puts: a message (the bus encodes it as it leaves, maybe with
# others into one, fleet/batching.py) or its bytes.
Payload = bytes | Message
Put = tuple[str, Payload]


@dataclass
class Step:
    """The outcome of one sample.

    Attributes:
        puts: (key under the run's base, payload) to publish, in order.
        events: lines for the node's log (level 'event').
        ready: answer the world's start call (``Bus.ready``).
        end: the world's 'end' or 'abort', when this sample was it and it
            ends the node (for an agent also the world's 'refuse' of it).
    """

    puts: list[Put] = field(default_factory=list)
    events: list[str] = field(default_factory=list)
    ready: bool = False
    end: End | Abort | Refuse | None = None
