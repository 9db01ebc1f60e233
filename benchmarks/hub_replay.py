"""Benchmark: the world's intake of the agents' answers under ``--hub``,
without Zenoh.

Launches paper_static with ``--hub --agents-per-process K`` and the bus
recorded (``--record-bus``), then replays, in the bus's order, what the
world's process does with the ``truth`` it makes and the ``out`` messages it
gets (fleet/hub.py): the split of each ``out`` into its agents' parts, the
decoding of their packets (``Outbox``) and commands (``Command``), and the
channel's machine fed the truth and the packets as the hub feeds it (its
ticks closed, the model's ``deliver``, the next inboxes encoded). No
session, no thread, no wait. Prints, per tick, the best of ``--rounds``
replays, and the in-process episode's whole tick of the same scenario for
scale: the world's side of what benchmarks/agent_replay.py measures for a
process of agents.
Usage: python benchmarks/hub_replay.py [--count N] [--agents-per-process K] [--steps S]
       [--rounds R]
"""

from __future__ import annotations

import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

from agent_replay import hub_bus, replay_args  # benchmarks/agent_replay.py
from mcap.reader import make_reader

from auvhunt.channel import make_channel
from auvhunt.fleet.batching import split
from auvhunt.fleet.channel_node import ChannelMachine
from auvhunt.fleet.counters import Counters
from auvhunt.fleet.watch import Sample
from auvhunt.messages import Sizes, Truth
from auvhunt.scenarios import Scenario, load
from auvhunt.scenarios.generate import realise
from auvhunt.scenarios.seeding import ROLE_CHANNEL, stream
from fleet import in_process_tps  # benchmarks/fleet.py

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "scenarios" / "paper_static.toml"
Bus = list[tuple[str, Sample]]  # ("truth" | "out", the sample), in the bus's order


def recorded(sc: Scenario, per_process: int, d: Path) -> Bus:
    """The world's ``truth`` and every process's ``out`` of one launch, in order."""
    bus: Bus = []
    with open(hub_bus(sc, per_process, d), "rb") as fh:
        for _, ch, m in make_reader(fh).iter_messages(log_time_order=True):
            kind = ch.topic.split("/")[-2] if "/out/" in ch.topic else ch.topic.split("/")[-1]
            if kind in ("truth", "out"):
                bus.append((kind, (kind, ch.topic, m.data, False)))
    if not any(kind == "out" for kind, _ in bus):
        raise SystemExit("no 'out' message in the bus: give --agents-per-process 2 or more")
    return bus


def decode(sc: Scenario, bus: Bus) -> None:
    """Each ``out`` split: its packets and commands decoded and checked
    (messages/columns.py)."""
    counts, n = Counters(), sc.fleet.count
    for kind, item in bus:
        if kind == "out" and not split(item, counts, lambda *_: True, n):
            raise SystemExit("an 'out' message of the bus did not decode")


def channel(sc: Scenario, bus: Bus) -> Callable[[], None]:
    """The channel's machine fed each truth (as the object the world made:
    decoded before) and each ``out``'s packets."""
    sizes = Sizes(sc.fleet.count)
    feed = [Truth.from_wire(item[2], sizes) if kind == "truth" else item
            for kind, item in bus]

    def run() -> None:
        machine = ChannelMachine(sc, make_channel(sc, stream(sc.run.seed, ROLE_CHANNEL)),
                                 Counters())
        counts = Counters()
        for x in feed:
            if isinstance(x, Truth):
                machine.on_truth(x)
                continue
            for part in split(x, counts, lambda *_: True):
                if part[0] == "tx":
                    machine.on_message(*part)
    return run


def best_s(run: Callable[[], None], rounds: int) -> float:
    times = []
    for _ in range(rounds):
        t0 = time.perf_counter()
        run()
        times.append(time.perf_counter() - t0)
    return min(times)


def main() -> int:
    args = replay_args(__doc__)
    sc = load(SCENARIO, [f"fleet.count={args.count}", f"run.steps={args.steps}",
                         f"run.settle_steps={args.steps}"])
    with tempfile.TemporaryDirectory() as d:
        bus = recorded(sc, args.agents_per_process, Path(d))
    world = realise(sc)  # as every node draws it
    ticks = sum(kind == "truth" for kind, _ in bus)
    dec = best_s(lambda: decode(world, bus), args.rounds)
    chan = best_s(channel(world, bus), args.rounds)
    local_ms = 1000.0 / in_process_tps(sc)
    outs = sum(kind == "out" for kind, _ in bus)
    print(f"{args.count} AUVs, {args.agents_per_process} agents per process: {ticks} truths "
          f"and {outs} 'out' messages replayed, best of {args.rounds}\n")
    print("| per tick | ms |\n|---|---|")
    print(f"| split the 'out' messages, decode their packets and commands | "
          f"{1000 * dec / ticks:.3f} |")
    print(f"| the channel's machine: the truth, the packets (each 'out' split: its packets "
          f"and commands decoded), each tick closed, the next inboxes | "
          f"{1000 * chan / ticks:.3f} |")
    print(f"| in-process, the whole tick of all {args.count} AUVs | {local_ms:.3f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
