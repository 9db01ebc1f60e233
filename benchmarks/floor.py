"""Benchmark: the floor of a distributed tick, the in-process episode split
over processes with nothing else, against the launched fleet.

The world's process runs the in-process runtime's own tick (world, channel,
record kept in memory) and, at each exchange, puts every agent's
observation and inbox to the process(es) of agents as one message and
waits for their commands and packets, one message from each; the agents'
process steps the same brains as the in-process runtime. Nothing else: no
checks, signatures, machines, telemetry or recorder. On the wire, pickle
(the objects as they are: both ends are this benchmark's own processes on
loopback) or, with ``--wire msgpack``, the fleet's own messages
(``to_wire`` and ``from_wire`` of the observations, packets and commands,
gathered into one msgpack array each way), or with ``--wire columns`` the
tick as the fleet's own ``in`` and ``out`` of a process of agents
(messages/columns.py: one array per field for all the agents, each packet
once, every field checked on decoding; no signatures). The launcher's Zenoh pools, peer
mode, express publishers, each process reading its subscriber's channel
(the cheapest hand-off, benchmarks/handoff.py). Each run's record is
checked against the in-process one, bit for bit.

So the floor's tick is the in-process work plus two hops (one to the
agents, one back) and the encoding. Per round, with
the in-process tick of the same scenario taken as benchmarks/fleet_cpu.py
takes it (the faster of a 300-tick episode before and one after): the
floor with 1 (and 2: the brains side by side on the two cores) processes
of agents, mid-run (ticks 500 to the end of a 2,000-tick run), and the
launched fleet (`auvhunt launch --agents-per-process 8 --hub`, mid-run,
benchmarks/fleet_cpu.py); ms per tick and each over in-process. Each side
times its encoding and decoding on the tick's path (both ways; of two
processes of agents the slower's), and the floor less it is given too:
what the split and the hops cost without any.
Usage: python benchmarks/floor.py [--rounds R] [--processes 1,2] [--wire pickle,msgpack,columns]
       [--fleet yes|no]
"""

from __future__ import annotations

import argparse
import contextlib
import hashlib
import io
import json
import os
import pickle
import subprocess
import sys
import time
from typing import Any

from fleet_cpu import SCENARIO, measure  # benchmarks/fleet_cpu.py
from handoff import RUNTIME, peer_session  # benchmarks/handoff.py: the launcher's pools

TICKS = 2000
SKIP = 500  # ticks of the start, the capture and the settling left out


def session(role: str, endpoint: str, part: int) -> tuple[Any, Any, Any]:
    """A peer session on ``endpoint``, its publisher and its subscriber:
    the world puts on ``floor/in`` and hears ``floor/out/*``; agents'
    process ``part`` the other way round."""
    import zenoh

    s = peer_session(endpoint, listen=role == "world")
    mine, theirs = (("floor/in", "floor/out/*") if role == "world"
                    else (f"floor/out/{part}", "floor/in"))
    pub = s.declare_publisher(mine, congestion_control=zenoh.CongestionControl.BLOCK,
                              reliability=zenoh.Reliability.RELIABLE, express=True)
    sub = s.declare_subscriber(theirs, zenoh.handlers.FifoChannel(64))
    deadline = time.monotonic() + 20.0
    while not pub.matching_status.matching:
        if time.monotonic() > deadline:
            raise SystemExit(f"{role}: no peer within 20 s")
        time.sleep(0.01)
    return s, pub, sub


def scenario() -> Any:
    from auvhunt.scenarios import load
    from auvhunt.scenarios.generate import realise

    return realise(load(SCENARIO, [f"run.steps={TICKS}", f"run.settle_steps={TICKS}"]))


def _cols_in(observations: list[Any], inboxes: list[Any]) -> bytes:
    """The tick as the fleet's ``in`` (messages/columns.py)."""
    from auvhunt.messages import Inbox
    from auvhunt.messages.columns import in_wire

    return in_wire(observations, [Inbox(o.agent, o.tick, box)
                                  for o, box in zip(observations, inboxes, strict=True)])


