"""A safety layer that needs no communication (``fleet.safety_barrier``; ours).

Between the controller and the command: the desired velocity is changed as
little as possible (least squares) so that every body the AUV's own sonar
senses stays out of reach, other hulls and obstacles alike. It reads only the
contacts of this tick's observation, so it works at 100 % packet loss.

The constraint is a discrete-time control barrier function in the manner of
Wang, Ames and Egerstedt, "Safety barrier certificates for collisionless
multirobot systems", IEEE T-RO 33(3), 2017: the closing speed towards a body
may not exceed the speed from which one step, then braking at a_max, still
stops short of it (``safe_closing_speed``). Their barrier h = sqrt(2 a gap) -
closing is the continuous-time form of the same bound; with dt = 1 s and
a_max = 1.5 m/s^2 the discrete form matters (a step covers up to 3 m). The
constraint is linear in the AUV's next velocity. Between two AUVs closing head on it is
shared, as their decentralised form shares it: while the pair closes slower
than the bound, each AUV takes half of the slack, so that both together stay
within it; an excess, each removes alone, so a peer pinned by an obstacle,
which cannot give way, is still safe (the bound assumes one AUV's braking,
so one can always remove it within a_max). A peer moving away may brake at
any time for a body ahead of it, so it also counts as a body that stops: the
AUV keeps within its own stopping distance of where that peer would stop, as
a car keeps its distance behind another. The sonar gives no identity: a body
of a hull's size is taken for a peer that runs the same layer, a larger one
for an obstacle, which does not give way (a constant velocity), so the AUV
takes all of it.

The filtered velocity solves a small quadratic programme exactly (in the
plane, the optimum lies on at most two active constraints, so the candidates
are the desired velocity, its projection on each constraint and the
intersection of each pair). Before that, a body that binds bends the desired
velocity sideways by the speed it takes off, so a head-on meeting becomes a
pass rather than a standstill, the deadlock barrier filters are known for:
both AUVs keep to their right (starboard, as ships do, COLREG rule 14), and
an obstacle is passed on the side the AUV already leans to, in its frame.

Limits. Several peers closing on one AUV from all sides can leave no
velocity that keeps every bound (1,483 ticks in the 3,200 comms-aware runs
of docs/robustness.md); the AUV then keeps the obstacles' bounds and breaks
the peers' least. In that study no hull touched, but five AUVs, deaf to each
other, steered at one point from all sides touched once in a hypothesis
search. Stopping instead avoided that case, and on the study's seeds let
hulls touch on the dynamic world (0.01 contacts per run at 30 and 60 % loss)
and lowered safe success at 60 % loss on the static one from 0.92 to 0.90,
so the layer keeps the least violation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from auvhunt.messages import Contacts

_TOL = 1e-9


def is_hull(radius_m: float, body_radius_m: float) -> bool:
    """Whether a sensed body of ``radius_m`` is taken for a peer's hull (the
    sonar sees size, not identity: a larger body is an obstacle)."""
    return radius_m <= body_radius_m + _TOL


def safe_closing_speed(gap_m: float, a_max: float, dt_s: float) -> float:
    """Largest closing speed v with v dt + v^2 / (2 a_max) <= gap: one step at v,
    then braking at a_max, ends short of the gap."""
    if gap_m <= 0:
        return 0.0
    return a_max * (-dt_s + math.sqrt(dt_s * dt_s + 2 * gap_m / a_max))


@dataclass(frozen=True)
class Barrier:
    """The layer's settings, from the scenario: hull radius (m), the margin
    kept beyond touching hulls and beyond the safety distance (m), the safety
    distance from an obstacle centre (m), the noise allowance on a sensed
    offset (m), a_max (m/s^2), dt (s) and V_max (m/s)."""

    body_radius_m: float
    margin_m: float
    safety_distance_m: float
    noise_m: float
    a_max: float
    dt_s: float
    v_max: float

    def constraints(self, px: float, py: float, vx: float, vy: float,
                    contacts: Contacts) -> list[tuple[float, float, float, bool, float, float]]:
        """Per contact that can bind: (nx, ny, bound, peer, its vx, its vy),
        the half-plane nx vx' + ny vy' <= bound on the next velocity, n the
        unit vector towards the body."""
        out = []
        rb, margin, noise = self.body_radius_m, self.margin_m, self.noise_m
        a, dt, safety, v_max = self.a_max, self.dt_s, self.safety_distance_m, self.v_max
        for qx, qy, wx, wy, r in contacts.rows:
            dx, dy = qx - px, qy - py
            d = math.hypot(dx, dy)
            if d < _TOL:
                continue
            nx, ny = dx / d, dy / d
            peer = is_hull(r, rb)
            keep = (rb + r if peer or rb + r > safety else safety) + margin + noise
            mine = nx * vx + ny * vy
            theirs = nx * wx + ny * wy
            gap = d - keep
            slack = safe_closing_speed(gap, a, dt) - (mine - theirs)
            # A peer coming on takes half of the pair's slack, but all of an
            # excess: one pinned by an obstacle cannot give way.
            b = mine + (0.5 * slack if peer and slack > 0 else slack)
            if peer and theirs > 0:
                # A peer moving away may brake (for a body ahead of it): keep
                # the gap it leaves if it stops, too, as a car keeps behind another.
                b = min(b, safe_closing_speed(gap + theirs * theirs / (2 * a), a, dt))
            if b < v_max:  # otherwise no velocity within V_max can break it
                out.append((nx, ny, b, peer, wx, wy))
        return out

    def filter(self, vx: float, vy: float, px: float, py: float, wx: float, wy: float,
               contacts: Contacts) -> tuple[float, float, tuple[float, float] | None]:
        """The safe velocity nearest the desired (vx, vy), for an AUV at
        (px, py) moving at (wx, wy); also the unit normal of the most binding
        body (None if none binds), for the velocity loop to brake along first."""
        cons = self.constraints(px, py, wx, wy, contacts)
        if not cons:
            return vx, vy, None
        worst, brake = 0.0, None
        bx = by = 0.0  # the sideways bend
        for nx, ny, b, peer, ox, oy in cons:
            cut = nx * vx + ny * vy - b
            if cut <= _TOL:
                continue
            if cut > worst:
                worst, brake = cut, (nx, ny)
            if peer:
                side = -1.0  # starboard: n turned clockwise
            else:
                side = 1.0 if (vx - ox) * -ny + (vy - oy) * nx >= 0 else -1.0
            bx, by = bx - side * cut * ny, by + side * cut * nx
        if brake is None:
            return vx, vy, None
        ux, uy = project(vx + bx, vy + by, [(nx, ny, b, not peer)
                                            for nx, ny, b, peer, _, _ in cons])
        return ux, uy, brake


def project(vx: float, vy: float,
            cons: list[tuple[float, float, float, bool]]) -> tuple[float, float]:
    """The point nearest (vx, vy) with nx x + ny y <= b for every (nx, ny, b,
    hard) (unit normals): the exact solution of the quadratic programme in
    the plane. With no such point, the hard constraints (obstacles, which do
    not give way) come first: of the candidates that keep them, the one that
    breaks the others (peers, which take their own share too) least; with
    none, the one that breaks the hard ones least."""

    def violation(c: tuple[float, float], hard: bool | None = None) -> float:
        x, y = c
        return max((nx * x + ny * y - b for nx, ny, b, h in cons if hard is None or h == hard),
                   default=0.0)

    if violation((vx, vy)) <= _TOL:
        return vx, vy
    cands = [(0.0, 0.0)]
    for nx, ny, b, _ in cons:
        e = nx * vx + ny * vy - b
        cands.append((vx - e * nx, vy - e * ny))
    for i, (ax, ay, ab, _) in enumerate(cons):
        for cx, cy, cb, _ in cons[i + 1:]:
            det = ax * cy - ay * cx
            if abs(det) < 1e-12:
                continue
            cands.append(((ab * cy - ay * cb) / det, (ax * cb - ab * cx) / det))

    def cost(c: tuple[float, float]) -> float:
        return (c[0] - vx) ** 2 + (c[1] - vy) ** 2

    feasible = [c for c in cands if violation(c) <= _TOL]
    if feasible:
        return min(feasible, key=cost)
    keep_hard = [c for c in cands if violation(c, hard=True) <= _TOL]
    if keep_hard:
        return min(keep_hard, key=lambda c: (violation(c, hard=False), cost(c)))
    return min(cands, key=lambda c: violation(c, hard=True))
