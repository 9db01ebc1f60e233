"""Ground truth: hunter kinematics (eq. 1), obstacles, the escaping target, sensing."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from auvhunt.messages import Contacts, Observation, TargetFix
from auvhunt.scenarios.layout import start_positions
from auvhunt.scenarios.schema import FleetConfig, Scenario, TargetConfig

_EPS = 1e-9


def integrate(pos: np.ndarray, vel: np.ndarray, accel: np.ndarray, dt_s: float,
              fleet: FleetConfig, disturbance: np.ndarray | None = None
              ) -> tuple[np.ndarray, np.ndarray]:
    """One step of eq. (1) for (n, 2) arrays; returns new (pos, vel).

    The command is clipped to |a| <= a_max, the disturbance f_i is added, the
    speed is clamped to [V_min, V_max] (a speed below V_min keeps its heading,
    or the previous heading if it is zero), and the position advances with the
    new velocity (semi-implicit Euler), so |dp| <= V_max dt always holds.
    Plain floats per AUV: for a fleet of a few tens this is faster than numpy
    on (n, 2) arrays, and gives the same bits.
    """
    a_max, v_min, v_max = fleet.max_accel_mps2, fleet.min_speed_mps, fleet.max_speed_mps
    dist = disturbance.tolist() if disturbance is not None else None
    new_p, new_v = [], []
    for i, ((px, py), (vx, vy), (ax, ay)) in enumerate(
            zip(pos.tolist(), vel.tolist(), accel.tolist(), strict=True)):
        k = min(1.0, a_max / max(math.sqrt(ax * ax + ay * ay), _EPS))
        ax, ay = ax * k, ay * k
        if dist is not None:
            ax, ay = ax + dist[i][0], ay + dist[i][1]
        wx, wy = vx + ax * dt_s, vy + ay * dt_s
        speed = math.sqrt(wx * wx + wy * wy)
        if speed > _EPS:
            hx, hy = wx / speed, wy / speed
        else:
            old = max(math.sqrt(vx * vx + vy * vy), _EPS)
            hx, hy = vx / old, vy / old
        c = min(max(speed, v_min), v_max)
        wx, wy = hx * c, hy * c
        new_v.append((wx, wy))
        new_p.append((px + wx * dt_s, py + wy * dt_s))
    return np.array(new_p).reshape(-1, 2), np.array(new_v).reshape(-1, 2)


def disc_samples(rng: np.random.Generator, n: int, radius: float) -> np.ndarray:
    """n points uniform in a disc of the given radius."""
    r = radius * np.sqrt(rng.random(n))
    th = 2 * np.pi * rng.random(n)
    return np.stack([r * np.cos(th), r * np.sin(th)], axis=1)


def target_velocity(cfg: TargetConfig, target_m: np.ndarray, cruise_mps: np.ndarray,
                    hunters_m: np.ndarray, obstacles_m: np.ndarray) -> np.ndarray:
    """The intelligent target's velocity (paper section 2.2).

    With no hunter within r_T it cruises (``cruise_mps``). Otherwise it flees
    along the mean of the unit vectors pointing away from each hunter in range,
    at V_T2 times that mean's length (the mean resultant length of the threat
    bearings): chased from one side it runs at V_T2, from a half ring at about
    0.64 V_T2, and a closed even ring leaves it nowhere to go ("its speed and
    movement direction will be affected due to the hunting influence",
    section 2.2). Obstacles within ``obstacle_range_m`` push it away as well
    (our addition). Plain floats: faster than numpy on two-element arrays.
    """
    tx, ty = target_m.tolist()
    px = py = 0.0  # the obstacles' push
    if cfg.avoid_obstacles:
        reach = cfg.obstacle_range_m
        for ox, oy in obstacles_m.tolist():
            dx, dy = tx - ox, ty - oy
            d = math.sqrt(dx * dx + dy * dy)
            if _EPS < d < reach:
                w = reach / d - 1.0
                px, py = px + dx / d * w, py + dy / d * w
    sx = sy = 0.0  # sum of the unit vectors away from the threats
    threats = 0
    for hx, hy in hunters_m.tolist():
        dx, dy = tx - hx, ty - hy
        d = math.sqrt(dx * dx + dy * dy)
        if _EPS < d <= cfg.sensing_range_m:
            sx, sy, threats = sx + dx / d, sy + dy / d, threats + 1
    if threats == 0:
        cx, cy = cruise_mps.tolist()
        if px == 0.0 and py == 0.0:
            return np.array([cx, cy])
        c = math.sqrt(cx * cx + cy * cy)
        ux, uy = cx + px * c, cy + py * c
        n = max(math.sqrt(ux * ux + uy * uy), _EPS)
        return np.array([ux / n * c, uy / n * c])
    sx, sy = sx / threats + px, sy / threats + py
    n = max(math.sqrt(sx * sx + sy * sy), _EPS)
    v = cfg.escape_speed_mps
    if cfg.escape_model == "constant":
        return np.array([v * sx / n, v * sy / n])
    f = min(1.0, 1.0 / n)  # the mean resultant length, at most 1
    return np.array([v * (sx * f), v * (sy * f)])


@dataclass
class WorldState:
    tick: int
    t_s: float
    pos_m: np.ndarray        # (n, 2) hunters
    vel_mps: np.ndarray      # (n, 2)
    target_m: np.ndarray     # (2,)
    target_vel_mps: np.ndarray
    obstacles_m: np.ndarray  # (m, 2)


class World:
    """The ground truth of one episode, advanced one tick at a time."""

    def __init__(self, scenario: Scenario, rng: np.random.Generator) -> None:
        self.sc = scenario
        self.rng = rng
        f, t = scenario.fleet, scenario.target
        pos = start_positions(f, rng)
        target0 = np.asarray(t.start_m, dtype=float)
        to_target = target0 - pos
        heading = to_target / np.maximum(np.linalg.norm(to_target, axis=1, keepdims=True), _EPS)
        turn = np.radians(rng.uniform(-1, 1) * t.cruise_heading_spread_deg)
        c, s_ = np.cos(turn), np.sin(turn)
        vx, vy = t.cruise_velocity_mps
        self.cruise_mps = np.array([c * vx - s_ * vy, s_ * vx + c * vy])
        obs = scenario.obstacles
        self.obstacle_vel_mps = np.array([o.velocity_mps for o in obs], dtype=float).reshape(-1, 2)
        self.obstacle_radius_m = np.array([o.radius_m for o in obs], dtype=float)
        self.state = WorldState(
            tick=0, t_s=0.0, pos_m=pos, vel_mps=heading * f.min_speed_mps,
            target_m=target0,
            target_vel_mps=np.zeros(2),
            obstacles_m=np.array([o.center_m for o in obs], dtype=float).reshape(-1, 2))
        self.state.target_vel_mps = target_velocity(
            t, target0, self.cruise_mps, pos, self.state.obstacles_m)

    @property
    def n(self) -> int:
        return self.sc.fleet.count

    def observe_all(self) -> list[Observation]:
        """Every AUV's observation of this tick, in id order (one pass for all).

        Ranges decide on the truth; the noise of world.* is then added (drawn
        for every AUV every tick when its std is set, so the stream does not
        depend on who sees what).
        """
        s, w, n = self.state, self.sc.world, self.n
        L = self.sc.fleet.sensing_range_m
        rt2 = (w.target_range_m or L) ** 2
        ro2 = (w.obstacle_range_m or L) ** 2
        pos, vel = s.pos_m.copy(), s.vel_mps.copy()
        dt = s.target_m - pos
        sees_target = (dt * dt).sum(axis=1) <= rt2
        m = len(s.obstacles_m)
        if m:
            do = pos[:, None, :] - s.obstacles_m[None, :, :]
            seen = (do * do).sum(axis=2) <= ro2
        else:
            seen = np.zeros((n, 0), dtype=bool)
        g = self.rng
        nav_p = g.normal(0, w.nav_position_std_m, (n, 2)) if w.nav_position_std_m else None
        nav_v = g.normal(0, w.nav_velocity_std_mps, (n, 2)) if w.nav_velocity_std_mps else None
        tp = g.normal(0, w.target_position_std_m, (n, 2)) if w.target_position_std_m else None
        tv = (g.normal(0, w.target_velocity_std_mps, (n, 2))
              if w.target_velocity_std_mps else None)
        op = (g.normal(0, w.obstacle_position_std_m, (n, m, 2))
              if w.obstacle_position_std_m and m else None)
        own_p = pos + nav_p if nav_p is not None else pos
        own_v = vel + nav_v if nav_v is not None else vel
        contacts = self._contacts(own_p, own_v) if self.sc.fleet.safety_barrier else None
        exact = TargetFix(s.target_m.copy(), s.target_vel_mps.copy(), s.t_s,
                          w.target_position_std_m)
        out = []
        none = np.zeros((0, 2))
        any_seen = seen.any(axis=1).tolist()
        target_seen = sees_target.tolist()
        for i in range(n):
            if any_seen[i]:
                row = seen[i]
                om = s.obstacles_m[row] if op is None else s.obstacles_m[row] + op[i][row]
                ov = self.obstacle_vel_mps[row]
            else:
                om, ov = none, none
            fix = None
            if target_seen[i]:
                fix = exact if tp is None and tv is None else TargetFix(
                    s.target_m + (tp[i] if tp is not None else 0.0),
                    s.target_vel_mps + (tv[i] if tv is not None else 0.0), s.t_s,
                    w.target_position_std_m)
            out.append(Observation(i, s.tick, s.t_s, own_p[i], own_v[i], om, ov, fix,
                                   None if contacts is None else contacts[i]))
        return out

    def _contacts(self, own_p: np.ndarray, own_v: np.ndarray) -> list[Contacts]:
        """What each AUV's own sonar senses: every other hull and every
        obstacle whose centre is within ``world.contact_range_m``, nearest
        first, with no identity. The sonar measures offsets, so a contact is
        the AUV's believed position and velocity plus the true offset (and
        ``world.obstacle_position_std_m`` of noise on the position offset,
        drawn for every pair every tick, so the stream does not depend on who
        senses whom)."""
        s, sc, n = self.state, self.sc, self.n
        reach = sc.world.contact_range_m or sc.fleet.sensing_range_m
        r2 = reach * reach
        rb = sc.fleet.body_radius_m
        bodies = [(x, y, vx, vy, rb) for (x, y), (vx, vy)
                  in zip(s.pos_m.tolist(), s.vel_mps.tolist(), strict=True)]
        bodies += [(x, y, vx, vy, r) for (x, y), (vx, vy), r
                   in zip(s.obstacles_m.tolist(), self.obstacle_vel_mps.tolist(),
                          self.obstacle_radius_m.tolist(), strict=True)]
        std = sc.world.obstacle_position_std_m
        noise = self.rng.normal(0, std, (n, len(bodies), 2)).tolist() if std else None
        out = []
        # Plain floats: a few tens of bodies cost less so than in numpy.
        for i, ((px, py, vx, vy, _), (ox, oy), (ux, uy)) in enumerate(
                zip(bodies, own_p.tolist(), own_v.tolist(), strict=False)):  # hulls first
            near = []
            for j, (bx, by, wx, wy, r) in enumerate(bodies):
                dx, dy = bx - px, by - py
                d2 = dx * dx + dy * dy
                if d2 <= r2 and j != i:
                    if noise is not None:
                        nx, ny = noise[i][j]
                        dx, dy = dx + nx, dy + ny
                    near.append((d2, j, ox + dx, oy + dy, ux + (wx - vx), uy + (wy - vy), r))
            near.sort()  # nearest first (ties by index: never by who it is)
            out.append(Contacts([c[2:] for c in near]))
        return out

    def step(self, accel_mps2: np.ndarray) -> None:
        """Apply every AUV's command and advance the world to the next tick.

        An AUV whose agent is lost still moves (on its held or braking
        command) and is still seen by the target: it is physically there.
        """
        s, sc = self.state, self.sc
        dt = sc.run.dt_s
        dist = None
        if sc.world.disturbance_mps2 > 0:
            dist = disc_samples(self.rng, self.n, sc.world.disturbance_mps2)
        # The target decides from the state at t_k, like the hunters did.
        s.target_vel_mps = target_velocity(sc.target, s.target_m, self.cruise_mps,
                                           s.pos_m, s.obstacles_m)
        s.pos_m, s.vel_mps = integrate(s.pos_m, s.vel_mps, accel_mps2, dt, sc.fleet, dist)
        s.target_m = s.target_m + s.target_vel_mps * dt
        s.obstacles_m = s.obstacles_m + self.obstacle_vel_mps * dt
        s.tick += 1
        s.t_s = s.tick * dt