def _cols_in_decode(data: bytes) -> tuple[list[Any], list[Any]]:
    from auvhunt.messages.columns import in_from_wire

    got = in_from_wire(data, 0, 1 << 30)
    return ([m for kind, m in got if kind == "obs"],
            [m.packets for kind, m in got if kind == "inbox"])  # type: ignore[union-attr]


def _cols_out(commands: dict[int, Any], packets: list[Any], compute_s: float) -> bytes:
    """The answer as the fleet's ``out`` (unsigned), the compute time beside."""
    import msgpack

    from auvhunt.messages import Outbox
    from auvhunt.messages.columns import out_wire

    outboxes = [Outbox(i, c.tick, [p for p in packets if p.sender == i])
                for i, c in commands.items()]
    return msgpack.packb([out_wire(outboxes, list(commands.values()), lambda *_: None),
                          compute_s])


def _cols_out_decode(data: bytes, n: int) -> tuple[dict[int, Any], list[Any], float]:
    import msgpack

    from auvhunt.messages.columns import out_from_wire

    out, compute_s = msgpack.unpackb(data)
    _, got = out_from_wire(out, 0, n - 1, n)
    return ({m.agent: m for kind, m, _ in got if kind == "cmd"},
            [p for kind, m, _ in got if kind == "tx" for p in m.packets],  # type: ignore[union-attr]
            compute_s)


def pack_in(wire: str, observations: list[Any], inboxes: list[Any]) -> bytes:
    """The world's message of a tick: every agent's observation and inbox."""
    if wire == "pickle":
        return pickle.dumps((observations, inboxes), protocol=5)
    if wire == "columns":
        return _cols_in(observations, inboxes)
    import msgpack

    return msgpack.packb([[o.to_wire() for o in observations],
                          [[p.to_wire() for p in box] for box in inboxes]])


def unpack_in(wire: str, data: bytes) -> tuple[list[Any], list[Any]]:
    if wire == "pickle":
        return pickle.loads(data)  # type: ignore[no-any-return]
    if wire == "columns":
        return _cols_in_decode(data)
    import msgpack

    from auvhunt.messages import Observation, Packet

    obs, boxes = msgpack.unpackb(data)
    known: dict[bytes, Any] = {}  # one sender's packet in several inboxes, decoded once
    return ([Observation.from_wire(o) for o in obs],
            [[Packet.from_wire(p, known) for p in box] for box in boxes])


def pack_out(wire: str, commands: dict[int, Any], packets: list[Any], compute_s: float) -> bytes:
    """A process of agents' answer: its commands and packets."""
    if wire == "pickle":
        return pickle.dumps((commands, packets, compute_s), protocol=5)
    if wire == "columns":
        return _cols_out(commands, packets, compute_s)
    import msgpack

    return msgpack.packb([[c.to_wire() for c in commands.values()],
                          [p.to_wire() for p in packets], compute_s])


def unpack_out(wire: str, data: bytes, n: int) -> tuple[dict[int, Any], list[Any], float]:
    if wire == "pickle":
        return pickle.loads(data)  # type: ignore[no-any-return]
    if wire == "columns":
        return _cols_out_decode(data, n)
    import msgpack

    from auvhunt.messages import Command, Packet

    cmds, packets, compute_s = msgpack.unpackb(data)
    commands = [Command.from_wire(c, n) for c in cmds]
    return {c.agent: c for c in commands}, [Packet.from_wire(p) for p in packets], compute_s


