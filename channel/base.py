"""The channel: who receives a packet, when, and whether it survives.

Shared by every model: the MAC (when each packet goes on the air), the
impairments (fixed loss, extra delay, jitter), the pending receptions and the
inboxes. A model decides the physics of one reception (``receptions`` and
``decide``).

Timing in the lockstep clock: ``transmit(t_k, ...)`` takes the outboxes of tick
k; a packet starts at or after t_k. ``deliver(t_k)`` first settles the fate of
every reception that ended by t_k, then hands out the packets that arrive
by t_k, per receiver, sorted by (arrival time, sender id). A reception ending
by t_k can only overlap transmissions that started before t_k, and those were
all handed in by then, so settling it is exact. A packet sent at t_k is
delivered at t_{k+1} at the earliest, since tick k's inboxes closed before the
agents spoke.
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from auvhunt.messages import Packet
from auvhunt.messages.reports import (  # the wire's rows and codes, re-exported for models
    DELIVERED,
    LOST_COLLISION,
    LOST_HALF_DUPLEX,
    LOST_IMPAIRMENT,
    LOST_RANGE,
    LOST_SNR,
    OUTCOMES,
    Fate,
    Fates,
    MacDrop,
    TxRecord,
)

__all__ = ["DELIVERED", "LOST_COLLISION", "LOST_HALF_DUPLEX", "LOST_IMPAIRMENT", "LOST_RANGE",
           "LOST_SNR", "OUTCOMES", "Channel", "Fate", "Fates", "MacDrop", "Transmission",
           "TxRecord"]

if TYPE_CHECKING:
    from auvhunt.scenarios.schema import ChannelConfig

@dataclass(eq=False)  # identity: one object per transmission
class Transmission:
    """One packet on the air."""

    packet: Packet
    start_s: float
    tx_pos_m: np.ndarray        # sender position
    rx_pos_m: np.ndarray        # (n, 2) every AUV's position, at hand-in time
    receivers: list[int]
    # size and time on the air: set at launch (a queued packet a fresher one
    # replaces never needs them)
    airtime_s: float = 0.0
    size_bytes: int = 0
    # per receiver: (start, end) of the reception, filled by the model
    windows: dict[int, tuple[float, float]] = field(default_factory=dict)
    levels_db: dict[int, float] = field(default_factory=dict)
    launched: bool = False
    last_end_s: float = 0.0   # end of its last reception (or of its airtime)

    @property
    def end_s(self) -> float:
        return self.start_s + self.airtime_s


class Channel:
    """Base class of every channel model."""

    # A model whose receptions cannot interfere (zero airtime) settles each
    # reception when it launches; the others wait until it has ended.
    settle_at_launch = False

    def __init__(self, n: int, cfg: ChannelConfig, range_m: float,
                 rng: np.random.Generator, dt_s: float) -> None:
        self.n = n
        self.cfg = cfg
        self.range_m = range_m
        self.rng = rng
        self.dt_s = dt_s
        self._queued: dict[int, Transmission] = {}    # MAC queue: one per sender
        self._pending: list[Transmission] = []        # handed in, not started yet
        self._air: list[Transmission] = []            # started, still able to interfere
        self._unsettled: list[tuple[float, int, int, int, Transmission]] = []
        self._arrivals: list[tuple[float, int, int, int, Packet]] = []
        self._fates = Fates()
        self.sent: list[TxRecord] = []      # since the last deliver()
        self.mac_dropped: list[MacDrop] = []

    # -- model hooks --------------------------------------------------------
    def airtime(self, size_bytes: int) -> float:
        """Time on the air of a packet of ``size_bytes``."""
        return 0.0

    def receptions(self, tx: Transmission) -> None:
        """Fill tx.windows (and levels) for each receiver; out of range: none."""
        raise NotImplementedError

    def decide(self, tx: Transmission, r: int) -> int:
        """The physical outcome of reception of ``tx`` at ``r`` (model)."""
        return DELIVERED

    # -- MAC ----------------------------------------------------------------
    def _slot_start(self, sender: int, t_s: float) -> float:
        cfg = self.cfg
        frame = self.n * cfg.tdma_slot_s
        offset = sender * cfg.tdma_slot_s
        m = math.ceil((t_s - offset) / frame - 1e-12)
        return m * frame + offset

    def transmit(self, t_s: float, packets: list[Packet], positions_m: np.ndarray,
                 active: np.ndarray | None = None) -> None:
        """Hand the outboxes of the tick at ``t_s`` to the MAC."""
        if active is None:
            active = np.ones(self.n, dtype=bool)
        receivers_all = [r for r in range(self.n) if active[r]]
        snapshot = positions_m.copy()  # one copy per tick, shared by its packets
        for p in sorted(packets, key=lambda p: (p.sender, p.seq)):
            mac = self.cfg.mac
            if mac == "every_tick":
                start = t_s
            elif mac == "aloha":
                go = self.rng.random() < self.cfg.aloha_probability
                offset = self.rng.random() * self.dt_s
                if not go:
                    self.mac_dropped.append(MacDrop(p.sender, p.seq))
                    continue
                start = t_s + offset
            else:  # tdma: the next own slot; a fresher packet replaces a queued one
                start = self._slot_start(p.sender, t_s)
                old = self._queued.get(p.sender)
                if old is not None and not old.launched:
                    # Not on the air yet: the fresher packet takes its place
                    # (the fate of most packets here: a sender makes one a
                    # tick, and its slot comes once a frame).
                    self.mac_dropped.append(MacDrop(old.packet.sender, old.packet.seq))
                    old.packet, old.start_s = p, start
                    old.tx_pos_m, old.rx_pos_m = snapshot[p.sender], snapshot
                    old.receivers = [r for r in receivers_all if r != p.sender]
                    continue
                if old is not None and old.start_s >= start - 1e-9:
                    # that slot is taken already: the next frame's
                    start = self._slot_start(p.sender, old.start_s + 1e-6)
            tx = Transmission(p, start, snapshot[p.sender], snapshot,
                              [r for r in receivers_all if r != p.sender])
            self._queued[p.sender] = tx
            self._pending.append(tx)

    # -- settling and delivery ---------------------------------------------
    def _launch(self, t_s: float) -> None:
        """Transmissions that have started by t_s get their receptions, in
        order of start (then sender)."""
        if not self._pending:
            return
        now = t_s + 1e-9
        due = [tx for tx in self._pending if tx.start_s <= now]
        self._pending = [tx for tx in self._pending if tx.start_s > now]
        if len(due) > 1:
            due.sort(key=lambda tx: (tx.start_s, tx.packet.sender))
        for tx in due:
            tx.launched = True
            self._air.append(tx)
            tx.size_bytes = tx.packet.size_bytes
            tx.airtime_s = self.airtime(tx.size_bytes)
            self.sent.append(TxRecord(tx.packet.sender, tx.packet.seq, tx.start_s,
                                      tx.airtime_s, tx.size_bytes))
            self.receptions(tx)
            tx.last_end_s = max([w[1] for w in tx.windows.values()] + [tx.end_s])
            created = tx.packet.sent_s
            for r in tx.receivers:
                if r in tx.windows:
                    end = tx.windows[r][1]
                    if self.settle_at_launch:
                        self._settle(tx, r, end)
                    else:
                        heapq.heappush(self._unsettled, (end, tx.packet.sender,
                                                         tx.packet.seq, r, tx))
                else:
                    self._fates.add_run(tx.packet.sender, tx.packet.seq, r, r, created)

    def deliver(self, t_s: float) -> tuple[list[list[Packet]], Fates]:
        """Inboxes for the tick at ``t_s`` and the fates settled since the last call."""
        self._launch(t_s)
        while self._unsettled and self._unsettled[0][0] <= t_s + 1e-9:
            end, _, _, r, tx = heapq.heappop(self._unsettled)
            self._settle(tx, r, end)
        inboxes: list[list[Packet]] = [[] for _ in range(self.n)]
        while self._arrivals and self._arrivals[0][0] <= t_s + 1e-9:
            _, _, _, r, packet = heapq.heappop(self._arrivals)
            inboxes[r].append(packet)
        self._prune(t_s)
        fates, self._fates = self._fates, Fates()
        return inboxes, fates

    def _settle(self, tx: Transmission, r: int, end: float) -> None:
        """Decide one reception's fate (physics, then impairments); schedule
        its arrival if it survives."""
        cfg, p = self.cfg, tx.packet
        outcome = self.decide(tx, r)
        if outcome == DELIVERED and cfg.loss_probability > 0:
            if self.rng.random() < cfg.loss_probability:
                outcome = LOST_IMPAIRMENT
        if outcome != DELIVERED:
            self._fates.append(Fate(p.sender, p.seq, r, outcome, p.sent_s, None))
            return
        arrival = end + cfg.extra_delay_s
        if cfg.jitter_s > 0:
            arrival += self.rng.random() * cfg.jitter_s
        self._fates.append(Fate(p.sender, p.seq, r, DELIVERED, p.sent_s, arrival))
        heapq.heappush(self._arrivals, (arrival, p.sender, p.seq, r, p))

    def take_sent(self) -> tuple[list[TxRecord], list[MacDrop]]:
        """Packets put on the air and packets the MAC dropped, since the last call."""
        sent, dropped = self.sent, self.mac_dropped
        self.sent, self.mac_dropped = [], []
        return sent, dropped

    def _prune(self, t_s: float) -> None:
        """Forget transmissions that can no longer matter to any decision.

        Every reception still to be decided starts at or after ``cutoff``: an
        unsettled one ends at or after the earliest unsettled end and lasts
        at most the longest airtime; one not launched yet starts after t_s.
        Windows overlap only if they share an instant (strict bounds), so a
        launched transmission whose receptions and own airtime all ended by
        ``cutoff`` is history.
        """
        if not self._air:
            return
        if self.settle_at_launch:  # all settled at launch already
            self._air = []
            return
        cutoff = t_s
        if self._unsettled:
            longest = max(tx.airtime_s for tx in self._air)
            cutoff = min(cutoff, self._unsettled[0][0] - longest)
        self._air = [tx for tx in self._air if tx.last_end_s > cutoff]

    def interferers(self, tx: Transmission, r: int) -> list[Transmission] | None:
        """The other launched transmissions whose reception at r overlaps that
        of ``tx``; None if r itself is on the air meanwhile (half-duplex).
        One pass over the launched ones: this runs for every (packet,
        receiver), and a reception is decided only once it has ended, so a
        transmission that has not started by then cannot overlap it."""
        a, b = tx.windows[r]
        out = []
        for o in self._air:
            if o is tx:
                continue
            if o.packet.sender == r:
                if o.start_s < b and a < o.end_s:
                    return None
                continue
            w = o.windows.get(r)
            if w is not None and w[0] < b and a < w[1]:
                out.append(o)
        return out
