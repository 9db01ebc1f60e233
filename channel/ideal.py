"""The paper's channel (assumption 3): every AUV within range hears at once, intact.

Impairments (fixed loss, extra delay, jitter) and the MAC still apply if the
scenario asks for them. In the plain case (every_tick, no impairment) a fast
path does the same with one in-range matrix per tick; it yields the very
records of the general path (test_ideal_fast_path_matches_general_path).
"""

from __future__ import annotations

import numpy as np

from auvhunt.channel.base import DELIVERED, LOST_RANGE, Channel, Fate, Transmission, TxRecord
from auvhunt.messages import Packet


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

    def deliver(self, t_s: float) -> tuple[list[list[Packet]], list[Fate]]:
        if not self._plain:
            return super().deliver(t_s)
        inboxes, fates = self._next_inboxes, []
        self._next_inboxes = [[] for _ in range(self.n)]
        if self._handed is not None and self._handed[0] <= t_s + 1e-9:
            sent_at, packets, pos, active = self._handed
            self._handed = None
            d = pos[:, None, :] - pos[None, :, :]
            near = ((d * d).sum(axis=2) <= self.range_m ** 2).tolist()
            live = [r for r in range(self.n) if active[r]]
            out: list[list[Packet]] = [[] for _ in range(self.n)]
            for p in packets:
                self.sent.append(TxRecord(p.sender, p.seq, sent_at, 0.0, p.size_bytes))
                row = near[p.sender]
                for r in live:
                    if r == p.sender:
                        continue
                    if row[r]:
                        fates.append(Fate(p.sender, p.seq, r, DELIVERED, p.sent_s, sent_at))
                        out[r].append(p)
                    else:
                        fates.append(Fate(p.sender, p.seq, r, LOST_RANGE, p.sent_s, None))
            # arrival at sent_at <= t_s: in this very inbox, after any older ones
            for r in range(self.n):
                inboxes[r].extend(out[r])
        return inboxes, fates
