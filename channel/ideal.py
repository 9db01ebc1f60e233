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


class IdealChannel(Channel):
    settle_at_launch = True  # zero airtime: nothing can overlap
    fast_path = True         # class switch, so a test can compare both paths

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
            if packets:
                fates = self._fates_of(packets, sent_at, pos, active, inboxes)
        return inboxes, fates

    def _fates_of(self, packets: list[Packet], sent_at: float, pos: np.ndarray,
                  active: np.ndarray, inboxes: list[list[Packet]]) -> Fates:
        """Every packet's fate at every live AUV, in (packet, receiver)
        order: delivered within range (into ``inboxes``), lost_range beyond,
        found for all packets at once (numpy) and stored as runs."""
        d = pos[:, None, :] - pos[None, :, :]
        near = (d * d).sum(axis=2) <= self.range_m ** 2
        senders = np.array([p.sender for p in packets])
        rows = np.arange(len(packets))
        heard = near[senders] & active[None, :]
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
        got_i, got_r = np.nonzero(heard)
        for i, r in zip(got_i.tolist(), got_r.tolist(), strict=True):
            inboxes[r].append(packets[i])  # arrival at sent_at <= t_s: in this inbox
        # (packet, receiver) order: delivered fates and runs by their first id
        key = np.concatenate([got_i * (self.n + 1) + got_r, run_i * (self.n + 1) + first])
        out: list[Fate | RangeLoss] = []
        n_got = len(got_i)
        runs = list(zip(run_i.tolist(), first.tolist(), last.tolist(), strict=True))
        got = list(zip(got_i.tolist(), got_r.tolist(), strict=True))
        for k in np.argsort(key, kind="stable").tolist():
            if k < n_got:
                i, r = got[k]
                p = packets[i]
                out.append(Fate(p.sender, p.seq, r, DELIVERED, p.sent_s, sent_at))
            else:
                i, a, b = runs[k - n_got]
                p = packets[i]
                out.append(RangeLoss(p.sender, p.seq, a, b, p.sent_s))
        return Fates.built(out)
