"""HAP-IAPF (paper eqs. 10-17) and the baselines APF (eqs. 5-9) and OAPF.

A controller maps one AUV's belief to a desired velocity ("force", m/s, a
pair of floats); the brain turns that into an acceleration command.
Controllers see only the belief: own state, the sensed obstacles, the
estimated neighbours and target.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Protocol, cast

import numpy as np

from auvhunt.scenarios.registry import REGISTRY
from auvhunt.scenarios.schema import ApfConfig, HapIapfConfig, OapfConfig, Scenario

_EPS = 1e-9
# Distances below this are treated as this, so forces stay finite when two
# points coincide (an AUV on an obstacle centre, two AUVs on one spot).
_MIN_DIST_M = 0.05


@dataclass(slots=True)
class Belief:
    """What one AUV knows at a tick, in metres and m/s (a value: not changed
    after it is made; not frozen for speed, see agents/messages.py)."""

    t_s: float
    pos_m: np.ndarray
    vel_mps: np.ndarray
    target_m: np.ndarray
    target_vel_mps: np.ndarray
    neighbours_m: list[tuple[float, float]]  # estimates of the other AUVs
    obstacles_m: np.ndarray   # (m, 2), sensed obstacle centres
    # A point to steer for instead of ringing the target (agents/comms_aware.py):
    # where a straggler rejoins, or a sweeping AUV's lane point; None: hunt as usual.
    rejoin_m: tuple[float, float] | None = None
    # How much wider the ring is while the AUV searches for a target it
    # cannot see (agents/comms_aware.py: Search); 0: the hunting ring.
    search_m: float = 0.0
    # Where the ring spacing reads its ring neighbours from instead of
    # neighbours_m (the hulls the AUV's own sonar senses); None: neighbours_m.
    ring_peers_m: list[tuple[float, float]] | None = None


def _offsets(pos: np.ndarray, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Vectors from ``points`` to ``pos`` and their lengths (floored)."""
    off = pos - points
    d = np.sqrt((off * off).sum(axis=1))
    return off, np.maximum(d, _MIN_DIST_M)


def _central_sum(px: float, py: float, points: Sequence[Sequence[float]], reach: float,
                 c: float, power: int) -> tuple[float, float, float]:
    """Sum over points within ``reach`` of (1/d - c) / d^power * (p - q).

    The one shape of eqs. (9), (11)-(13); returns the sum and the nearest
    distance in reach (inf if none). Plain floats: for a handful of
    neighbours this is faster than numpy on tiny arrays.
    """
    fx = fy = 0.0
    nearest = math.inf
    r2 = reach * reach
    for qx, qy in points:
        dx, dy = px - qx, py - qy
        d2 = dx * dx + dy * dy
        if d2 > r2:
            continue
        d = math.sqrt(d2)
        if d < _MIN_DIST_M:  # comparisons, not max/min: this runs per neighbour
            d = _MIN_DIST_M
        if d < nearest:
            nearest = d
        w = (1.0 / d - c) / d**power
        fx += w * dx
        fy += w * dy
    return fx, fy, nearest


def mu(x: float) -> float:
    """Eq. (15): mu(0) = 1, mu(0.5) = 0.5, mu(1) = 0."""
    x = min(max(x, 0.0), 1.0)
    return 0.5 * (1.0 - math.tan(x * math.pi / 2 - math.pi / 4))


def _norm(v: np.ndarray) -> float:
    return math.hypot(v[0], v[1])


def ring_radius(sc: Scenario, margin: float) -> float:
    """The encirclement radius the controller aims for: R_T, or with a margin
    the largest radius whose ring chord 2 R sin(pi/n) is at most (1 - margin) L
    (ring neighbours stay in range) and that is at most (1 - margin) L itself
    (every AUV on the ring senses the target, rather than living on relayed
    fixes), kept within the completion band at 1.1 (1 - tol) R_T or more."""
    r_t = sc.task.hunt_radius_m
    if margin <= 0:
        return r_t
    n = max(sc.fleet.count, 2)
    reach = (1 - margin) * sc.fleet.sensing_range_m
    fit = min(reach / (2 * math.sin(math.pi / n)), reach)
    return min(r_t, max(fit, 1.1 * (1 - sc.task.ring_tolerance) * r_t))


