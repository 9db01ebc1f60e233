"""The agent node: one AUV's brain in its own process.

Per tick: wait for its ``obs/<i>`` and ``inbox/<i>`` of that tick, step the
brain, publish the command (with the brain's compute time and what its
controller believed) on ``cmd/<i>`` and its packets on ``tx/<i>``. A process
of several agents (``--agents-per-process``) gets and sends these as one
batch per kind for all its agents (messages/batch.py), answering a batch
once every part of it is stepped.

An agent the world lost (its host cut off, its process restarted) and hears
again gets the world's ``rejoin``: it answers ``ready`` and takes up the
ticks again at the first observation that comes after a gap (the ticks it
was out); what it held from before is dropped. Through a cut it waits for the world up to
``WORLD_AWAY_S`` (fleet/watch.py) instead of ending.
"""

from __future__ import annotations

import time

from auvhunt.agents.brain import Brain
from auvhunt.fleet.bus import Bus, NodeOptions, open_bus, say
from auvhunt.fleet.counters import Counters
from auvhunt.fleet.intake import AHEAD, TickBuffer
from auvhunt.fleet.machine import Put, Step
from auvhunt.fleet.names import key_index
from auvhunt.fleet.trace import mark
from auvhunt.messages import (
    Abort,
    Command,
    End,
    Inbox,
    MessageError,
    Observation,
    Outbox,
    Packet,
    Refuse,
    Rejoin,
    Sizes,
    Start,
    control_from_wire,
)
from auvhunt.scenarios.schema import Scenario
from auvhunt.scenarios.seeding import ROLE_AGENT, stream

PACKETS_KEPT = 4096  # packets decoded lately that a process keeps at most


class AgentMachine:
    """Agent ``index``'s ticks: its observation and inbox of each tick in,
    its command and packets out, strictly in tick order.

    ``ahead`` counts from the last tick stepped (the buffers' from the next):
    a message more than AHEAD ticks past the last one stepped is dropped.
    """

    def __init__(self, index: int, brain: Brain, counts: Counters,
                 ahead: int = AHEAD, n: int | None = None,
                 packets: dict[bytes, Packet] | None = None) -> None:
        self.index = index
        # the packets decoded lately, shared by the agents of a process: one
        # sender's packet is in the inbox of each of them (emptied when full)
        self.packets: dict[bytes, Packet] = {} if packets is None else packets
        self.sizes = Sizes(n)  # of the fleet, for the world's 'end'
        self.brain = brain
        self.counts = counts
        self.observations: TickBuffer[Observation] = TickBuffer(counts, "observation",
                                                                ahead - 1)
        self.inboxes: TickBuffer[Inbox] = TickBuffer(counts, "inbox", ahead - 1)
        self.done = -1  # the last tick this brain has stepped
        self.rejoining = False  # called back: the next observation sets the tick

    def on_message(self, tag: str, payload: bytes | Observation | Inbox) -> Step:
        """One sample: ``ctl``, ``obs`` (its observation) or ``inbox``; the
        latter two as bytes, or decoded already (a process's ``in``,
        fleet/batching.py)."""
        try:
            if tag == "ctl":
                assert type(payload) is bytes
                msg = control_from_wire(payload, self.sizes)
                if isinstance(msg, Start):
                    return Step(ready=True)
                if isinstance(msg, Rejoin):
                    if msg.agent != self.index:
                        return Step()
                    self.rejoining = True
                    return Step(ready=True, events=[
                        f"called back by the world (tick {msg.tick} or later)"])
                if isinstance(msg, Refuse) and msg.agent != self.index:
                    return Step()  # another agent refused
                return Step(end=msg)  # the end of the run, or this agent refused
            if tag == "obs":
                obs = (payload if isinstance(payload, Observation)
                       else Observation.from_wire(payload))  # type: ignore[arg-type]
                if obs.agent != self.index:
                    raise MessageError("observation for another agent")
                if (self.rejoining and obs.tick > self.done + 1
                        and self.done + 1 not in self.observations):
                    # observations come in order: the ticks in between were
                    # the world's while this agent was out, and will not come
                    self._resume(obs.tick)
                self.observations.offer(obs.tick, obs)
            else:
                if isinstance(payload, Inbox):
                    box = payload
                else:
                    if len(self.packets) > PACKETS_KEPT:
                        self.packets.clear()
                    box = Inbox.from_wire(payload, self.packets)  # type: ignore[arg-type]
                if box.agent != self.index:
                    raise MessageError("inbox for another agent")
                self.inboxes.offer(box.tick, box)
        except MessageError:
            self.counts.drop()
            return Step()
        return self._advance()

    def _resume(self, tick: int) -> None:
        """Take up the ticks again at ``tick`` (the world made the AUV active
        there): the ticks before it are gone."""
        self.rejoining = False
        self.done = tick - 1
        self.observations.skip_to(tick)
        self.inboxes.skip_to(tick)

    def _advance(self) -> Step:
        # Strictly in order: every tick has an observation and an inbox,
        # so the next one is done + 1. A later tick that is complete first
        # (a peer's inbox for it) waits: skipping this one would leave the
        # channel waiting for its packets for good.
        step = Step()
        while self.done + 1 in self.observations and self.done + 1 in self.inboxes:
            tick = self.done + 1
            obs, box = self.observations.take(tick)[0], self.inboxes.take(tick)[0]
            self.done = tick
            t0 = time.thread_time()  # CPU time, as in-process (engine/inprocess.py)
            cmd, out = self.brain.step(obs, box.packets)
            dt = time.thread_time() - t0  # travels with the command: compute_time_s
            # the packets first: the next tick's inboxes wait for them, and
            # a world that hosts the channel (fleet/hub.py) then hands them
            # out before it integrates the commands
            step.puts.append((f"tx/{self.index}", Outbox(self.index, tick, out)))
            step.puts.append((f"cmd/{self.index}", Command(
                self.index, tick, cmd.accel_mps2, dt, cmd.belief)))
        return step


