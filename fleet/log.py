"""How a node speaks: one line on its stderr per event, and the error that
stops it."""

from __future__ import annotations

import sys
import time

from auvhunt.fleet.names import NodeName


def stamp() -> str:
    """The UTC wall time a log line starts with: 2026-12-25T02:57:08.749Z."""
    now = time.time()
    return f"{time.strftime('%Y-%m-%dT%H:%M:%S', time.gmtime(now))}.{int(now * 1000) % 1000:03d}Z"


def say(role: str, index: int, level: str, msg: str) -> None:
    """One line on the node's stderr (its log), stamped with UTC wall time."""
    print(f"{stamp()} auvhunt node {NodeName(role, index).tag}: {level}: {msg}",
          file=sys.stderr, flush=True)


class NodeError(RuntimeError):
    """A node cannot go on (missing peers, stalled run)."""