def ring_spacing(ox: float, oy: float, others: Sequence[tuple[float, float]], ring_m: float,
                 gain: float, cap_mps: float) -> float:
    """Speed along the ring (counter-clockwise positive, m/s) that evens the
    two angular gaps to the AUV's ring neighbours, for an AUV at (ox, oy)
    from the target with the others at ``others`` (same frame): gain x (gap
    ahead - gap behind) / 2 x radius, within +-cap (ours; cyclic spacing as in
    Marshall, Broucke and Francis, IEEE TAC 49(11), 2004). Zero outside the
    completion band [0.5, 1.5] x ring_m, or without a neighbour on the ring."""
    r = math.hypot(ox, oy)
    if not 0.5 * ring_m <= r <= 1.5 * ring_m:
        return 0.0
    me = math.atan2(oy, ox)
    ahead = behind = math.inf
    two_pi = 2 * math.pi
    for qx, qy in others:
        if not 0.5 * ring_m <= math.hypot(qx, qy) <= 1.5 * ring_m:
            continue
        d = (math.atan2(qy, qx) - me) % two_pi  # counter-clockwise from me, [0, 2 pi)
        ahead = min(ahead, d)
        behind = min(behind, two_pi - d)
    if ahead == math.inf:
        return 0.0
    v = gain * (ahead - behind) / 2 * r
    return max(-cap_mps, min(cap_mps, v))


# A critical link starts to pull when it is longer than this share of L.
CONNECTIVITY_ONSET = 0.7


def keep_critical_links(px: float, py: float, neighbours: Sequence[Sequence[float]],
                        range_m: float, gain_mps: float) -> tuple[float, float]:
    """Velocity (m/s) that resists opening the critical links of an AUV at
    (px, py): those to a neighbour within ``range_m`` that no other believed
    neighbour within ``range_m`` of both could relay for (the selective idea
    of Sabattini, Gasparri, Secchi and Chopra, "Enhanced connectivity
    maintenance for multi-robot systems", IFAC SYROCO 2012; the local test is
    ours). Each pulls towards its neighbour with a speed rising from 0 at
    CONNECTIVITY_ONSET x range to ``gain_mps`` at the range; the sum is
    capped at ``gain_mps``."""
    r2 = range_m * range_m
    near = [(qx, qy) for qx, qy in neighbours
            if (qx - px) ** 2 + (qy - py) ** 2 <= r2]
    onset = CONNECTIVITY_ONSET * range_m
    vx = vy = 0.0
    for j, (qx, qy) in enumerate(near):
        d = math.hypot(qx - px, qy - py)
        if d <= onset:
            continue
        if any(k != j and (kx - qx) ** 2 + (ky - qy) ** 2 <= r2
               for k, (kx, ky) in enumerate(near)):
            continue  # a two-hop path through a common neighbour remains
        w = gain_mps * (d - onset) / (range_m - onset) / d
        vx, vy = vx + w * (qx - px), vy + w * (qy - py)
    n = math.hypot(vx, vy)
    if n > gain_mps:
        vx, vy = vx * gain_mps / n, vy * gain_mps / n
    return vx, vy


