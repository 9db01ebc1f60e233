"""Benchmark: the Python work of the fleet's messages per tick, node by node.

Launches paper_static (``fleet.count = N``, K agents per process) with
``--record-bus``, so that every payload of the run is at hand as it
travelled, then times, per tick, what each node decodes and encodes: the
recorder ``rec`` and ``chan``; the channel ``truth``, the agents' ``tx``
batches, its ``inbox`` batches and its own ``chan``; the world the ``cmd`` batches, the ``obs``
batches and ``rec``; an agent process its ``obs`` and ``inbox`` batches
(best of 5 passes over the run's messages, microseconds per tick). It is the
part of a distributed tick that is Python and not Zenoh, for comparing two
versions of the decoders back to back. A tick's inboxes are packed and
decoded as the nodes do (each packet once for all its receivers, and in a
process of agents each packet's bytes decoded once: ``--packed-once no``
packs and decodes every copy, as before 74d3f64).
With ``--hub`` the launch hosts the channel and the recorder in the
world's process, and what is timed is a process of agents' ``in`` and
``out`` (messages/columns.py) against the same messages one agent at a
time (each observation, inbox, outbox and command's ``to_wire`` and
``from_wire``, as on the agents' own keys), the two alternating.
Usage: python benchmarks/decode.py [--count N] [--agents-per-process K] [--steps S] [--hub]
"""

from __future__ import annotations

import argparse
import collections
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from auvhunt.messages import (
    ChannelReport,
    Command,
    Inbox,
    Observation,
    Outbox,
    Sizes,
    TickEntry,
    Truth,
    inbox_wire,
)
from auvhunt.messages.batch import batch_parts, batch_wire
from auvhunt.scenarios import load

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "scenarios" / "paper_static.toml"


def bus_messages(count: int, per_process: int, steps: int,
                 hub: bool = False) -> dict[str, list[bytes]]:
    """Every payload of one launch, by kind ('rec', 'obs', ...)."""
    from mcap.reader import make_reader

    with tempfile.TemporaryDirectory() as d:
        bus = Path(d) / "bus.mcap"
        cmd = [sys.executable, "-m", "auvhunt", "launch", str(SCENARIO), "--out",
               str(Path(d) / "run"), "--record-bus", str(bus), "--agents-per-process",
               str(per_process), *(["--hub"] if hub else [])]
        for s in (f"fleet.count={count}", f"run.steps={steps}", f"run.settle_steps={steps}"):
            cmd += ["--set", s]
        done = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
        if done.returncode != 0:
            raise SystemExit(f"the launch failed: {done.stderr[-500:]}")
        out: dict[str, list[bytes]] = collections.defaultdict(list)
        with open(bus, "rb") as fh:
            for _schema, channel, message in make_reader(fh).iter_messages():
                kind = channel.topic.removeprefix("/bus/").split("/")[0]
                out[kind].append(message.data)
    return out


