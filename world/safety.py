"""Contacts between ticks: collisions and safety-distance breaches, checked
over each step's motion, not only at its ends.

Within a step every body moves in a straight line at a constant velocity:
an AUV's position advances with its new velocity (``world.integrate``,
semi-implicit Euler) and an obstacle's with its own. So the distance of two
bodies over the step, from the relative position r0 at its start to r1 at
its end, is that of the segment r0 + s (r1 - r0), s in [0, 1], to the
origin: the closest is at s* = -(r0 . d) / (d . d), d = r1 - r0. A step
counts its closest approach when s* falls inside it, else its end (the
start is the step before's end, counted there). The distance is convex in
s, so a contact is one stretch of a step: it goes on into the next step
only if it lasts to the step's end. At 3 m/s and 1 s steps two
hulls 1 m across pass through each other between two ticks that see them
metres apart: a check of the ticks alone misses the contact.
"""

from __future__ import annotations

import math

import numpy as np

from auvhunt.messages import Event
from auvhunt.scenarios.schema import Scenario

Contact = tuple[str, int, int]  # ("obstacle" | "safety" | "auv", agent, obstacle or agent)
Near = dict[Contact, tuple[float, bool]]  # its least distance in the step; still at its end


def closest_in_step(r0: np.ndarray, r1: np.ndarray) -> np.ndarray:
    """Squared distances of relative positions moving from ``r0`` to ``r1``
    (arrays of (..., 2)) in a straight line: the closest approach inside the
    step, or its end; the end's, bit for bit, when it is the closer."""
    d = r1 - r0
    end2 = r1[..., 0] * r1[..., 0] + r1[..., 1] * r1[..., 1]
    dd = d[..., 0] * d[..., 0] + d[..., 1] * d[..., 1]
    dot = r0[..., 0] * d[..., 0] + r0[..., 1] * d[..., 1]
    s = np.divide(-dot, dd, out=np.zeros_like(dd), where=dd > 0)
    mx, my = r0[..., 0] + s * d[..., 0], r0[..., 1] + s * d[..., 1]
    mid2 = mx * mx + my * my
    return np.where((s > 0) & (s < 1), np.minimum(end2, mid2), end2)


def _closest2(ax: float, ay: float, bx: float, by: float) -> float:
    """``closest_in_step`` of one relative position (plain floats, the same
    operations in the same order)."""
    dx, dy = bx - ax, by - ay
    end2 = bx * bx + by * by
    dd = dx * dx + dy * dy
    if dd > 0:
        s = -(ax * dx + ay * dy) / dd
        if 0 < s < 1:
            mx, my = ax + s * dx, ay + s * dy
            return min(end2, mx * mx + my * my)
    return end2


