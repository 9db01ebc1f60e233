"""The paper's channel (assumption 3): every AUV within L hears at once, intact."""

from __future__ import annotations

import numpy as np

from agents.messages import Packet
from channel.base import DELIVERED, LOST_RANGE, Channel, Fate


class IdealChannel(Channel):
    def _fates(self, t_s: float, packets: list[Packet], positions_m: np.ndarray,
               active: np.ndarray) -> list[Fate]:
        fates = []
        diff = positions_m[:, None, :] - positions_m[None, :, :]
        in_range = (diff * diff).sum(axis=2) <= self.range_m ** 2
        for p in packets:
            row = in_range[p.sender]
            for r in range(self.n):
                if r == p.sender or not active[r]:
                    continue
                if row[r]:
                    fates.append(Fate(p.sender, p.seq, r, DELIVERED, t_s, t_s))
                else:
                    fates.append(Fate(p.sender, p.seq, r, LOST_RANGE, t_s, None))
        return fates
