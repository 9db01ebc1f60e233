"""How a node speaks: one line on its stderr per event, and the error that
stops it."""

from __future__ import annotations

import sys
import time

from auvhunt.fleet.names import NodeName


def say(role: str, index: int, level: str, msg: str) -> None:
    """One line on the node's stderr (its log), stamped with UTC wall time."""
    stamp = time.strftime("%Y-%m-%dT%H:%M:%S", time.gmtime())
    ms = int(time.time() * 1000) % 1000
    print(f"{stamp}.{ms:03d}Z auvhunt node {NodeName(role, index).tag}: {level}: {msg}",
          file=sys.stderr, flush=True)


class NodeError(RuntimeError):
    """A node cannot go on (missing peers, stalled run)."""
