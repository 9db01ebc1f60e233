"""The in-process runtime: one loop calls world, channel and brains directly.

Fast and deterministic; the workhorse of Monte Carlo work and sweeps. It runs
the same tick (``auvhunt.engine.tick``) as the distributed fleet's world node,
with an exchange that steps the channel and every brain in this process.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from auvhunt.agents.brain import Brain
from auvhunt.agents.estimation import estimator_class
from auvhunt.channel import make_channel
from auvhunt.engine.record import Record, record_header
from auvhunt.engine.tick import Exchanged, Lockstep, Ticks
from auvhunt.messages import Observation, Packet, TickEntry
from auvhunt.scenarios.generate import realise
from auvhunt.scenarios.schema import Scenario
from auvhunt.scenarios.seeding import ROLE_AGENT, ROLE_CHANNEL, ROLE_WORLD, stream
from auvhunt.world.world import World, WorldState


@dataclass
class EngineRun:
    """One in-process episode: its record, when it completed, the time spent
    in the AUVs' decision code, and the shadow estimators' scores."""

    record: Record
    completion_step: int | None
    compute_time_s: float
    shadow: dict[str, dict[str, float | None]] | None = None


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

    def scores(self) -> dict[str, dict[str, float | None]]:
        def rms(v: list[float]) -> float | None:
            return float(np.sqrt(np.mean(v))) if v else None
        return {name: {"neighbour_rmse_m": rms(self.sq[name]),
                       "target_rmse_m": rms(self.tsq[name])} for name in self.est}


def run_episode(sc: Scenario, shadows: tuple[str, ...] = ()) -> EngineRun:
    """Run one episode in this process.

    ``shadows`` names estimators to score beside the live one
    (``EngineRun.shadow``); they do not steer anything.
    """
    sc = realise(sc)  # the world of this seed, when the scenario draws one
    seed = sc.run.seed
    world = World(sc, stream(seed, ROLE_WORLD))
    channel = make_channel(sc, stream(seed, ROLE_CHANNEL))
    brains = [Brain(i, sc, stream(seed, ROLE_AGENT, i)) for i in range(sc.fleet.count)]
    shadow = ShadowScore(sc, shadows) if shadows else None
    rec = Record(record_header(sc))

    def exchange(ticks: Ticks, s: WorldState, observations: list[Observation]) -> Exchanged:
        inboxes, fates = channel.deliver(s.t_s)
        commands = {}
        packets: list[Packet] = []
        # CPU time of this thread in the brains (compute_time_s): another
        # process's load does not count, as the wall clock's would
        compute_s = 0.0
        t0 = time.thread_time()
        for i, brain in enumerate(brains):
            if not ticks.active[i]:  # lost (a scripted kill): no brain, no packets
                continue
            commands[i], out = brain.step(observations[i], inboxes[i])
            if shadow is not None:
                compute_s += time.thread_time() - t0
                shadow.step(i, observations[i], inboxes[i], s.pos_m, s.target_m)
                t0 = time.thread_time()
            packets.extend(out)
        compute_s += time.thread_time() - t0
        channel.transmit(s.t_s, packets, s.pos_m, ticks.active)
        sent, dropped = channel.take_sent()
        return Exchanged(commands, compute_s, [], fates, sent, dropped)

    def emit(entry: TickEntry) -> None:
        rec.ticks.append(entry)

    ticks = Ticks(sc, world, Lockstep(), scripted_kills=True)
    ticks.run(exchange, emit)
    return EngineRun(rec, ticks.completion_step, ticks.compute_s,
                     shadow.scores() if shadow is not None else None)
