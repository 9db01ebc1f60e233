"""Communication-aware extensions of HAP-IAPF (ours; docs/robustness.md).

The paper's method assumes every AUV keeps hearing its neighbours. When links
are weak an AUV can fall out of range of the whole fleet before the target
fix reaches it, and then rings the a-priori target point for ever
(docs/paper-notes.md, "Limits"). ``Rejoin`` is the memory that notices this
and says where to go instead; ``Search`` widens the ring round a stale point;
``Sweep`` keeps the fleet abreast until the target is found, so that a target
off the line to its a-priori point is not missed; ``Relay`` keeps a lane of it
a little longer, until a neighbour without the fix has heard it. Each reads
only what the AUV received and the scenario, so every runtime computes the
same thing.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from auvhunt.messages import NO_TARGET, Packet


class Hearing:
    """When the AUV last heard a neighbour, and whether it has been silent
    for ``silence_s`` or longer since."""

    def __init__(self, agent_id: int, silence_s: float) -> None:
        self.agent_id = agent_id
        self.silence_s = silence_s
        self.last_heard_s = 0.0  # the fleet starts together, within range

    def heard(self, t_s: float, inbox: list[Packet]) -> bool:
        """Takes the tick's packets; whether any came from a neighbour."""
        if any(p.sender != self.agent_id for p in inbox):
            self.last_heard_s = t_s
            return True
        return False

    def silent(self, t_s: float) -> bool:
        return t_s - self.last_heard_s >= self.silence_s - 1e-9


class Rejoin:
    """Straggler rejoin (``controller.hap-iapf.rejoin_silence_s``).

    Keeps the latest report of every neighbour ever heard. Once the AUV has
    heard nobody for ``silence_s`` and holds no target fix younger than
    that, ``point`` is the predicted centre of the neighbours it heard last:
    the reports made within ``silence_s`` of the newest one, each moved on at
    its reported velocity for at most ``horizon_s`` (a fleet does not cruise
    on for ever; it slows on its ring). A fresh fix needs no rejoin point:
    the controller steers for the predicted target. An old one is not
    trusted: its prediction runs on along the target's last velocity, and a
    target that turned or stopped is no longer there. Reaching the point
    and still hearing nobody (within ``reached_m`` of it), the AUV gives the
    rejoin up until it hears someone again: the prediction has run out, and
    the believed target is the better guess than a standstill there.

    With ``keeps_fix`` (``rejoin_keeps_fix``), a fix taken no more than
    ``silence_s`` before the newest report heard gives no rejoin point
    either: the neighbours heard last knew the target too and turned for it,
    so the fleet is round the believed target, not where their velocities
    at that time run on to.
    """

    def __init__(self, agent_id: int, silence_s: float, horizon_s: float,
                 reached_m: float, keeps_fix: bool = False) -> None:
        self.agent_id = agent_id
        self.silence_s = silence_s
        self.horizon_s = horizon_s
        self.reached_m = reached_m
        self.keeps_fix = keeps_fix
        self.hearing = Hearing(agent_id, silence_s)
        self.spent = False  # reached the point and still heard nobody
        # per neighbour: x, y (m), vx, vy (m/s), sent (s)
        self._last: dict[int, tuple[float, float, float, float, float]] = {}

    def update(self, t_s: float, inbox: list[Packet]) -> None:
        if self.hearing.heard(t_s, inbox):
            self.spent = False
        for p in inbox:
            if p.sender == self.agent_id:
                continue
            old = self._last.get(p.sender)
            sent_s = p.sent_ms / 1000.0
            if old is None or sent_s > old[4]:
                self._last[p.sender] = (p.pos_cm[0] / 100.0, p.pos_cm[1] / 100.0,
                                        p.vel_cmps[0] / 100.0, p.vel_cmps[1] / 100.0, sent_s)

    def silent(self, t_s: float) -> bool:
        """Whether the AUV has heard nobody for ``silence_s`` or longer."""
        return self.hearing.silent(t_s)

    def point(self, t_s: float, fix_s: float | None,
              pos_m: tuple[float, float]) -> tuple[float, float] | None:
        """Where a silent AUV at ``pos_m`` should steer (None: carry on);
        ``fix_s`` is when its freshest target fix was taken (None: it holds
        none)."""
        if not self._last or not self.silent(t_s) or self.spent:
            return None
        if fix_s is not None and t_s - fix_s < self.silence_s - 1e-9:
            return None
        newest = max(r[4] for r in self._last.values())
        if self.keeps_fix and fix_s is not None and fix_s >= newest - self.silence_s - 1e-9:
            return None  # the fleet heard last went for that target
        sx = sy = 0.0
        k = 0
        for x, y, vx, vy, sent in self._last.values():
            if newest - sent > self.silence_s:
                continue
            dt = min(t_s - sent, self.horizon_s)
            sx += x + vx * dt
            sy += y + vy * dt
            k += 1
        px, py = sx / k, sy / k
        if math.hypot(px - pos_m[0], py - pos_m[1]) <= self.reached_m:
            # There and still alone: the fleet went on where no report says.
            # Hunt again (the believed target) until someone is heard.
            self.spent = True
            return None
        return px, py


