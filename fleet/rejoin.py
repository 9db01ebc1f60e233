"""Re-admission: the world takes back an agent it had lost.

An agent is lost when its liveliness token vanishes (its process ended, or
its host's link was down for longer than the Zenoh lease). When the world
hears the token again (a restarted process, a link that came back) it calls
the agent back with a signed ``rejoin`` on ``ctl``, repeated every
``CALL_EVERY_S`` until the agent answers ``ready`` (with its scenario digest
and a command key: the world pins it afresh, since the key of a restarted
process is new). The AUV is active again from a tick after the answer, at
least two ticks after the call the agent answered, so that the channel,
told by the same call, hands out the agent's inboxes of that tick; the tick
entry carries an ``agent_regained`` event. While the AUV was out it held its
last command or braked (``fleet.on_agent_loss``), as for any lost agent.

A state machine fed the ticks, the liveliness and the answers; the world
node moves the messages (fleet/world_node.py).
"""

from __future__ import annotations

import math

from auvhunt.messages import Rejoin

CALL_EVERY_S = 0.2  # how often an unanswered call is repeated (wall clock)
LEAD_TICKS = 2  # a call made in tick k names tick k + LEAD_TICKS


class Rejoins:
    """The agents lost, called back, and due to be active again."""

    def __init__(self) -> None:
        self.lost: set[int] = set()
        self.calling: dict[int, tuple[int, float]] = {}  # agent -> (tick named, when)
        self.admit: dict[int, int] = {}  # agent -> the tick it is active again

    def on_lost(self, agent: int) -> None:
        self.lost.add(agent)
        self.calling.pop(agent, None)
        self.admit.pop(agent, None)

    def on_back(self, agent: int) -> None:
        """Its token is there again: call it back."""
        if agent in self.lost and agent not in self.admit:
            self.calling.setdefault(agent, (-1, -math.inf))

    def calls(self, tick: int, now: float) -> list[Rejoin]:
        """The calls to make in ``tick``: every agent not answered yet, at
        most every ``CALL_EVERY_S``."""
        out = []
        for agent, (_, when) in sorted(self.calling.items()):
            if now - when >= CALL_EVERY_S:
                self.calling[agent] = (tick + LEAD_TICKS, now)
                out.append(Rejoin(agent, tick + LEAD_TICKS))
        return out

    def refuse(self, agent: int) -> None:
        """Its answer runs another scenario: no more calls until it is lost
        and back again (a node restarted once more)."""
        self.calling.pop(agent, None)

    def answered(self, agent: int, tick: int) -> bool:
        """Its ``ready`` came in ``tick``: whether it was called (then it is
        active again from the later of the tick named and the next one)."""
        call = self.calling.pop(agent, None)
        if call is None:
            return False
        self.admit[agent] = max(call[0], tick + 1)
        return True

    def due(self, tick: int) -> list[int]:
        """The agents active again from ``tick``."""
        back = sorted(a for a, t in self.admit.items() if t <= tick)
        for a in back:
            del self.admit[a]
            self.lost.discard(a)
        return back
