"""The ideal channel: within L, at once, intact; inboxes in (arrival, sender) order."""

from __future__ import annotations

import numpy as np

from agents.messages import make_packet
from channel.base import DELIVERED, LOST_RANGE
from channel.ideal import IdealChannel


def _packet(i: int, seq: int = 0):
    return make_packet(i, seq, 0.0, np.zeros(2), np.zeros(2), None)


def test_ideal_range_and_timing() -> None:
    ch = IdealChannel(3, 10.0, np.random.default_rng(0))
    pos = np.array([[0.0, 0.0], [10.0, 0.0], [10.01, 0.0]])
    fates = ch.transmit(0.0, [_packet(2), _packet(0)], pos)
    got = {(f.sender, f.receiver): f.outcome for f in fates}
    assert got == {(0, 1): DELIVERED, (0, 2): LOST_RANGE, (2, 0): LOST_RANGE,
                   (2, 1): DELIVERED}
    # a packet sent at t_k is not in tick k's inbox, which closed before it was sent
    inboxes = ch.deliver(1.0)
    assert [p.sender for p in inboxes[1]] == [0, 2]
    assert inboxes[0] == [] and inboxes[2] == []
    assert ch.deliver(2.0) == [[], [], []]
    assert all(f.arrival_s == 0.0 for f in fates if f.outcome == DELIVERED)
