"""The agent node: one AUV's brain in its own process.

Per tick: wait for its ``obs/<i>`` and ``inbox/<i>`` of that tick, step the
brain, publish the command (with the brain's compute time and what its
controller believed) on ``cmd/<i>`` and its packets on ``tx/<i>``.
"""

from __future__ import annotations

import time

from auvhunt.agents.brain import Brain
from auvhunt.fleet.bus import AHEAD, NodeOptions, decode_map, open_bus
from auvhunt.messages import Command, Inbox, MessageError, Observation, Outbox
from auvhunt.scenarios.schema import Scenario
from auvhunt.scenarios.seeding import ROLE_AGENT, stream


def main(sc: Scenario, opts: NodeOptions, index: int) -> int:
    """Run agent ``index`` of run ``opts.run_id`` until the world ends it."""
    with open_bus(opts, "agent", index) as bus:
        k = bus.keys
        bus.subscribe(k(f"obs/{index}"), "obs")
        bus.subscribe(k(f"inbox/{index}"), "inbox")
        bus.subscribe(k("ctl"), "ctl")
        mine = [k(f"cmd/{index}"), k(f"tx/{index}")]
        bus.declare(*mine, k(f"ready/agent/{index}"), k(f"stats/agent/{index}"))
        bus.announce()
        brain = Brain(index, sc, stream(sc.run.seed, ROLE_AGENT, index))
        observations: dict[int, Observation] = {}
        inboxes: dict[int, Inbox] = {}
        done = -1  # the last tick this brain has stepped
        while True:
            tag, key, payload, _ = bus.get()
            try:
                if tag == "ctl":
                    msg = decode_map(payload, ("type",))
                    if msg["type"] == "start":
                        bus.ready(mine)
                    elif msg["type"] in ("end", "abort"):
                        bus.publish_stats()
                        time.sleep(0.1)
                        return bus.aborted(msg) if msg["type"] == "abort" else 0
                    continue
                if tag == "obs":
                    obs = Observation.from_wire(payload)
                    if obs.agent != index:
                        raise MessageError("observation for another agent")
                    if obs.tick > done + AHEAD:
                        raise MessageError("observation too far ahead")
                    if obs.tick <= done or obs.tick in observations:
                        bus.duplicates += 1  # the first of a tick counts
                        continue
                    observations[obs.tick] = obs
                else:
                    box = Inbox.from_wire(payload)
                    if box.agent != index:
                        raise MessageError("inbox for another agent")
                    if box.tick > done + AHEAD:
                        raise MessageError("inbox too far ahead")
                    if box.tick <= done or box.tick in inboxes:
                        bus.duplicates += 1
                        continue
                    inboxes[box.tick] = box
            except MessageError:
                bus.dropped += 1
                continue
            # Strictly in order: every tick has an observation and an inbox,
            # so the next one is done + 1. A later tick that is complete first
            # (a peer's inbox for it) waits: skipping this one would leave the
            # channel waiting for its packets for good.
            while done + 1 in observations and done + 1 in inboxes:
                tick = done + 1
                obs, box = observations.pop(tick), inboxes.pop(tick)
                done = tick
                t0 = time.perf_counter()
                cmd, out = brain.step(obs, box.packets)
                dt = time.perf_counter() - t0  # travels with the command: compute_time_s
                bus.put(k(f"cmd/{index}"), Command(index, tick, cmd.accel_mps2, dt,
                                                   cmd.belief).to_wire())
                bus.put(k(f"tx/{index}"), Outbox(index, tick, out).to_wire())
