"""A pursuit controller: the example of an auvhunt plugin (see README.md)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from auvhunt.plugins import Belief, Scenario, spec


@dataclass(frozen=True)
class PursuitConfig:
    """The table ``[controller.pursuit]``: every key declared with ``spec``, so
    that a bad value is refused by name and ``auvhunt keys`` documents it."""

    gain: float = spec(0.5, "Gain on the radial error to the hunting ring.", "1/s",
                       lo=0.0, strict_lo=True)
    spacing_gain: float = spec(4.0, "Push along the ring away from each neighbour "
                               "within the sensing range, at gain / distance.", "m^2/s",
                               lo=0.0)
    obstacle_gain: float = spec(6.0, "Push away from each sensed obstacle within "
                                "obstacle_range_m, at gain x (1/d - 1/range).", "m^2/s",
                                lo=0.0)
    obstacle_range_m: float = spec(6.0, "Reach of the obstacle push.", "m", lo=0.0,
                                   strict_lo=True)


class Pursuit:
    """Close on the believed target to R_T; spread along the ring; avoid obstacles."""

    config = PursuitConfig

    def __init__(self, sc: Scenario, rng: np.random.Generator) -> None:
        self.cfg: PursuitConfig = sc.controller.table("pursuit")
        self.ring_m = sc.task.hunt_radius_m
        self.reach_m = sc.fleet.sensing_range_m
        self.rng = rng  # the only randomness a controller may use (unused here)

    def force(self, b: Belief) -> tuple[float, float]:
        c = self.cfg
        px, py = float(b.pos_m[0]), float(b.pos_m[1])
        tx, ty = float(b.target_m[0]), float(b.target_m[1])
        dx, dy = tx - px, ty - py
        d = max(math.hypot(dx, dy), 1e-6)
        ux, uy = dx / d, dy / d
        radial = c.gain * (d - self.ring_m)
        vx = radial * ux + float(b.target_vel_mps[0])
        vy = radial * uy + float(b.target_vel_mps[1])
        for nx, ny in b.neighbours_m:  # push along the ring, away from each neighbour
            ox, oy = px - nx, py - ny
            dn = math.hypot(ox, oy)
            if 1e-6 < dn < self.reach_m:
                along = (ox * -uy + oy * ux) / dn  # the side of the line to the target
                side = 1.0 if along >= 0 else -1.0
                vx += side * -uy * c.spacing_gain / dn
                vy += side * ux * c.spacing_gain / dn
        for ox, oy in np.asarray(b.obstacles_m, dtype=float).reshape(-1, 2).tolist():
            ax, ay = px - ox, py - oy
            do = math.hypot(ax, ay)
            if 1e-6 < do < c.obstacle_range_m:
                push = c.obstacle_gain * (1.0 / do - 1.0 / c.obstacle_range_m)
                vx += push * ax / do
                vy += push * ay / do
        return vx, vy
