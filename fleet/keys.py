"""The run's key expressions, its control messages and their signature.

Key expressions, all under ``auvhunt/<run>/``: ``obs/<i>``, ``inbox/<i>``,
``cmd/<i>``, ``tx/<i>`` (per agent), ``truth`` and ``rec`` (world), ``chan``
(channel), ``ctl`` (control: start, end, abort), ``stats/<role>/<i>`` (each
node's counts) and liveliness tokens ``alive/<role>/<i>``.
"""

from __future__ import annotations

import hashlib
import hmac
from typing import Any

import msgpack

from auvhunt.fleet.names import NodeName
from auvhunt.messages import MessageError

# A secret of the run shared by its nodes out of band (the launcher passes its
# own to the nodes it starts; nodes started by hand take it from here): the
# world signs every 'ctl' with it, and the others drop a 'ctl' it did not sign.
RUN_KEY_ENV = "AUVHUNT_RUN_KEY"


def ctl_mac(key: bytes, payload: bytes) -> bytes:
    """The world's signature of a 'ctl' payload (HMAC-SHA256 under the run key)."""
    return hmac.new(key, payload, hashlib.sha256).digest()


def signed(key: bytes, payload: bytes, mark: bytes | None) -> bool:
    """Whether ``mark`` (a sample's attachment) is the run key's signature of
    ``payload``."""
    return mark is not None and hmac.compare_digest(mark, ctl_mac(key, payload))


class Keys:
    """The key expressions of run ``run_id``: ``keys("cmd", 3)`` is
    ``auvhunt/<run_id>/cmd/3``."""

    def __init__(self, run_id: str) -> None:
        self.base = f"auvhunt/{run_id}"

    def __call__(self, *parts: object) -> str:
        return "/".join([self.base, *map(str, parts)])

    def alive(self, role: str, index: int = 0) -> str:
        return self(f"alive/{NodeName(role, index).key}")


def decode_map(payload: bytes, required: tuple[str, ...]) -> dict[str, Any]:
    """A msgpack map with the given keys, or MessageError."""
    try:
        obj = msgpack.unpackb(payload, raw=False)
    except Exception as exc:
        raise MessageError(f"not msgpack: {exc}") from None
    if not isinstance(obj, dict) or any(k not in obj for k in required):
        raise MessageError(f"expected a map with {', '.join(required)}")
    return obj


def is_final(payload: bytes) -> bool:
    """Whether a 'ctl' payload is an 'end' or an 'abort' (a malformed one is
    the node's own decoding to count)."""
    try:
        return decode_map(payload, ("type",))["type"] in ("end", "abort")
    except MessageError:
        return False