def world(endpoint: str, parts: int, wire: str) -> None:
    """The world's process: the in-process tick, the exchange over Zenoh."""
    from auvhunt.channel import make_channel
    from auvhunt.engine.record import Record, record_header
    from auvhunt.engine.tick import Exchanged, Lockstep, Ticks
    from auvhunt.scenarios.seeding import ROLE_CHANNEL, ROLE_WORLD, stream
    from auvhunt.world.world import World

    sc = scenario()
    s, pub, sub = session("world", endpoint, 0)
    for _ in range(parts):  # each process of agents says hello once it hears floor/in
        if sub.recv().payload.to_bytes() != b"hello":
            raise SystemExit("world: an answer before every hello")
    w = World(sc, stream(sc.run.seed, ROLE_WORLD))
    channel = make_channel(sc, stream(sc.run.seed, ROLE_CHANNEL))
    rec, stamps, coding_s = Record(record_header(sc)), [], []  # coding, both ways

    def exchange(ticks: Any, st: Any, observations: Any) -> Exchanged:
        inboxes, fates = channel.deliver(st.t_s)
        t0 = time.perf_counter()
        data = pack_in(wire, observations, inboxes)
        coding = time.perf_counter() - t0
        pub.put(data)
        answers = [sub.recv() for _ in range(parts)]
        commands, packets, compute_s = {}, [], 0.0
        t0 = time.perf_counter()
        for a in sorted(answers, key=lambda a: int(str(a.key_expr).rsplit("/", 1)[1])):
            c, p, t = unpack_out(wire, a.payload.to_bytes(), sc.fleet.count)
            commands.update(c)
            packets += p
            compute_s += t
        coding_s.append(coding + time.perf_counter() - t0)
        channel.transmit(st.t_s, packets, st.pos_m, ticks.active)
        sent, dropped = channel.take_sent()
        stamps.append(time.perf_counter())
        return Exchanged(commands, compute_s, [], fates, sent, dropped)

    Ticks(sc, w, Lockstep()).run(exchange, rec.ticks.append)
    pub.put(b"stop")
    ms = 1e3 * (stamps[-1] - stamps[SKIP]) / (len(stamps) - 1 - SKIP)
    coding_ms = 1e3 * sum(coding_s[SKIP + 1:]) / (len(stamps) - 1 - SKIP)
    print(json.dumps({"ms_per_tick": ms, "coding_ms": coding_ms, "ticks": len(rec.ticks),
                      "record": hashlib.sha256(rec.ticks_bytes()).hexdigest()}))
    time.sleep(0.2)  # the stop on its way before the session closes
    s.close()