class HapIapf:
    """Hybrid adaptive preference with improved potential fields."""

    def __init__(self, sc: Scenario, rng: np.random.Generator) -> None:
        self.cfg: HapIapfConfig = sc.controller.hap_iapf
        self.n = sc.fleet.count
        self.L = sc.fleet.sensing_range_m
        self.rng = rng
        half = math.sin(math.pi / max(self.n, 2))
        self.R_T = ring_radius(sc, self.cfg.ring_margin)
        # eqs. (11)-(12): the neighbour term is zero at 1 / c_n.
        literal, chord = self.L / (2 * half), 2 * self.R_T * half
        if self.cfg.ring_margin > 0:  # a ring the fleet can hold: the farther one
            self.c_n = 1 / max(literal, chord)
        elif self.cfg.neighbour_balance == "literal":
            self.c_n = 1 / literal                  # zero at L / (2 sin(pi/n))
        else:
            self.c_n = 1 / chord                    # zero at the ring chord

    def weights(self, c_in: float) -> tuple[float, float, float]:
        """Eq. (16), with k_a read as 2(1 - mu) unless 'literal' is asked for."""
        m = mu(c_in)
        k_a = 2 * m if self.cfg.weights == "literal" else 2 * (1 - m)
        k_b = self.cfg.neighbour_constant
        return k_a, k_b, k_b * m

    def force(self, b: Belief) -> tuple[float, float]:
        cfg = self.cfg
        R = cfg.obstacle_range_m
        px, py = b.pos_m.tolist()
        tx, ty = b.target_m.tolist()
        ring_m = self.R_T + b.search_m
        if b.rejoin_m is not None:  # a straggler: the same pull, to the point itself
            (tx, ty), ring_m = b.rejoin_m, 0.0
        # eq. (10): pull in outside R_T, push out inside.
        ux, uy = tx - px, ty - py
        d_t = max(math.hypot(ux, uy), _EPS)
        g = cfg.target_gain * (d_t - ring_m) / d_t
        ftx, fty = g * ux, g * uy
        nt = abs(g) * d_t
        if nt > cfg.target_force_max:
            ftx, fty = ftx * cfg.target_force_max / nt, fty * cfg.target_force_max / nt
        # eq. (13) and the control input of eq. (14).
        fox, foy, nearest = _central_sum(px, py, b.obstacles_m.tolist(), R, 1.0 / R, 2)
        c_in = min(nearest / R, 1.0)
        # eq. (11) far from obstacles, eq. (12) near them.
        fnx, fny, _ = _central_sum(px, py, b.neighbours_m, self.L, self.c_n,
                                   2 if c_in >= 1.0 else 3)
        k_a, k_b, k_c = self.weights(c_in)
        fnx, fny = fnx * k_b * cfg.neighbour_gain, fny * k_b * cfg.neighbour_gain
        nn = math.hypot(fnx, fny)
        if nn > cfg.neighbour_force_max:  # open point 4: saturated like F_T
            fnx, fny = fnx * cfg.neighbour_force_max / nn, fny * cfg.neighbour_force_max / nn
        ko = k_c * cfg.obstacle_gain
        fx = k_a * ftx + fnx + ko * fox
        fy = k_a * fty + fny + ko * foy
        if cfg.connectivity_gain > 0 and b.neighbours_m:
            # weighted like the target term: it fades where obstacles rule
            kx, ky = keep_critical_links(px, py, b.neighbours_m, self.L, cfg.connectivity_gain)
            fx, fy = fx + 0.5 * k_a * kx, fy + 0.5 * k_a * ky
        if cfg.target_feedforward:
            vx, vy = b.target_vel_mps.tolist()
            fx, fy = fx + 0.5 * k_a * vx, fy + 0.5 * k_a * vy
        peers = b.neighbours_m if b.ring_peers_m is None else b.ring_peers_m
        if cfg.ring_spacing_gain > 0 and b.rejoin_m is None and peers:
            vt = ring_spacing(px - tx, py - ty, [(qx - tx, qy - ty) for qx, qy in peers],
                              ring_m, cfg.ring_spacing_gain, cfg.neighbour_force_max)
            if vt:
                fx, fy = fx - vt * (py - ty) / d_t, fy + vt * (px - tx) / d_t
        if b.search_m > 0 and b.rejoin_m is None:
            # searching: orbit the point (counter-clockwise) as the ring
            # widens, so the widening ring is a spiral that sweeps round it
            vt = cfg.neighbour_force_max
            fx, fy = fx - vt * (py - ty) / d_t, fy + vt * (px - tx) / d_t
        if math.hypot(fx, fy) < cfg.perturbation:
            # Forces cancel: a local minimum. Step aside, perpendicular to the
            # target line, the side drawn from this AUV's own stream.
            side = 1.0 if self.rng.random() < 0.5 else -1.0
            fx -= side * cfg.perturbation * uy / d_t
            fy += side * cfg.perturbation * ux / d_t
        return fx, fy


class Apf:
    """Traditional APF, eqs. (5)-(9); neighbours repel like obstacles within L."""

    def __init__(self, sc: Scenario, rng: np.random.Generator) -> None:
        self.cfg: ApfConfig = sc.controller.apf
        self.L = sc.fleet.sensing_range_m

    def force(self, b: Belief) -> tuple[float, float]:
        cfg = self.cfg
        px, py = b.pos_m.tolist()
        tx, ty = b.target_m.tolist()
        fx, fy = cfg.attraction_gain * (tx - px), cfg.attraction_gain * (ty - py)  # eq. (7)
        # eq. (9): k (1/rho - 1/rho0) (1/rho^2) d(rho^2)/dX, d(rho^2)/dX = 2 (X - X_o)
        rho0 = cfg.obstacle_range_m
        ox, oy, _ = _central_sum(px, py, b.obstacles_m.tolist(), rho0, 1.0 / rho0, 2)
        nx, ny, _ = _central_sum(px, py, b.neighbours_m, self.L, 1.0 / self.L, 2)
        ko, kn = 2 * cfg.obstacle_gain, 2 * cfg.neighbour_gain
        return fx + ko * ox + kn * nx, fy + ko * oy + kn * ny


