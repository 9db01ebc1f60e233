"""The run's key expressions, its control messages and their signature.

Key expressions, all under ``auvhunt/<run>/``: ``obs/<i>``, ``inbox/<i>``,
``cmd/<i>``, ``tx/<i>`` (per agent), ``truth`` and ``rec`` (world), ``chan``
(channel), ``ctl`` (control: start, end, abort), ``stats/<role>/<i>`` (each
node's counts) and liveliness tokens ``alive/<role>/<i>``; their payloads are
the classes of ``auvhunt.messages``.
"""

from __future__ import annotations

import hmac

from auvhunt.fleet.names import NodeName

# A secret of the run shared by its nodes out of band (the launcher passes its
# own to the nodes it starts; nodes started by hand take it from here): the
# world signs every 'ctl' with it, and the others drop a 'ctl' it did not sign.
RUN_KEY_ENV = "AUVHUNT_RUN_KEY"
LAUNCHER_PID_ENV = "AUVHUNT_LAUNCHER_PID"  # a node started by a launcher ends with it
PROFILE_ENV = "AUVHUNT_PROFILE"  # a folder: each node writes its profile there
CPU_ENV = "AUVHUNT_CPU"  # a CPU's number: the node runs on it alone (launch --pin-cores)


def ctl_mac(key: bytes, payload: bytes) -> bytes:
    """The world's signature of a 'ctl' payload (HMAC-SHA256 under the run
    key), and an agent's of each command under its own key."""
    # the one-shot form: half the time of hmac.new(...).digest(), the same bytes
    return hmac.digest(key, payload, "sha256")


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
