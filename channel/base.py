"""The channel interface: who receives a packet, when, and whether it survives."""

from __future__ import annotations

import heapq
from typing import NamedTuple

import numpy as np

from agents.messages import Packet

DELIVERED = "delivered"
LOST_RANGE = "lost_range"
OUTCOMES = (DELIVERED, LOST_RANGE)


class Fate(NamedTuple):
    """What became of one packet at one receiver."""

    sender: int
    seq: int
    receiver: int
    outcome: str
    sent_s: float
    arrival_s: float | None  # end of reception, None if lost


class Channel:
    """Base class: keeps the pending receptions and hands out inboxes.

    Subclasses decide each packet's fate in ``_fates``. ``transmit`` is called
    once per tick with every outbox of that tick; ``deliver(t)`` returns, per
    receiver, the packets whose reception completed by ``t`` and were not yet
    delivered, sorted by (arrival time, sender id). A packet sent at t_k is
    therefore delivered at t_{k+1} at the earliest: tick k's inboxes were
    closed before the agents spoke.
    """

    def __init__(self, n: int, range_m: float, rng: np.random.Generator) -> None:
        self.n = n
        self.range_m = range_m
        self.rng = rng
        self._pending: list[tuple[float, int, int, int, Packet]] = []

    def _fates(self, t_s: float, packets: list[Packet], positions_m: np.ndarray,
               active: np.ndarray) -> list[Fate]:
        raise NotImplementedError

    def transmit(self, t_s: float, packets: list[Packet], positions_m: np.ndarray,
                 active: np.ndarray | None = None) -> list[Fate]:
        """Schedule the packets sent at ``t_s`` from the true positions."""
        if active is None:
            active = np.ones(self.n, dtype=bool)
        packets = sorted(packets, key=lambda p: (p.sender, p.seq))
        fates = self._fates(t_s, packets, positions_m, active)
        by_key = {(p.sender, p.seq): p for p in packets}
        for f in fates:
            if f.outcome == DELIVERED:
                assert f.arrival_s is not None
                heapq.heappush(self._pending, (f.arrival_s, f.sender, f.seq, f.receiver,
                                               by_key[(f.sender, f.seq)]))
        return fates

    def deliver(self, t_s: float) -> list[list[Packet]]:
        inboxes: list[list[Packet]] = [[] for _ in range(self.n)]
        pend = self._pending
        while pend and pend[0][0] <= t_s + 1e-9:
            _, _, _, receiver, packet = heapq.heappop(pend)
            inboxes[receiver].append(packet)
        return inboxes
