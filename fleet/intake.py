"""The intake of a node's per-tick messages: the first message of a tick
counts, a duplicate is counted and ignored, one too far ahead is dropped.

Ticks are handled strictly in order; early messages wait here until their
tick comes (docs/distributed.md, "The tick").
"""

from __future__ import annotations

from typing import Generic, TypeVar

from auvhunt.fleet.counters import Counters
from auvhunt.messages import MessageError

# How far ahead of its next tick a node keeps what comes, so that a peer's
# messages for far-off ticks cannot pile up without bound; generous, since
# under the real-time clock a stalled agent catches up through every tick it
# missed (a minute at 100 ticks/s).
AHEAD = 10_000

T = TypeVar("T")


class TickBuffer(Generic[T]):
    """Messages of one kind by tick (and, for one per sender, by ``slot``),
    from ``next`` (the first tick not yet taken) to ``next + ahead``.

    ``offer`` keeps the first message of a tick and slot and counts a later
    one as a duplicate, and one for a tick already taken too unless
    ``count_old`` is off (the channel: a late agent's outbox for a tick
    already closed is no duplicate); one beyond ``next + ahead`` is a
    MessageError (the caller drops it, counted, like a malformed one).
    """

    def __init__(self, counts: Counters, what: str, ahead: int = AHEAD,
                 count_old: bool = True) -> None:
        self.counts = counts
        self.what = what
        self.ahead = ahead
        self.count_old = count_old
        self.next = 0
        self._held: dict[int, dict[int, T]] = {}

    def offer(self, tick: int, item: T, slot: int = 0) -> bool:
        """Keep ``item`` for ``tick`` if it is the first there; whether it was."""
        if tick > self.next + self.ahead:
            raise MessageError(f"{self.what} too far ahead")
        if tick < self.next:
            if self.count_old:
                self.counts.duplicate()
            return False
        have = self._held.setdefault(tick, {})
        if slot in have:
            self.counts.duplicate()
            return False
        have[slot] = item
        return True

    def __contains__(self, tick: int) -> bool:
        return tick in self._held

    def held(self, tick: int) -> dict[int, T]:
        """What is in for ``tick``, by slot (nothing taken)."""
        return self._held.get(tick, {})

    def __getitem__(self, tick: int) -> T:
        """The message of ``tick`` (slot 0); KeyError if none."""
        return self._held[tick][0]

    def skip_to(self, tick: int) -> None:
        """Forget every tick before ``tick``, uncounted (an agent taking up the
        ticks again after a rejoin: what it held from before is no one's fault)."""
        self.next = max(self.next, tick)
        for t in [t for t in self._held if t < tick]:
            del self._held[t]

    def take(self, tick: int) -> dict[int, T]:
        """Everything of ``tick`` (by slot, maybe nothing), and the ticks up
        to it are over: what comes for them later is old."""
        self.next = max(self.next, tick + 1)
        return self._held.pop(tick, {})
