"""Whether the world is still there, as a node other than the world sees it.

Every node but the world watches the world's liveliness token: it must
appear within the start timeout, and it vanishes only after the world's
'end' or 'abort'. A world that vanishes before them ends the node about
``WORLD_GONE_GRACE_S`` later (liveliness travels apart from data: the
world's last 'end' may still be on its way). Without the run key, an 'end'
or 'abort' is taken as the world's once its token goes within the grace
(Zenoh in plain mode does not say who published a sample); one signed with
the run key is the world's at once.

An agent whose world vanished while the world's host cannot be reached (a
link cut: no route, no answer; not a closed port, which means the world
process is gone) waits for it up to ``WORLD_AWAY_S`` instead: the world
calls it back when the link returns (fleet/rejoin.py).

The watch is a state machine fed the bus's samples and the time; it never
waits itself (``Bus._next`` does).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

from auvhunt.fleet.log import NodeError
from auvhunt.messages import is_final

# How long a node waits for the world's 'end' once the world's liveliness
# token has vanished before it.
WORLD_GONE_GRACE_S = 2.0
# How long an agent waits for a world whose host it cannot reach (a link cut)
# to come back: longer than a Zenoh lease (10 s) plus a cut of 15 s.
WORLD_AWAY_S = 60.0
VANISHED = "the world node vanished before the end of the run"

# tag, key, payload, deleted; the payload is bytes as it came, or the
# message decoded already (a part of a process's 'in' or 'out', fleet/batching.py)
Sample = tuple[str, str, Any, bool]


class WorldWatch:
    """The world's presence for one node.

    States: not seen yet (``seen``, by ``expect_by``); there; an 'end' or
    'abort' held while the world's token has not gone (``ending``, since
    when); the token gone before any (``gone_at``); ended (``ended``: the
    world said 'end' or 'abort' and may leave). ``on_foreign`` counts an
    'end' or 'abort' the world did not send.
    """

    def __init__(self, is_world: bool, on_foreign: Callable[[], None],
                 grace_s: float = WORLD_GONE_GRACE_S, away_s: float = 0.0,
                 may_return: Callable[[], bool] = lambda: False,
                 why: Callable[[], str] = lambda: "") -> None:
        self.is_world = is_world
        self.on_foreign = on_foreign
        self.grace_s = grace_s
        # an agent: how long to wait beyond the grace for a world that may
        # come back (``may_return()``, asked once the grace is over)
        self.away_s = away_s
        self.may_return = may_return
        self.away = False  # waiting beyond the grace
        self.why = why  # a known cause, added to the error (an expired certificate)
        self.seen = is_world  # the world's token, once
        self.expect_by = math.inf  # when a node gives up waiting for the world
        self.gone_at: float | None = None  # its token vanished (before 'end'?)
        self.ended = False  # the world has said 'end' or 'abort' (and left)
        self.ending: tuple[Sample, float] | None = None

    def expect(self, by: float) -> None:
        """The world's token must appear by ``by`` (monotonic)."""
        self.expect_by = by

    def wait_until(self, now: float, deadline: float, until: float | None) -> float:
        """Until when the node may wait for its next sample: its stall
        ``deadline``, the real-time clock's ``until``, the world's start, a
        held 'end''s grace (over: it was not the world's) or a vanished
        world's grace (over: NodeError)."""
        due = deadline if self.seen else min(deadline, self.expect_by)
        if until is not None:
            due = min(due, until)
        if self.ending is not None:  # an 'end' or 'abort' waiting for the world to go
            if now >= self.ending[1] + self.grace_s:
                self._foreign()
            else:
                due = min(due, self.ending[1] + self.grace_s)
        gone_at = None if self.ended else self.gone_at
        if gone_at is not None:
            due = min(due, self._give_up_at(now))
        return due

    def _give_up_at(self, now: float) -> float:
        """When a vanished world is given up (NodeError once that has come):
        after the grace, or, for an agent that may see it again, after
        ``away_s``."""
        assert self.gone_at is not None
        end = self.gone_at + (self.away_s if self.away else self.grace_s)
        if now >= end and not self.away and self.away_s > self.grace_s and self.may_return():
            self.away = True
            return self._give_up_at(now)
        if now >= end:
            raise NodeError(VANISHED + (f" (waited {self.away_s:g} s for it to come back; if "
                                        "this node's link was cut, the world may have lost "
                                        "it and ended the run without it: see the world's "
                                        "log)" if self.away else "") + self.why())
        return end

    def on_silence(self, now: float, until: float | None, no_world: Callable[[], str],
                   stalled: str) -> bool:
        """Nothing came by ``wait_until``'s time: True if ``until`` has come
        (the tick is over), False to wait on; NodeError if the world vanished,
        never came (``no_world()`` says why) or the node heard nothing
        (``stalled``)."""
        if until is not None and now >= until:
            return True
        if self.ending is not None:
            return False  # wait_until decides
        if not self.ended and self.gone_at is not None:
            self._give_up_at(now)  # raises once it is time
            return False
        if not self.seen:
            raise NodeError(no_world())
        raise NodeError(stalled)

    def on_sample(self, item: Sample, now: float) -> Sample | None:
        """A sample as the node should see it, or None if the watch keeps it
        (the world's liveliness, an 'end' or 'abort' held for the grace)."""
        tag = item[0]
        if tag == "world_here":
            self.seen = True
            if self.gone_at is not None and not self.ended:
                self.gone_at, self.away = None, False  # back (a link that returned)
            return None
        if tag == "ctl_signed":  # the world's for sure: no need to wait
            item = ("ctl", *item[1:])
            self.ended = self.ended or is_final(item[2])
            return item
        if tag == "ctl" and not self.ended and not self.is_world:
            if is_final(item[2]):
                # The world sends 'end' and 'abort' only as it leaves,
                # withdrawing its liveliness token at once: one is the
                # world's if the token goes within the grace. Till then the
                # node goes on (a forgery costs it nothing); the latest one
                # is taken, the others count as foreign.
                if self.gone_at is not None:
                    self.ended = True
                    return item
                if self.ending is not None:
                    self._foreign()
                self.ending = (item, now)
                return None
        elif tag == "world_gone":
            if self.ending is not None:
                item, self.ending, self.ended = self.ending[0], None, True
                return item
            # Liveliness travels apart from data: the world's last 'end'
            # may still be on its way (seen across hosts). Wait for it a
            # moment; without it the world really vanished.
            if not self.ended and self.gone_at is None:
                self.gone_at = now
            return None
        return item

    def _foreign(self) -> None:
        """Drop the held 'end' or 'abort': the world did not send it."""
        self.ending = None
        self.on_foreign()
