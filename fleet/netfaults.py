"""Network faults the fleet applies itself: a scenario's 'delay', 'loss' and
'partition' faults, with no netem and no root.

The world starts each at its tick with a signed ``ctl`` (``NetFault``), and
applies it to what it receives itself; every other node's bus takes it from
``ctl`` (it never reaches the node's own code) and applies it to what it
receives from then on, for the fault's ``duration_s`` of its own wall clock.
A message is judged by its sender, read from its key: a partition drops
what crosses between its side and the rest, a loss drops each message of
its node with its probability (drawn per message and receiver from a
generator seeded by the run's seed and the receiver), a delay holds each
message of its node for ``delay_ms`` before the node sees it. Liveliness
is not touched: a partitioned node is late, not gone, until the world's own
timeouts call it lost.
"""

from __future__ import annotations

import threading
import time
import zlib
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from auvhunt.fleet.names import NodeName
from auvhunt.messages import Event, NetFault
from auvhunt.scenarios.config import NETWORK_FAULTS
from auvhunt.scenarios.schema import FaultConfig, Scenario

# Keys and the node that puts them, by the key's first part.
_WORLD_KEYS = ("obs", "truth", "rec", "ctl")
_CHANNEL_KEYS = ("inbox", "chan")


def sender_of(key: str) -> str | None:
    """The label of the node that puts ``key`` (the part after the run's
    prefix: 'cmd/3' -> 'agent 3'); None for liveliness and unknown keys."""
    parts = key.split("/")
    head = parts[0]
    if head in _WORLD_KEYS:
        return "world"
    if head in _CHANNEL_KEYS:
        return "channel"
    if head in ("cmd", "tx") and len(parts) > 1 and parts[1].isdigit():
        return NodeName("agent", int(parts[1])).label
    if head in ("ready", "stats") and len(parts) > 2 and parts[2].isdigit():
        return NodeName(parts[1], int(parts[2])).label
    return None


def scheduled(sc: Scenario) -> dict[int, list[NetFault]]:
    """The scenario's network faults as the world sends them, by tick."""
    out: dict[int, list[NetFault]] = {}
    for f in sc.faults:
        if f.kind in NETWORK_FAULTS:
            out.setdefault(f.at_tick, []).append(announce(f))
    return out


def announce(f: FaultConfig) -> NetFault:
    nodes = list(f.nodes) if f.kind == "partition" else [f.node]
    return NetFault(f.at_tick, f.kind, nodes, f.duration_s, f.delay_ms, f.probability)


def event_of(f: NetFault) -> Event:
    """A network fault's start as a record event (the world's)."""
    e: Event = {"tick": f.tick, "event": "net_fault", "kind": f.kind,
                "node": ", ".join(f.nodes), "duration_s": f.duration_s}
    if f.kind == "partition":
        e["nodes"] = list(f.nodes)
    elif f.kind == "delay":
        e["delay_ms"] = f.delay_ms
    else:
        e["probability"] = f.probability
    return e


@dataclass
class _Active:
    fault: NetFault
    until: float  # monotonic


class NetFaults:
    """The network faults in force at one node, and what they did to it."""

    def __init__(self, me: str, seed: int) -> None:
        self.me = me
        self.active: list[_Active] = []
        self.seen: list[_Active] = []
        self.rng = np.random.default_rng([seed, zlib.crc32(me.encode())])
        self.dropped = 0
        self.delayed = 0
        self._lock = threading.Lock()

    def start(self, fault: NetFault) -> None:
        a = _Active(fault, time.monotonic() + fault.duration_s)
        with self._lock:
            self.active.append(a)
            self.seen.append(a)

    def judge(self, key: str) -> float | None:
        """What to do with a message on ``key``: None to drop it, else the
        seconds to hold it (0: at once)."""
        if not self.active:
            return 0.0
        sender = sender_of(key)
        now = time.monotonic()
        hold = 0.0
        with self._lock:
            self.active = [a for a in self.active if a.until > now]
            for a in self.active:
                f = a.fault
                if sender is None or sender == self.me:
                    continue
                if f.kind == "partition" and (sender in f.nodes) != (self.me in f.nodes):
                    self.dropped += 1
                    return None
                if sender not in f.nodes:
                    continue
                if f.kind == "loss" and self.rng.random() < f.probability:
                    self.dropped += 1
                    return None
                if f.kind == "delay":
                    hold = max(hold, f.delay_ms / 1000.0)
            if hold:
                self.delayed += 1
        return hold

    def hold(self, seconds: float, deliver: Callable[[], None]) -> None:
        """Deliver later, on a timer thread of its own."""
        timer = threading.Timer(seconds, deliver)
        timer.daemon = True
        timer.start()

    def events(self) -> list[Event]:
        """What the faults did here, for the node's counts (none if nothing):
        at the tick of the first fault it took."""
        if not (self.dropped or self.delayed):
            return []
        tick = min((a.fault.tick for a in self.seen), default=0)
        return [{"tick": tick, "event": "net_fault_effect", "node": self.me,
                 "dropped": self.dropped, "delayed": self.delayed}]