def agents(endpoint: str, part: int, parts: int, wire: str) -> None:
    """Agents' process ``part`` of ``parts``: its share of the brains."""
    from auvhunt.agents.brain import Brain
    from auvhunt.scenarios.seeding import ROLE_AGENT, stream

    sc = scenario()
    n = sc.fleet.count
    mine = range(part * n // parts, (part + 1) * n // parts)
    brains = {i: Brain(i, sc, stream(sc.run.seed, ROLE_AGENT, i)) for i in mine}
    s, pub, sub = session("agents", endpoint, part)  # the world hears floor/out/PART
    pub.put(b"hello")
    coding_s = []  # coding, both ways, per tick
    for _ in range(TICKS + 2):
        data = sub.recv().payload.to_bytes()
        if data == b"stop":
            break
        t0 = time.perf_counter()
        observations, inboxes = unpack_in(wire, data)
        coding = time.perf_counter() - t0
        commands, packets, compute_s = {}, [], 0.0
        for i, brain in brains.items():
            t0 = time.perf_counter()
            commands[i], out = brain.step(observations[i], inboxes[i])
            compute_s += time.perf_counter() - t0
            packets += out
        t0 = time.perf_counter()
        answer = pack_out(wire, commands, packets, compute_s)
        coding_s.append(coding + time.perf_counter() - t0)
        pub.put(answer)
    # the world's window: the ticks after SKIP + 1 (its stamps start there)
    print(json.dumps({"coding_ms": 1e3 * sum(coding_s[SKIP + 1:])
                      / max(1, len(coding_s) - 1 - SKIP)}))
    s.close()


def split(parts: int, reference: str, wire: str) -> tuple[float, float]:
    """One floor run with ``parts`` processes of agents: its ms per tick,
    and the ms of it that coding (``wire``) takes on the tick's path (the world's,
    and the slowest agents' process's: side by side, only one waits); exits
    if its record is not ``reference`` (the in-process one's digest)."""
    from auvhunt.fleet.endpoints import free_port

    endpoint = f"tcp/127.0.0.1:{free_port()}"
    env = {**os.environ, "ZENOH_RUNTIME": RUNTIME}
    me = [sys.executable, __file__, "--side"]
    procs = [subprocess.Popen([*me, "world", endpoint, "0", str(parts), wire], env=env,
                              stdout=subprocess.PIPE, text=True)]
    try:
        time.sleep(0.3)
        procs += [subprocess.Popen([*me, "agents", endpoint, str(p), str(parts), wire], env=env,
                                   stdout=subprocess.PIPE, text=True) for p in range(parts)]
        out, _ = procs[0].communicate(timeout=600)
        theirs = [json.loads(p.communicate(timeout=30)[0])["coding_ms"] for p in procs[1:]]
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
                p.wait()
    got = json.loads(out)
    if got["record"] != reference:
        raise SystemExit(f"floor with {parts} process(es) of agents and {wire}: its record is "
                         "not the in-process one")
    return float(got["ms_per_tick"]), float(got["coding_ms"]) + max(theirs)


def main() -> int:
    if len(sys.argv) > 1 and sys.argv[1] == "--side":
        role, endpoint, part, parts, wire = sys.argv[2:7]
        if role == "world":
            world(endpoint, int(parts), wire)
        else:
            agents(endpoint, int(part), int(parts), wire)
        return 0
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0], allow_abbrev=False)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--processes", default="1,2", help="processes of agents in the floor")
    ap.add_argument("--wire", default="pickle",
                    help="the floor's encodings, comma-separated: pickle (the objects as "
                    "they are), msgpack (the fleet's own messages: to_wire, from_wire), "
                    "columns (one list per field for all the agents)")
    ap.add_argument("--fleet", choices=("yes", "no"), default="yes",
                    help="also the launched fleet (8 agents in one process, --hub)")
    args = ap.parse_args()
    try:
        counts = [int(x) for x in args.processes.split(",")]
    except ValueError:
        counts = []
    if not counts or min(counts) < 1:
        ap.error(f"--processes {args.processes!r}: give whole numbers of 1 or more, "
                 "comma-separated (e.g. 1,2)")
    wires = args.wire.split(",")
    if not set(wires) <= {"pickle", "msgpack", "columns"}:
        ap.error(f"--wire {args.wire!r}: give pickle, msgpack or columns, comma-separated")
    if args.rounds < 1:
        ap.error(f"--rounds {args.rounds}: give 1 or more")
    setups = [(w, p) for w in wires for p in counts]
    fleet_args = argparse.Namespace(count=8, agents_per_process=8, window=3.0)
    print("| round | in-process ms | "
          + " | ".join(f"floor, {w}, {p} agents' process(es) ms (of it coding)"
                       for w, p in setups) + " | fleet ms | "
          + " | ".join(f"floor {w} {p} / in-process | less coding" for w, p in setups)
          + f" | fleet / in-process | fleet / floor {wires[0]} {counts[0]} |")
    print("|---" * (4 + 3 * len(setups) + 1) + "|")
    from auvhunt.engine.inprocess import run_episode

    reference = hashlib.sha256(run_episode(scenario()).record.ticks_bytes()).hexdigest()
    for r in range(args.rounds):
        floors = [split(p, reference, w) for w, p in setups]
        fleet_ms = local_ms = 0.0
        if args.fleet == "yes":
            with contextlib.redirect_stdout(io.StringIO()):
                fleet_ms, local_ms = measure(fleet_args, hub=True)
        else:
            from auvhunt.scenarios import load
            from fleet import in_process_tps  # benchmarks/fleet.py

            local_ms = 1000.0 / in_process_tps(load(SCENARIO, ["run.steps=300",
                                                               "run.settle_steps=300"]))
        fleet = ((f"{fleet_ms:.3f}", f"{fleet_ms / local_ms:.2f}",
                  f"{fleet_ms / floors[0][0]:.2f}")
                 if args.fleet == "yes" else ("-", "-", "-"))  # not measured
        print(f"| {r + 1} | {local_ms:.3f} | "
              + " | ".join(f"{f:.3f} ({c:.3f})" for f, c in floors) + f" | {fleet[0]} | "
              + " | ".join(f"{f / local_ms:.2f} | {(f - c) / local_ms:.2f}" for f, c in floors)
              + f" | {fleet[1]} | {fleet[2]} |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