class Search:
    """A widening ring where the target is not (``controller.hap-iapf.search_speed_mps``).

    An AUV rings where it believes the target is; with no fix for long (a
    straggler that never got one, or lost the fleet and with it the relayed
    fixes) that point is stale, and a ring of radius R_T round it senses,
    and hears, only out to R_T + L. Once the AUV is on its ring (within
    ``ARRIVED_M`` of its radius) and holds no fix younger than ``fresh_s``,
    the ring widens at ``speed_mps``, up to ``max_m`` more, so the AUV sweeps
    the water round the point until it senses the target or hears a peer
    that relays a fix; a fresh fix gives the hunting ring back at once.
    """

    ARRIVED_M = 2.0

    def __init__(self, speed_mps: float, max_m: float, fresh_s: float) -> None:
        self.speed_mps = speed_mps
        self.max_m = max_m
        self.fresh_s = fresh_s
        self.since_s: float | None = None  # when the search began

    def widen(self, t_s: float, dist_m: float, ring_m: float, fix_s: float | None) -> float:
        """The ring's extra radius (m) at ``t_s`` for an AUV ``dist_m`` from
        the point it rings (radius ``ring_m``), whose freshest fix was taken
        at ``fix_s`` (None: it holds none)."""
        if fix_s is not None and t_s - fix_s < self.fresh_s - 1e-9:
            self.since_s = None
            return 0.0
        if self.since_s is None:
            if dist_m > ring_m + self.ARRIVED_M:
                return 0.0
            self.since_s = t_s
        return min(self.speed_mps * (t_s - self.since_s), self.max_m)


class Sweep:
    """A line-abreast sweep while no target fix has come (``controller.hap-iapf.sweep_spacing_m``).

    The paper's AUVs all steer for the target's a-priori start (its
    assumption 2), so they bunch on one line, and a target that has cruised
    off that line by more than L passes the fleet unseen: it senses the
    hunters at r_T = 2 L and turns away before any of them senses it (the
    near misses of docs/robustness.md). Until the AUV holds a fix, its own
    or relayed, it keeps a lane instead: lanes run parallel to the line
    from the start grid's centre to the a-priori point, ``spacing_m``
    apart, in the order in which the nominal start grid lies across that
    line, ties by id. Each AUV steers for the point ``LEAD_M`` ahead of the
    line on its lane. The line is, for each AUV, where the slowest of itself
    and the neighbours it believes in is along the sweep, but never behind
    ``speed_mps`` x t from the grid's centre: an AUV ahead of the others
    waits for them, one that an obstacle held back catches up (the schedule
    is below the top speed), so the line stays abreast and within hearing,
    and a fix one AUV senses is relayed along it; no AUV waits for ever. The
    sweep ends once the line is ``beyond_m`` past the a-priori point: the
    target was not on the way, and the ring round the point (and the
    ``Search`` that widens it) takes over. The lanes come from the
    scenario alone and the line from what the AUV believes, so every
    runtime computes the same.

    With ``regroup_s`` (``sweep_regroup``), an AUV without a fix that has
    heard nobody for that long steers for the point ahead of the line's
    centre instead of its lane's (or of the rejoin point the same silence
    gives): at the end of the line its one link is the first to break, and
    the ring its lost neighbours close round a target one of them found
    lies nearer the middle than the end.
    """

    LEAD_M = 4.0

    def __init__(self, agent_id: int, starts_m: list[list[float]],
                 prior_m: tuple[float, float], spacing_m: float, speed_mps: float,
                 beyond_m: float, regroup_s: float | None = None) -> None:
        n = len(starts_m)
        cx = sum(p[0] for p in starts_m) / n
        cy = sum(p[1] for p in starts_m) / n
        dx, dy = prior_m[0] - cx, prior_m[1] - cy
        d = math.hypot(dx, dy)
        self.ux, self.uy = (dx / d, dy / d) if d > 0 else (1.0, 0.0)
        across = [((p[0] - cx) * -self.uy + (p[1] - cy) * self.ux, j)
                  for j, p in enumerate(starts_m)]
        rank = sorted(across).index(across[agent_id])
        off = (rank - (n - 1) / 2) * spacing_m
        # the lane: through (ox, oy), along u
        self.ox, self.oy = cx - off * self.uy, cy + off * self.ux
        self.cx, self.cy = cx, cy
        self.speed_mps = speed_mps
        self.hearing = None if regroup_s is None else Hearing(agent_id, regroup_s)
        self.end_m = d + beyond_m  # along u, from the grid's centre
        # a fix came, or the line passed its end: for good; a prior on the
        # grid's centre gives no line to sweep
        self.done = d < 1e-9

    def along(self, x: float, y: float) -> float:
        """How far (x, y) is along the sweep from the grid's centre (m)."""
        return (x - self.ox) * self.ux + (y - self.oy) * self.uy

    def heard(self, t_s: float, inbox: list[Packet]) -> None:
        """Notes whether anyone was heard at ``t_s`` (for the regroup)."""
        if self.hearing is not None:
            self.hearing.heard(t_s, inbox)

    def regrouping(self, t_s: float, has_fix: bool) -> bool:
        """Whether the AUV, at ``t_s``, keeps the line's centre: the regroup
        is on, the sweep is not over, no fix, and nobody heard for ``regroup_s``."""
        h = self.hearing
        return h is not None and not self.done and not has_fix and h.silent(t_s)

    def point(self, t_s: float, has_fix: bool, members_m: list[tuple[float, float]],
              centre: bool = False) -> tuple[float, float] | None:
        """Where the AUV steers at ``t_s`` (None: hunt as usual); ``members_m``:
        its own position and its believed neighbours'; ``centre``: ahead of
        the line's centre instead of the AUV's lane."""
        if self.done or has_fix:
            self.done = True
            return None
        return self.lane(t_s, members_m, centre)

    def lane(self, t_s: float, members_m: list[tuple[float, float]],
             centre: bool = False) -> tuple[float, float] | None:
        """The point ahead of the line on the lane (or the centre), fix or
        not (the relay hold keeps it); None, and the sweep over, once the
        line is past its end."""
        line = max(self.speed_mps * t_s, min(self.along(x, y) for x, y in members_m))
        if line >= self.end_m:
            self.done = True
            return None
        ahead = line + self.LEAD_M
        x0, y0 = (self.cx, self.cy) if centre else (self.ox, self.oy)
        return x0 + ahead * self.ux, y0 + ahead * self.uy


