"""The paper's channel (assumption 3): every AUV within range hears at once, intact.

Impairments (fixed loss, extra delay, jitter) and the MAC still apply if the
scenario asks for them.
"""

from __future__ import annotations

from channel.base import Channel, Transmission


class IdealChannel(Channel):
    settle_at_launch = True  # zero airtime: nothing can overlap

    def _receptions(self, tx: Transmission) -> None:
        sx, sy = tx.tx_pos_m.tolist()
        r2 = self.range_m ** 2
        for r, (x, y) in zip(tx.receivers, tx.rx_pos_m[tx.receivers].tolist(), strict=True):
            if (x - sx) ** 2 + (y - sy) ** 2 <= r2:
                tx.windows[r] = (tx.start_s, tx.start_s)
