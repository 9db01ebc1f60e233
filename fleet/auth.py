"""Commands the world believes: each agent signs its ``cmd`` with a key of
its own, made at start-up and told to the world in its ``ready``; the world
pins the first key each agent gives and drops every command not signed with
it. A second peer that presents an agent's identity (its certificate in
secure mode, its key names in plain mode) cannot replace its commands, and
is named: by a second key in a ``ready``, or, in secure mode, where only
that agent's certificate may put its ``cmd``, by an unsigned command.

In plain mode anyone who reads ``ready/**`` before the start can learn the
keys: the pinning stops forgeries that come later, not a peer that was
there first (secure mode's access rules let only the world read
``ready/**``).
"""

from __future__ import annotations

import threading

from auvhunt.fleet.keys import signed
from auvhunt.fleet.names import NodeName, key_index

KEY_BYTES = 16


class CommandAuth:
    """The world's pinned command keys, and what they refused."""

    def __init__(self, secure: bool, pins: bool = False) -> None:
        self.secure = secure
        self.pins = pins  # the world's: it pins the keys, and believes no one else
        self.keys: dict[int, bytes] = {}
        self.pinned_once: set[int] = set()
        self.impostors: dict[int, int] = {}
        self.second: set[str] = set()  # labels of nodes with a second identity
        self._lock = threading.Lock()

    def pin(self, who: NodeName, key_hex: str) -> bool:
        """Take an agent's ``ready`` key; False (and the agent named) if it
        differs from the one it gave first. Other nodes have none."""
        if who.kind != "agent":
            return True
        try:
            key = bytes.fromhex(key_hex)
        except ValueError:
            key = b""
        with self._lock:
            first = self.keys.setdefault(who.index, key)
            self.pinned_once.add(who.index)
            if first != key or len(key) != KEY_BYTES:
                self.second.add(who.label)
                return False
        return True

    def release(self, agent: int) -> None:
        """Forget an agent's key: it was lost (its token vanished), and a
        restarted process answers the world's call back with a new one."""
        with self._lock:
            self.keys.pop(agent, None)

    def admits(self, where: str, payload: bytes, mark: object) -> bool:
        """Whether a ``cmd`` sample is signed by the agent the world pinned.
        The world refuses a command of an agent that has not given its key
        yet (a peer that forges one before the agent's ``ready`` comes); on
        other nodes, and for an agent lost since (its key released: the
        world's intake counts what an inactive agent sends as stale), it
        passes."""
        idx = key_index(where)
        if idx is None:
            return True
        key = self.keys.get(idx)
        if key is None:
            return not (self.pins and idx not in self.pinned_once)
        raw = (mark if isinstance(mark, bytes)  # a batch part's (fleet/batching.py)
               else mark.to_bytes() if hasattr(mark, "to_bytes") else None)
        if signed(key, payload, raw):
            return True
        with self._lock:
            self.impostors[idx] = self.impostors.get(idx, 0) + 1
            if self.secure:  # only agent idx's certificate may put its cmd
                self.second.add(NodeName("agent", idx).label)
        return False

    def impostor_counts(self, n: int) -> list[int]:
        return [self.impostors.get(i, 0) for i in range(n)]

    def duplicate_identities(self) -> list[str]:
        return [n.label for n in sorted(NodeName.parse(label) for label in self.second)]