class Oapf:
    """Optimised APF after the idea of the paper's ref. [21] (our design).

    Global minimum at the target: the obstacle repulsion is scaled by the
    squared distance to the target, so it fades as the AUV reaches the
    target. Step-length adjustment unit: along the force direction, the
    speed is chosen among candidate fractions of V_max as the one whose next
    position has the lowest potential.
    """

    def __init__(self, sc: Scenario, rng: np.random.Generator) -> None:
        self.cfg: OapfConfig = sc.controller.oapf
        self.L = sc.fleet.sensing_range_m
        self.step_m = np.asarray(self.cfg.step_fractions) * sc.fleet.max_speed_mps * sc.run.dt_s
        self.dt_s = sc.run.dt_s

    def potential(self, x: np.ndarray, b: Belief) -> np.ndarray:
        """The potential at each row of ``x`` (k, 2)."""
        cfg = self.cfg
        rho_t2 = ((x - b.target_m) ** 2).sum(axis=1)
        u = 0.5 * cfg.attraction_gain * rho_t2
        neighbours = np.asarray(b.neighbours_m, dtype=float).reshape(-1, 2)
        for pts, gain, rho0, goal in ((b.obstacles_m, cfg.obstacle_gain, cfg.obstacle_range_m,
                                       True),
                                      (neighbours, cfg.neighbour_gain, self.L, False)):
            if not len(pts) or gain == 0:
                continue
            d = np.sqrt(((x[:, None, :] - pts[None, :, :]) ** 2).sum(axis=2))
            d = np.maximum(d, _MIN_DIST_M)
            rep = np.where(d <= rho0, 0.5 * gain * (1 / d - 1 / rho0) ** 2, 0.0).sum(axis=1)
            u = u + (rep * rho_t2 if goal else rep)
        return u

    def force(self, b: Belief) -> tuple[float, float]:
        cfg = self.cfg
        to_t = b.target_m - b.pos_m
        rho_t2 = float(to_t @ to_t)
        f = cfg.attraction_gain * to_t
        if len(b.obstacles_m) and cfg.obstacle_gain:
            off, d = _offsets(b.pos_m, b.obstacles_m)
            near = d <= cfg.obstacle_range_m
            if near.any():
                dn, on = d[near], off[near]
                g = 1 / dn - 1 / cfg.obstacle_range_m
                f = f + ((cfg.obstacle_gain * g * rho_t2 / dn**3)[:, None] * on).sum(axis=0)
                f = f + cfg.obstacle_gain * float((g * g).sum()) * to_t
        if len(b.neighbours_m) and cfg.neighbour_gain:
            off, d = _offsets(b.pos_m, np.asarray(b.neighbours_m, dtype=float))
            near = d <= self.L
            if near.any():
                dn = d[near]
                g = (1 / dn - 1 / self.L) / dn**3
                f = f + ((cfg.neighbour_gain * g)[:, None] * off[near]).sum(axis=0)
        nf = _norm(f)
        if nf < _EPS:
            fx, fy = f.tolist()
            return fx, fy
        u = f / nf
        cand = b.pos_m + self.step_m[:, None] * u
        best = int(np.argmin(self.potential(cand, b)))
        fx, fy = (u * (self.step_m[best] / self.dt_s)).tolist()
        return fx, fy


class Controller(Protocol):
    """A hunting method, built in or a plugin (docs/plugins.md).

    One is built per AUV as ``cls(sc, rng)``: ``sc`` the scenario (the
    method's own keys are ``sc.controller.table(NAME)``), ``rng`` the AUV's
    own generator, the only randomness it may use (a run is then the same
    for a seed in-process, in a pool and in a launched fleet).
    """

    def force(self, b: Belief) -> tuple[float, float]:
        """One tick's decision.

        Args:
            b: what this AUV believes now (never ground truth).

        Returns:
            The desired velocity (vx, vy) in m/s. The brain caps it at V_max;
            the safety layer and the command map (``fleet.command_map``) turn
            it into an acceleration within a_max.
        """
        ...


def make_controller(sc: Scenario, rng: np.random.Generator,
                    name: str | None = None) -> Controller:
    """The controller ``name`` (default: the scenario's) of one AUV."""
    cls = cast(Callable[[Scenario, np.random.Generator], Controller],
               REGISTRY.get("controller", name or sc.fleet.controller).load())
    return cls(sc, rng)