class SafetyWatch:
    """Collisions and safety-distance breaches, as events, step by step.

    ``collision``: an AUV's hull (``fleet.body_radius_m``) touches an
    obstacle (centre distance below radius + hull radius) or another hull
    (below two hull radii). ``safety_breach``: an AUV closer to an obstacle
    centre than ``world.safety_distance_m``. Each is checked over the step
    that ends at a tick (the module's docstring): an event marks the tick
    whose step a contact begins in (it is not repeated while the contact
    lasts to the end of a step) and gives the closest distance in that step,
    in metres between centres.
    """

    def __init__(self, sc: Scenario, obstacle_radius_m: np.ndarray) -> None:
        body = sc.fleet.body_radius_m
        self._hit = (obstacle_radius_m + body).tolist()
        self.hull_m = 2 * body
        self.safety_m = sc.world.safety_distance_m
        self._open: set[Contact] = set()  # contacts going on
        self._before: tuple[np.ndarray, np.ndarray] | None = None  # the last tick's bodies

    NUMPY_FROM = 24  # fleets this large check all pairs at once (numpy), smaller ones loop

    def _near_looped(self, pos_m: np.ndarray, obstacles_m: np.ndarray,
                     before: tuple[np.ndarray, np.ndarray] | None = None) -> Near:
        """Every contact in the step from ``before`` (positions and obstacles;
        None: the ends only) to now, with its least distance and whether it
        lasts to now: plain floats with squared distances, pair by pair
        (faster than numpy for a few tens)."""
        now: Near = {}
        pos = pos_m.tolist()
        was, obs_was = (pos, obstacles_m.tolist()) if before is None else (
            before[0].tolist(), before[1].tolist())
        safety2 = self.safety_m * self.safety_m
        for j, ((ox, oy), (qx, qy), hit) in enumerate(zip(
                obstacles_m.tolist(), obs_was, self._hit, strict=True)):
            reach2 = max(hit * hit, safety2)
            for i, ((x, y), (u, v)) in enumerate(zip(pos, was, strict=True)):
                ex, ey = x - ox, y - oy
                d2 = _closest2(u - qx, v - qy, ex, ey)
                if d2 < reach2:
                    d, e = math.sqrt(d2), math.sqrt(ex * ex + ey * ey)
                    if d < hit:
                        now["obstacle", i, j] = (d, e < hit)
                    if d < self.safety_m:
                        now["safety", i, j] = (d, e < self.safety_m)
        hull2 = self.hull_m * self.hull_m
        for i, ((x, y), (u, v)) in enumerate(zip(pos, was, strict=True)):
            for k in range(i + 1, len(pos)):
                (x2, y2), (u2, v2) = pos[k], was[k]
                ex, ey = x - x2, y - y2
                d2 = _closest2(u - u2, v - v2, ex, ey)
                if d2 < hull2:
                    now["auv", i, k] = (math.sqrt(d2), ex * ex + ey * ey < hull2)
        return now

    def _near_numpy(self, pos_m: np.ndarray, obstacles_m: np.ndarray,
                    before: tuple[np.ndarray, np.ndarray] | None = None) -> Near:
        """``_near_looped`` for all pairs at once, the same float operations
        in the same order (so the same distances, bit for bit)."""
        now: Near = {}
        was, obs_was = (pos_m, obstacles_m) if before is None else before
        if len(obstacles_m):
            r1 = pos_m[:, None, :] - obstacles_m[None, :, :]
            d2 = closest_in_step(was[:, None, :] - obs_was[None, :, :], r1)
            hit = np.asarray(self._hit)
            reach2 = np.maximum(hit * hit, self.safety_m * self.safety_m)
            for i, j in zip(*np.nonzero(d2 < reach2[None, :]), strict=True):
                d = math.sqrt(float(d2[i, j]))
                ex, ey = float(r1[i, j, 0]), float(r1[i, j, 1])
                e = math.sqrt(ex * ex + ey * ey)
                if d < self._hit[j]:
                    now["obstacle", int(i), int(j)] = (d, e < self._hit[j])
                if d < self.safety_m:
                    now["safety", int(i), int(j)] = (d, e < self.safety_m)
        # hull on hull: only the pairs that can touch within the step, those
        # nearer at its end than two hull radii plus what both moved in it
        # (the least distance of a step is at most that much below the end's)
        x, y = pos_m[:, 0], pos_m[:, 1]
        dx, dy = x[:, None] - x[None, :], y[:, None] - y[None, :]
        moved = 0.0 if before is None else float(np.sqrt(((pos_m - was) ** 2).sum(axis=1)).max())
        reach = self.hull_m + 2 * moved + 1e-9
        hull2 = self.hull_m * self.hull_m
        ii, kk = np.nonzero(np.triu(dx * dx + dy * dy < reach * reach, 1))
        r1 = pos_m[ii] - pos_m[kk]
        d2 = closest_in_step(was[ii] - was[kk], r1)
        for c in np.flatnonzero(d2 < hull2):
            ex, ey = float(r1[c, 0]), float(r1[c, 1])
            now["auv", int(ii[c]), int(kk[c])] = (math.sqrt(float(d2[c])),
                                                  ex * ex + ey * ey < hull2)
        return now

    def check(self, tick: int, pos_m: np.ndarray, obstacles_m: np.ndarray
              ) -> list[Event]:
        """The events that begin in the step that ends at ``tick`` (state
        positions; the first call: at that tick)."""
        near = self._near_numpy if len(pos_m) >= self.NUMPY_FROM else self._near_looped
        now = near(pos_m, obstacles_m, self._before)
        self._before = (pos_m.copy(), obstacles_m.copy())
        if not now and not self._open:
            return []
        events: list[Event] = []
        for (kind, i, j), (dist, _) in sorted(now.items()):
            if (kind, i, j) in self._open:
                continue
            e: Event = {"tick": tick, "event": "safety_breach" if kind == "safety" else "collision",
                        "agent": i}
            if kind == "auv":
                e["other_agent"] = j
            else:
                e["obstacle"] = j
            e["distance_m"] = dist
            events.append(e)
        self._open = {c for c, (_, lasts) in now.items() if lasts}
        return events