def per_tick_us(fn: Callable[[Any], object], items: list[Any], ticks: int) -> float:
    """Microseconds per tick of ``fn`` over every item, best of 5 passes."""
    best = float("inf")
    for _ in range(5):
        t0 = time.perf_counter()
        for x in items:
            fn(x)
        best = min(best, time.perf_counter() - t0)
    return 1e6 * best / ticks


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--count", type=int, default=8)
    ap.add_argument("--agents-per-process", type=int, default=8)
    ap.add_argument("--steps", type=int, default=100)
    ap.add_argument("--packed-once", choices=("yes", "no"), default="yes",
                    help="a tick's packets packed and decoded once for all their inboxes")
    ap.add_argument("--hub", action="store_true",
                    help="a process of agents' in and out, columns against one agent at a time")
    args = ap.parse_args()
    n, k = args.count, args.agents_per_process
    if args.hub:
        return columns(n, k, args.steps)
    sizes = Sizes(n, len(load(SCENARIO).obstacles))
    msgs = bus_messages(n, k, args.steps)
    ticks = len(msgs["truth"])

    def parts(data: bytes) -> list[Any]:
        return batch_parts(data, 0, n - 1)

    grouped = k > 1
    obs = msgs["obs"]
    obs_objs = [[Observation.from_wire(p[1]) for p in parts(d)] for d in obs] if grouped \
        else [[Observation.from_wire(d)] for d in obs]
    chans = [ChannelReport.from_wire(d, sizes) for d in msgs["chan"]]
    recs = [TickEntry.from_wire(d, sizes) for d in msgs["rec"]]

    def inner(data: bytes) -> list[bytes]:
        return [p[1] for p in parts(data)] if grouped else [data]

    # each tick's inboxes as the channel holds them: one packet object for
    # all its receivers (a sender's packet, by its bytes)
    by_bytes: dict[bytes, Any] = {}
    delivered = []
    for d in msgs["inbox"]:
        boxes = [Inbox.from_wire(x) for x in inner(d)]
        delivered.append([(b.agent, b.tick, [by_bytes.setdefault(q.to_wire(), q)
                                             for q in b.packets]) for b in boxes])
    once = args.packed_once == "yes"

    def inboxes_wire(boxes: list[tuple[int, int, list[Any]]]) -> object:
        packed: dict[int, bytes] | None = {} if once else None
        wires = [(a, inbox_wire(a, t, ps, packed), None) for a, t, ps in boxes]
        return batch_wire(wires) if grouped else wires

    def inboxes_of(data: bytes) -> object:
        known: dict[bytes, Any] | None = {} if once else None
        return [Inbox.from_wire(x, known) for x in inner(data)]

    rows = {
        "recorder": [("rec decode", lambda d: TickEntry.from_wire(d, sizes), msgs["rec"]),
                     ("chan decode", lambda d: ChannelReport.from_wire(d, sizes),
                      msgs["chan"])],
        "channel": [("truth decode", lambda d: Truth.from_wire(d, sizes), msgs["truth"]),
                    ("tx decode", lambda d: [Outbox.from_wire(x) for x in inner(d)],
                     msgs["tx"]),
                    ("inbox encode", inboxes_wire, delivered),
                    ("chan encode", lambda r: r.to_wire(), chans)],
        "world": [("cmd decode", lambda d: [Command.from_wire(x, n) for x in inner(d)],
                   msgs["cmd"]),
                  ("obs encode", lambda os: batch_wire([(i, o.to_wire(), None)
                                                        for i, o in enumerate(os)]), obs_objs),
                  ("rec encode", lambda r: r.to_wire(), recs)],
        "agents": [("obs decode", lambda d: [Observation.from_wire(x) for x in inner(d)], obs),
                   ("inbox decode", inboxes_of, msgs["inbox"])],
    }
    print(f"{n} AUVs, {k} agents per process, {ticks} ticks\n")
    print("| node | message work | us per tick |\n|---|---|---|")
    for node, work in rows.items():
        total = 0.0
        for name, fn, items in work:
            us = per_tick_us(fn, items, ticks)
            total += us
            print(f"| {node} | {name} | {us:.1f} |")
        print(f"| {node} | all | {total:.1f} |")
    return 0


def columns(n: int, k: int, steps: int) -> int:
    """A hub launch's ``in`` and ``out`` messages, decoded and encoded as
    columns and one agent at a time."""
    from auvhunt.messages.columns import in_from_wire, in_wire, out_from_wire, out_wire

    msgs = bus_messages(n, k, steps, hub=True)
    ticks = len(msgs["truth"])
    if not msgs["in"]:
        raise SystemExit("no 'in' message on the bus: give --agents-per-process 2 or more")
    ins = [[m for _, m in in_from_wire(d, 0, n - 1)] for d in msgs["in"]]
    outs = [[m for _, m, _ in out_from_wire(d, 0, n - 1, n)[1]] for d in msgs["out"]]
    obs_and_boxes = [([m for m in x if isinstance(m, Observation)],
                      [m for m in x if isinstance(m, Inbox)]) for x in ins]
    boxes_and_cmds = [([m for m in x if isinstance(m, Outbox)],
                       [m for m in x if isinstance(m, Command)]) for x in outs]
    apart_in = [[(type(m), m.to_wire()) for m in x] for x in ins]
    apart_out = [[(type(m), m.to_wire()) for m in x] for x in outs]

    def each_in(wires: list[tuple[type, bytes]]) -> object:
        known: dict[bytes, Any] = {}  # a process decodes each packet's bytes once
        return [Observation.from_wire(w) if cls is Observation else Inbox.from_wire(w, known)
                for cls, w in wires]

    def each_out(wires: list[tuple[type, bytes]]) -> object:
        return [Command.from_wire(w, n) if cls is Command else Outbox.from_wire(w)
                for cls, w in wires]

    rows = [
        ("in", "encode (the world)", lambda x: in_wire(*x), obs_and_boxes,
         lambda x: [m.to_wire() for m in x], ins),
        ("in", "decode and check (the agents)", lambda d: in_from_wire(d, 0, n - 1),
         msgs["in"], each_in, apart_in),
        ("out", "encode (the agents)", lambda x: out_wire(*x, lambda *_: None),
         boxes_and_cmds, lambda x: [m.to_wire() for m in x], outs),
        ("out", "decode and check (the world)", lambda d: out_from_wire(d, 0, n - 1, n),
         msgs["out"], each_out, apart_out),
    ]
    print(f"{n} AUVs, {k} agents per process, hub, {ticks} ticks\n")
    print("| message | work | columns us per tick | one agent at a time us per tick |")
    print("|---|---|---|---|")
    for kind, work, fn, items, alone, alone_items in rows:
        # the two alternating, best of each: the machine swings within seconds
        a, b = zip(*[(per_tick_us(fn, items, ticks), per_tick_us(alone, alone_items, ticks))
                     for _ in range(5)], strict=True)
        print(f"| `{kind}` | {work} | {min(a):.1f} | {min(b):.1f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