class Relay:
    """The relay hold (``controller.hap-iapf.sweep_relay_s``).

    At 60 % loss a fix crosses each gap of the sweep's line with a chance of
    0.4 a tick, and an AUV that has just been given it turns for the target
    at once: its neighbour further along the line, still without one, falls
    out of hearing within a few ticks and sweeps on alone. The packets say
    who holds a fix (their target fields), so an AUV whose fix came relayed
    keeps its lane, for at most ``hold_s`` after the fix came, while a
    neighbour whose latest packet, sent within ``RECENT_S``, carried no fix
    is nearer to it than to any other neighbour it believes in: that
    neighbour's best link stays until the fix crosses it. The hold is
    decided afresh each tick of that window, the sweep over or not; an AUV
    that senses the target at that tick never holds: it would let the
    target slip away.
    """

    RECENT_S = 3.0

    def __init__(self, agent_id: int, hold_s: float) -> None:
        self.agent_id = agent_id
        self.hold_s = hold_s
        self.fix_since_s: float | None = None  # when the AUV's first fix came
        # per neighbour, its latest packet: sent (s), had a fix, x, y (m)
        self._peers: dict[int, tuple[float, bool, float, float]] = {}

    def update(self, t_s: float, inbox: list[Packet], has_fix: bool) -> bool:
        """Takes the tick's packets; False once the hold is over for good."""
        since = self.fix_since_s
        if since is not None and t_s - since >= self.hold_s - 1e-9:
            return False
        for p in inbox:
            if p.sender == self.agent_id:
                continue
            sent_s = p.sent_ms / 1000.0
            old = self._peers.get(p.sender)
            if old is None or sent_s > old[0]:
                self._peers[p.sender] = (sent_s, p.target_ms != NO_TARGET,
                                         p.pos_cm[0] / 100.0, p.pos_cm[1] / 100.0)
        if has_fix and since is None:
            self.fix_since_s = t_s
        return True

    def holds(self, t_s: float, senses_target: bool, own_m: tuple[float, float],
              neighbours: Sequence[Sequence[float]]) -> bool:
        """Whether the AUV at ``own_m`` keeps its lane at ``t_s``;
        ``neighbours``: the believed ones, (id, x, y)."""
        since = self.fix_since_s
        if since is None or senses_target or t_s - since >= self.hold_s - 1e-9:
            return False
        for j, (sent_s, fixed, x, y) in self._peers.items():
            if fixed or t_s - sent_s > self.RECENT_S + 1e-9:
                continue
            mine = math.hypot(own_m[0] - x, own_m[1] - y)
            if all(mine <= math.hypot(qx - x, qy - y) + 1e-9
                   for k, qx, qy in neighbours if k != j):
                return True
        return False
