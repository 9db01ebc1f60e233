"""The paper's channel (assumption 3): every AUV within range hears at once, intact.

Impairments (fixed loss, extra delay, jitter) and the MAC still apply if the
scenario asks for them. In the plain case (every_tick, no impairment) a fast
path does the same with one in-range matrix per tick; it yields the very
records of the general path (test_ideal_fast_path_matches_general_path).
"""

from __future__ import annotations

import numpy as np

from auvhunt.channel.base import DELIVERED, Channel, Fate, Fates, Transmission, TxRecord
from auvhunt.messages import Packet, RangeLoss
from auvhunt.messages.fates import next_in_run


class IdealChannel(Channel):
    settle_at_launch = True  # zero airtime: nothing can overlap
    fast_path = True         # class switch, so a test can compare both paths
    NUMPY_FROM = 12          # fleets this large find fates for all packets at once

    def __init__(self, *args, **kwargs) -> None:  # type: ignore[no-untyped-def]
        super().__init__(*args, **kwargs)
        c = self.cfg
        self._plain = (self.fast_path and c.mac == "every_tick" and c.loss_probability == 0
                       and c.extra_delay_s == 0 and c.jitter_s == 0)
        # handed in at t_k, launched (and so reported) at the next deliver
        self._handed: tuple[float, list[Packet], np.ndarray, np.ndarray] | None = None
        self._next_inboxes: list[list[Packet]] = [[] for _ in range(self.n)]

    def receptions(self, tx: Transmission) -> None:
        sx, sy = tx.tx_pos_m.tolist()
        r2 = self.range_m ** 2
        for r, (x, y) in zip(tx.receivers, tx.rx_pos_m[tx.receivers].tolist(), strict=True):
            if (x - sx) ** 2 + (y - sy) ** 2 <= r2:
                tx.windows[r] = (tx.start_s, tx.start_s)

    def transmit(self, t_s: float, packets: list[Packet], positions_m: np.ndarray,
                 active: np.ndarray | None = None) -> None:
        if not self._plain:
            return super().transmit(t_s, packets, positions_m, active)
        if active is None:
            active = np.ones(self.n, dtype=bool)
        self._handed = (t_s, sorted(packets, key=lambda p: (p.sender, p.seq)),
                        positions_m.copy(), active.copy())

    def deliver(self, t_s: float) -> tuple[list[list[Packet]], Fates]:
        if not self._plain:
            return super().deliver(t_s)
        inboxes, fates = self._next_inboxes, Fates()
        self._next_inboxes = [[] for _ in range(self.n)]
        if self._handed is not None and self._handed[0] <= t_s + 1e-9:
            sent_at, packets, pos, active = self._handed
            self._handed = None
            for p in packets:
                self.sent.append(TxRecord(p.sender, p.seq, sent_at, 0.0, p.size_bytes))
            if packets and self.n >= self.NUMPY_FROM:
                fates = self._fates_of(packets, sent_at, pos, active, inboxes)
            elif packets:
                fates = self._fates_looped(packets, sent_at, pos, active, inboxes)
        return inboxes, fates

    def _fates_looped(self, packets: list[Packet], sent_at: float, pos: np.ndarray,
                      active: np.ndarray, inboxes: list[list[Packet]]) -> Fates:
        """``_fates_of`` pair by pair: faster for a small fleet."""
        d = pos[:, None, :] - pos[None, :, :]
        near = ((d * d).sum(axis=2) <= self.range_m ** 2).tolist()
        live = [r for r in range(self.n) if active[r]]
        rows: list[Fate | RangeLoss] = []
        for p in packets:
            row, s, made = near[p.sender], p.sender, p.sent_s
            first = last = -2  # the open run of lost_range, none yet
            for r in live:
                if r == s:
                    continue
                if row[r]:
                    if first >= 0:
                        rows.append(RangeLoss(s, p.seq, first, last, made))
                        first = -2
                    rows.append(Fate(s, p.seq, r, DELIVERED, made, sent_at))
                    inboxes[r].append(p)
                elif first >= 0 and next_in_run(last, s, r):
                    last = r
                else:
                    if first >= 0:
                        rows.append(RangeLoss(s, p.seq, first, last, made))
                    first = last = r
            if first >= 0:
                rows.append(RangeLoss(s, p.seq, first, last, made))
        return Fates.canonical(rows)

    def _fates_of(self, packets: list[Packet], sent_at: float, pos: np.ndarray,
                  active: np.ndarray, inboxes: list[list[Packet]]) -> Fates:
        """Every packet's fate at every live AUV, in (packet, receiver)
        order: delivered within range (into ``inboxes``), lost_range beyond,
        found for all packets at once (numpy) and stored as runs."""
        senders = np.array([p.sender for p in packets], dtype=np.int64)
        x, y = pos[:, 0], pos[:, 1]
        dx, dy = x[senders, None] - x[None, :], y[senders, None] - y[None, :]
        heard = (dx * dx + dy * dy <= self.range_m ** 2) & active[None, :]
        rows = np.arange(len(packets))
        heard[rows, senders] = False
        # lost_range runs over consecutive ids; the sender is skipped inside one
        lost = np.zeros((len(packets), self.n + 2), dtype=bool)
        lost[:, 1:-1] = active[None, :] & ~heard
        lost[rows, senders + 1] = True
        edge_i, edge_c = np.nonzero(lost[:, 1:] != lost[:, :-1])
        run_i, first, last = edge_i[0::2], edge_c[0::2], edge_c[1::2] - 1
        first = first + (first == senders[run_i])
        last = last - (last == senders[run_i])
        keep = first <= last
        run_i, first, last = run_i[keep], first[keep], last[keep]
        # arrival at sent_at <= t_s: in this very inbox, in packet order
        by_receiver = np.empty(len(packets), dtype=object)
        by_receiver[:] = packets
        got_r, got_i = np.nonzero(heard.T)
        ends = np.cumsum(np.bincount(got_r, minlength=self.n)).tolist()
        arrived = by_receiver[got_i].tolist()
        for r, (a, b) in enumerate(zip([0, *ends[:-1]], ends, strict=True)):
            inboxes[r].extend(arrived[a:b])
        got_i, got_r = np.nonzero(heard)
        seqs = np.array([p.seq for p in packets], dtype=np.int64)
        made = np.array([p.sent_s for p in packets], dtype=float)
        ids = np.concatenate([
            np.stack([senders[got_i], seqs[got_i], got_r, np.full(len(got_i), DELIVERED),
                      np.zeros(len(got_i), dtype=np.int64)], axis=1),
            np.stack([senders[run_i], seqs[run_i], first, last,
                      np.ones(len(run_i), dtype=np.int64)], axis=1)]).astype(np.int64)
        times = np.concatenate([np.stack([made[got_i], np.full(len(got_i), sent_at)], axis=1),
                                np.stack([made[run_i], np.full(len(run_i), np.nan)], axis=1)])
        # (packet, receiver) order: delivered fates and runs by their first id
        order = np.argsort(np.concatenate([got_i * (self.n + 1) + got_r,
                                           run_i * (self.n + 1) + first]), kind="stable")
        return Fates.from_arrays(ids[order], times[order])
