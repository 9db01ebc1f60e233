"""The world node: the truth, the sensing, and the lockstep clock of the fleet.

Per tick k: publish ``truth`` (time, positions, who is active) and each active
agent's ``obs/<i>``; wait for every active agent's ``cmd/<i>`` of tick k; publish
the tick's record entry on ``rec``; integrate to t_{k+1}. An agent whose
liveliness token vanishes is marked lost: its AUV keeps its last command
('hold') or brakes ('stop'), as ``fleet.on_agent_loss`` says, and the event goes
into the record.
"""

from __future__ import annotations

import time

import msgpack
import numpy as np
import zenoh

from agents.messages import Command, MessageError
from scenarios.node import Bus, NodeError, key_index, parse_alive
from scenarios.record import tick_entry
from scenarios.runtime import ROLE_WORLD, Stopper, stream
from scenarios.schema import Scenario
from world.world import World


def world_main(sc: Scenario):
    n = sc.fleet.count

    def main(session: zenoh.Session, bus: Bus) -> int:
        k = bus.keys
        bus.subscribe(k("cmd/*"), "cmd")
        bus.watch_liveliness()
        bus.announce()
        _wait_for_fleet(bus, n)
        world = World(sc, stream(sc.run.seed, ROLE_WORLD))
        stopper = Stopper(sc)
        active = np.ones(n, dtype=bool)
        last_cmd = np.zeros((n, 2))
        compute_s = 0.0
        events: list[dict] = []
        bus.put(k("ctl"), msgpack.packb({"type": "start"}))
        while True:
            s = world.state
            if stopper.check(s.tick, s.pos_m[active], s.target_m):
                break
            bus.put(k("truth"), msgpack.packb({
                "tick": s.tick, "t": s.t_s, "pos": s.pos_m.ravel().tolist(),
                "active": active.tolist()}))
            for i, obs in enumerate(world.observe_all()):
                if active[i]:
                    bus.put(k(f"obs/{i}"), obs.to_wire())
            got: dict[int, Command] = {}
            tick_events: list[dict] = []
            while any(active[i] and i not in got for i in range(n)):
                tag, key, payload, deleted = bus.get()
                if tag == "alive":
                    who = parse_alive(key)
                    if deleted and who and who[0] == "agent" and active[who[1]]:
                        active[who[1]] = False
                        tick_events.append({"tick": s.tick, "event": "agent_lost",
                                            "agent": who[1]})
                    continue
                i = key_index(key)
                try:
                    cmd = Command.from_wire(payload)
                except MessageError:
                    bus.dropped += 1
                    continue
                if i is None or cmd.agent != i or not 0 <= i < n or cmd.tick != s.tick:
                    bus.dropped += 1
                    continue
                got[i] = cmd
            accel = last_cmd.copy()
            beliefs = []
            for i in range(n):
                if i in got:
                    accel[i] = got[i].accel_mps2
                    compute_s += got[i].compute_s
                    beliefs.append(got[i].belief)
                else:  # lost: hold the last command, or brake
                    if sc.fleet.on_agent_loss == "stop":
                        accel[i] = -s.vel_mps[i] / sc.run.dt_s
                    beliefs.append([[], []])
            last_cmd = accel
            events += tick_events
            entry = tick_entry(s.tick, s.t_s, s.pos_m, s.vel_mps, s.target_m,
                               s.target_vel_mps, s.obstacles_m, accel, [], active,
                               events=tick_events, beliefs=beliefs)
            bus.put(k("rec"), msgpack.packb({**entry, "final": False}))
            world.step(accel)
        s = world.state
        entry = tick_entry(s.tick, s.t_s, s.pos_m, s.vel_mps, s.target_m, s.target_vel_mps,
                           s.obstacles_m, None, [], active)
        bus.put(k("rec"), msgpack.packb({**entry, "final": True}))
        bus.publish_stats()
        bus.put(k("ctl"), msgpack.packb({
            "type": "end", "completion_step": stopper.completion_step,
            "compute_time_s": compute_s, "events": events}))
        time.sleep(0.2)  # let the last messages leave before the session closes
        return 0
    return main


def _wait_for_fleet(bus: Bus, n: int) -> None:
    """Start only when every node is there; a start timeout names the missing."""
    want = {("channel", 0), ("recorder", 0)} | {("agent", i) for i in range(n)}
    seen: set[tuple[str, int]] = set()
    deadline = time.monotonic() + bus.opts.start_timeout_s
    while not want <= seen:
        left = deadline - time.monotonic()
        if left <= 0:
            missing = sorted(want - seen)
            names = ", ".join(f"{r} {i}" if r == "agent" else r for r, i in missing)
            bus.put(bus.keys("ctl"), msgpack.packb({"type": "abort",
                                                    "reason": f"missing: {names}"}))
            raise NodeError(f"start timeout ({bus.opts.start_timeout_s:g} s): "
                            f"missing {names}")
        try:
            tag, key, _, deleted = bus.q.get(timeout=min(left, 0.5))
        except Exception:
            continue
        if tag == "alive":
            who = parse_alive(key)
            if who is None:
                continue
            if deleted:
                seen.discard(who)
            else:
                seen.add(who)
