"""The in-process runtime: one loop calls world, channel and brains (DESIGN tick)."""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from agents.brain import Brain
from agents.estimation import estimator_class
from agents.messages import Observation, Packet
from channel import make_channel
from scenarios.metrics import episode_metrics
from scenarios.record import Record, tick_entry
from scenarios.schema import Scenario, to_dict
from world.task import is_complete
from world.world import World

ROLE_WORLD, ROLE_CHANNEL, ROLE_AGENT = 0, 1, 2


def stream(seed: int, role: int, index: int = 0) -> np.random.Generator:
    """The random stream of one role, rebuildable by any process from the seed."""
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(role, index)))


def record_header(sc: Scenario) -> dict[str, Any]:
    return {"scenario": to_dict(sc), "name": sc.run.name, "seed": sc.run.seed,
            "controller": sc.fleet.controller, "count": sc.fleet.count,
            "dt_s": sc.run.dt_s}


@dataclass
class Episode:
    record: Record
    metrics: dict[str, Any]


class Stopper:
    """Decides when the episode ends: run.steps, or settle_steps after completion."""

    def __init__(self, sc: Scenario) -> None:
        self.sc = sc
        self.completion_step: int | None = None
        self.end_tick = sc.run.steps

    def check(self, tick: int, hunters_m: np.ndarray, target_m: np.ndarray) -> bool:
        """Update with the state at ``tick``; True when the run should stop there."""
        if self.completion_step is None and is_complete(hunters_m, target_m, self.sc.task):
            self.completion_step = tick
            self.end_tick = min(self.end_tick, tick + self.sc.run.settle_steps)
        return tick >= self.end_tick


class ShadowScore:
    """Estimators run beside the live one on the same observations and inboxes,
    scored against the truth like the live one (for ablations: 'kalman' vs
    'last' on the very same packets)."""

    def __init__(self, sc: Scenario, names: tuple[str, ...]) -> None:
        self.est = {name: [estimator_class(name)(i, sc) for i in range(sc.fleet.count)]
                    for name in names}
        self.sq: dict[str, list[float]] = {name: [] for name in names}
        self.tsq: dict[str, list[float]] = {name: [] for name in names}

    def step(self, i: int, obs: Observation, inbox: list[Packet], truth_m: np.ndarray,
             target_m: np.ndarray) -> None:
        for name, ests in self.est.items():
            e = ests[i]
            e.update(obs, inbox)
            for j, x, y in e.neighbours(obs.t_s):
                tx, ty = truth_m[int(j)].tolist()
                self.sq[name].append((x - tx) ** 2 + (y - ty) ** 2)
            self.tsq[name].append(float(((e.target(obs.t_s)[0] - target_m) ** 2).sum()))

    def metrics(self) -> dict[str, dict[str, float | None]]:
        def rms(v: list[float]) -> float | None:
            return float(np.sqrt(np.mean(v))) if v else None
        return {name: {"neighbour_rmse_m": rms(self.sq[name]),
                       "target_rmse_m": rms(self.tsq[name])} for name in self.est}


def run_episode(sc: Scenario, shadows: tuple[str, ...] = ()) -> Episode:
    """Run one episode in this process and return its record and metrics.

    ``shadows`` names estimators to score beside the live one (metrics key
    ``estimation_shadow``); they do not steer anything.
    """
    seed = sc.run.seed
    world = World(sc, stream(seed, ROLE_WORLD))
    channel = make_channel(sc, stream(seed, ROLE_CHANNEL))
    brains = [Brain(i, sc, stream(seed, ROLE_AGENT, i)) for i in range(sc.fleet.count)]
    shadow = ShadowScore(sc, shadows) if shadows else None
    rec = Record(record_header(sc))
    stopper = Stopper(sc)
    active = np.ones(sc.fleet.count, dtype=bool)
    compute_s = 0.0
    while True:
        s = world.state
        if stopper.check(s.tick, s.pos_m, s.target_m):
            break
        inboxes, fates = channel.deliver(s.t_s)
        accels = []
        packets = []
        observations = world.observe_all()
        for i, brain in enumerate(brains):
            obs = observations[i]
            t0 = time.perf_counter()
            cmd, out = brain.step(obs, inboxes[i])
            compute_s += time.perf_counter() - t0
            if shadow is not None:
                shadow.step(i, obs, inboxes[i], s.pos_m, s.target_m)
            accels.append(cmd.accel_mps2)
            packets.extend(out)
        accel = np.array(accels, dtype=float).reshape(-1, 2)
        channel.transmit(s.t_s, packets, s.pos_m, active)
        sent, dropped = channel.take_sent()
        rec.ticks.append(tick_entry(s.tick, s.t_s, s.pos_m, s.vel_mps, s.target_m,
                                    s.target_vel_mps, s.obstacles_m, accel, fates, active,
                                    sent=sent, mac_dropped=dropped,
                                    beliefs=[b.last_belief for b in brains]))
        world.step(accel)
    s = world.state
    rec.ticks.append(tick_entry(s.tick, s.t_s, s.pos_m, s.vel_mps, s.target_m,
                                s.target_vel_mps, s.obstacles_m, None, [], active))
    metrics = episode_metrics(sc, rec, stopper.completion_step, compute_s)
    if shadow is not None:
        metrics["estimation_shadow"] = shadow.metrics()
    return Episode(rec, metrics)