def main(sc: Scenario, opts: NodeOptions, index: int, last: int | None = None) -> int:
    """Run agent ``index`` of run ``opts.run_id`` until the world ends it; with
    ``last``, the agents ``index`` .. ``last`` in this one process
    (``launch --agents-per-process``), over one Zenoh session: each its own
    brain, keys, command key and liveliness token, as if in its own process."""
    ids = list(range(index, index + 1 if last is None else last + 1))
    with open_bus(opts, "agent", index) as bus:
        k = bus.keys
        bus.host_agents(ids)
        # their messages as one batch (messages/batch.py); first, so that a
        # node that sees the agents' own keys matched knows these too
        for a, b in bus.group:
            bus.listen(f"obs/{a}-{b}", f"inbox/{a}-{b}", f"in/{a}-{b}")
        mine: dict[int, list[str]] = {}
        machines: dict[int, AgentMachine] = {}
        packets: dict[bytes, Packet] = {}
        for i in ids:
            bus.listen(f"obs/{i}", f"inbox/{i}")
            mine[i] = [k(f"cmd/{i}"), k(f"tx/{i}")]
            bus.declare(*mine[i], k(f"ready/agent/{i}"), k(f"stats/agent/{i}"))
            machines[i] = AgentMachine(i, Brain(i, sc, stream(sc.run.seed, ROLE_AGENT, i)),
                                       bus.counts, n=sc.fleet.count, packets=packets)
        bus.listen("ctl")
        bus.announce()
        ended: dict[int, End | Abort | Refuse] = {}
        held: list[Put] = []  # the answers to the parts of one batch
        while True:
            tag, key, payload, _ = bus.get()
            if tag in ("obs", "inbox"):
                mark(f"{tag}_in")  # benchmarks/tick_trace.py
            if tag == "ctl":
                targets = list(machines.items())
            else:
                to = key_index(key)
                targets = [(to, machines[to])] if to is not None and to in machines else []
            for i, machine in targets:
                step = machine.on_message(tag, payload)
                if step.ready:
                    bus.ready(mine[i], agent=i)
                for line in step.events:
                    say("agent", i, "event", line)
                held += step.puts
                if step.end is not None:
                    ended[i] = step.end
            if not bus.more():  # the batch is through: its agents' answers as one
                if held:
                    mark("a_think_done")
                    bus.publish(held)
                    mark("a_out")
                held = []
            if len(ended) == len(machines):
                bus.publish_stats()
                time.sleep(0.1)
                return _exit_code(bus, ended)


def _exit_code(bus: Bus, ended: dict[int, End | Abort | Refuse]) -> int:
    """0 when the world ended the run; 1, each reason said, when it aborted
    the run or refused any agent of this process."""
    for i, end in sorted(ended.items()):
        if isinstance(end, Refuse):
            say("agent", i, "error", f"the world did not take this agent back: {end.reason}")
    if any(isinstance(end, Abort) for end in ended.values()):
        return bus.aborted(next(e for e in ended.values() if isinstance(e, Abort)))
    return 1 if any(isinstance(end, Refuse) for end in ended.values()) else 0
