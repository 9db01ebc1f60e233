"""Worlds nobody tuned for: a scenario's ``[world.generate]`` table describes
a family of worlds, and each seed draws one.

``realise`` turns a scenario and its seed into the concrete world of that
seed: the drawn obstacles join the scenario's own, and the target's start
moves by its drawn spread. The draws come from their own stream
(``ROLE_GENERATE``), so every process of a fleet draws the same world from
the seed alone, and a scenario without a generator is left as it is. The
realised scenario has no generator left (it is concrete), so writing it out
and loading it again gives the same world; the record's header keeps it.

Placement is random sequential: each obstacle is drawn until it keeps
``min_gap_m`` of free water to those before it and ``clearance_m`` to every
start and to the target's start. ``capacity`` bounds what can fit, from the
settings alone, so a family that cannot be drawn is refused when the
scenario is loaded rather than at some seed of a study.
"""

from __future__ import annotations

import dataclasses
import math
from typing import TYPE_CHECKING

import numpy as np

from auvhunt.scenarios.layout import start_positions
from auvhunt.scenarios.seeding import ROLE_GENERATE, stream

if TYPE_CHECKING:
    from auvhunt.scenarios.schema import Scenario

# Random sequential placement of discs jams near 0.55 of the plane; past this
# share of the room, draws may fail, so such a family is refused up front.
PACKING_LIMIT = 0.35
# Tries per obstacle before a draw gives up.
ATTEMPTS = 2000


def _geometry(sc: Scenario) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The nominal start grid, its centre, and the nominal target start."""
    starts = start_positions(sc.fleet, rng=None)
    return starts, starts.mean(axis=0), np.asarray(sc.target.start_m, dtype=float)


def _counts(sc: Scenario) -> tuple[int, int]:
    """Obstacles placed in the approach corridor, and in the area."""
    g = sc.world.generate
    total = g.obstacles + g.moving_obstacles
    corridor = int(round(g.approach_share * total))
    return corridor, total - corridor


def _area(sc: Scenario, starts: np.ndarray, target_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The corners (low, high) of the area, round the starts and any target start."""
    g = sc.world.generate
    reach = g.target_distance_spread_m
    pts = np.vstack([starts, target_m[None, :]])
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    if g.target_bearing_spread_deg:  # the target may turn round the centre
        centre = starts.mean(axis=0)
        r = float(np.linalg.norm(target_m - centre))
        lo, hi = np.minimum(lo, centre - r), np.maximum(hi, centre + r)
    return lo - reach - g.area_margin_m, hi + reach + g.area_margin_m


def capacity(sc: Scenario) -> list[tuple[str, int, int]]:
    """(where, obstacles asked for, at most that fit) for the approach
    corridor and the area, from the settings alone: the room left by the
    clearance round the ends, over the room one obstacle of the largest
    radius takes with half the gap round it, times PACKING_LIMIT."""
    g = sc.world.generate
    starts, centre, target = _geometry(sc)
    corridor, area = _counts(sc)
    one = math.pi * (g.radius_m[1] + g.min_gap_m / 2) ** 2
    length = max(float(np.linalg.norm(target - centre)) - 2 * g.clearance_m, 0.0)
    lo, hi = _area(sc, starts, target)
    room = float(np.prod(hi - lo))
    return [("approach corridor", corridor, int(PACKING_LIMIT * length * g.approach_width_m / one)),
            ("area", corridor + area, int(PACKING_LIMIT * room / one))]


def realise(sc: Scenario) -> Scenario:
    """The concrete world of ``sc`` at its seed (``sc`` itself when it has no
    generator). Raises ScenarioError if a draw cannot place an obstacle."""
    from auvhunt.scenarios.schema import GenerateConfig, ObstacleConfig, ScenarioError

    g = sc.world.generate
    if not g.active:
        return sc
    rng = stream(sc.run.seed, ROLE_GENERATE)
    starts, centre, nominal = _geometry(sc)
    fixed = [(np.asarray(o.center_m, dtype=float), o.radius_m) for o in sc.obstacles]
    for _ in range(ATTEMPTS):
        turn = math.radians(rng.uniform(-1, 1) * g.target_bearing_spread_deg)
        c, s = math.cos(turn), math.sin(turn)
        rel = nominal - centre
        target = centre + np.array([c * rel[0] - s * rel[1], s * rel[0] + c * rel[1]])
        r = g.target_distance_spread_m * math.sqrt(rng.random())
        th = 2 * math.pi * rng.random()
        target = target + r * np.array([math.cos(th), math.sin(th)])
        if all(float(np.linalg.norm(q - target)) >= rq + g.clearance_m for q, rq in fixed):
            # the target's cruise turns with its start, so it heads for the
            # fleet's side as in the scenario it was turned from
            vx, vy = sc.target.cruise_velocity_mps
            cruise = [c * vx - s * vy, s * vx + c * vy]
            break
    else:
        raise ScenarioError(f"{sc.source}: world.generate: seed {sc.run.seed}: every drawn "
                            "target start falls on a scenario obstacle")
    lo, hi = _area(sc, starts, np.asarray(sc.target.start_m, dtype=float))
    axis = target - centre
    length = float(np.linalg.norm(axis))
    along = axis / length if length > 0 else np.array([1.0, 0.0])
    across = np.array([-along[1], along[0]])
    placed: list[tuple[np.ndarray, float]] = []
    keep_clear = np.vstack([starts, target[None, :]])
    in_corridor, _ = _counts(sc)
    drawn = []
    for k in range(g.obstacles + g.moving_obstacles):
        radius = float(rng.uniform(g.radius_m[0], g.radius_m[1]))
        for _ in range(ATTEMPTS):
            if k < in_corridor:
                p = centre + rng.uniform(0, length) * along \
                    + rng.uniform(-0.5, 0.5) * g.approach_width_m * across
            else:
                p = rng.uniform(lo, hi)
            if np.min(np.linalg.norm(keep_clear - p, axis=1)) < radius + g.clearance_m:
                continue
            if any(float(np.linalg.norm(q - p)) < radius + rq + g.min_gap_m
                   for q, rq in (*fixed, *placed)):
                continue
            break
        else:
            raise ScenarioError(f"{sc.source}: world.generate: seed {sc.run.seed} could not "
                                f"place obstacle {k + 1} of {g.obstacles + g.moving_obstacles} "
                                f"in {ATTEMPTS} tries: fewer obstacles, or more room")
        placed.append((p, radius))
        velocity = [0.0, 0.0]
        if k >= g.obstacles:  # the moving ones come last
            speed = float(rng.uniform(g.speed_mps[0], g.speed_mps[1]))
            heading = 2 * math.pi * rng.random()
            velocity = [speed * math.cos(heading), speed * math.sin(heading)]
        drawn.append(ObstacleConfig(center_m=[float(p[0]), float(p[1])], radius_m=radius,
                                    velocity_mps=velocity))
    world = dataclasses.replace(sc.world, generate=GenerateConfig())
    tgt = dataclasses.replace(sc.target, start_m=[float(target[0]), float(target[1])],
                              cruise_velocity_mps=cruise)
    table = {f.name: getattr(g, f.name) for f in dataclasses.fields(g)}
    return dataclasses.replace(sc, obstacles=[*sc.obstacles, *drawn], target=tgt, world=world,
                               drawn={"generate": table, "obstacles_drawn": len(drawn)})
