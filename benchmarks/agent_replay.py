"""Benchmark: a process of agents' tick work without Zenoh, part by part.

Launches paper_static with ``--hub --agents-per-process K`` and the bus
recorded (``--record-bus``), then feeds the ``in`` messages of the first
process of agents, in order, through the code its node runs on each
(fleet/agent_node.py): the bus's split of the message into the agents'
parts, each agent's machine (decode, brain, encode), and the gathering of
the answers into one signed ``out``. No session, no thread, no wait: what is
left of a distributed tick once the hops are taken away. Prints, per tick,
the best of ``--rounds`` replays: all of it, the brains alone
(``Brain.step``), the rest, and the in-process episode's whole tick of the
same scenario for scale.
Usage: python benchmarks/agent_replay.py [--count N] [--agents-per-process K] [--steps S]
       [--rounds R]
"""

from __future__ import annotations

import argparse
import secrets
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from mcap.reader import make_reader

from auvhunt.agents.brain import Brain
from auvhunt.fleet.agent_node import AgentMachine
from auvhunt.fleet.batching import gathered, split
from auvhunt.fleet.counters import Counters
from auvhunt.fleet.keys import ctl_mac
from auvhunt.fleet.launcher import launch
from auvhunt.fleet.names import key_index
from auvhunt.fleet.watch import Sample
from auvhunt.scenarios import Scenario, load
from auvhunt.scenarios.seeding import ROLE_AGENT, stream
from fleet import in_process_tps  # benchmarks/fleet.py

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "scenarios" / "paper_static.toml"


def hub_bus(sc: Scenario, per_process: int, d: Path) -> Path:
    """The bus recording of one hub launch (this one, benchmarks/hub_replay.py)."""
    res = launch(sc, d / "run", start_timeout_s=60.0, agents_per_process=per_process,
                 hub=True, record_bus=d / "bus.mcap")
    if res.world_rc != 0:
        raise SystemExit(f"the launch failed: {res.errors}")
    return d / "bus.mcap"


def recorded_ins(sc: Scenario, per_process: int, d: Path) -> list[Sample]:
    """The ``in`` messages of agents 0 .. K-1 of one launch, in order."""
    bus = hub_bus(sc, per_process, d)
    key = f"in/0-{min(per_process, sc.fleet.count) - 1}"
    with open(bus, "rb") as fh:
        ins = [("in", f"auvhunt/replay/{key}", m.data, False)
               for _, ch, m in make_reader(fh).iter_messages() if ch.topic.endswith(key)]
    if not ins:
        raise SystemExit(f"no message on {key} in the bus: give --agents-per-process 2 or more")
    return ins


def replay(sc: Scenario, ins: list[Sample], agents: list[int]) -> tuple[float, float]:
    """Seconds for all the ticks, and of those in the brains."""
    counts, packets = Counters(), {}
    keys = {i: secrets.token_bytes(16) for i in agents}
    machines = {i: AgentMachine(i, Brain(i, sc, stream(sc.run.seed, ROLE_AGENT, i)), counts,
                                n=sc.fleet.count, packets=packets) for i in agents}
    in_brains = [0.0]
    for m in machines.values():
        def timed(obs: Any, inbox: Any, step: Any = m.brain.step) -> Any:
            t = time.perf_counter()
            out = step(obs, inbox)
            in_brains[0] += time.perf_counter() - t
            return out
        m.brain.step = timed  # type: ignore[method-assign]

    def sign(key: str, payload: bytes) -> bytes | None:
        i = key_index(key)
        return ctl_mac(keys[i], payload) if key.startswith("cmd/") and i is not None else None

    group = [(agents[0], agents[-1])]
    t0 = time.perf_counter()
    for item in ins:
        held: list[Any] = []
        for tag, key, payload, _ in split(item, counts, lambda *_: True):
            to = key_index(key)
            if to in machines:
                held += machines[to].on_message(tag, payload).puts
        gathered(held, group, sign, "out")
    return time.perf_counter() - t0, in_brains[0]


def replay_args(doc: str) -> argparse.Namespace:
    """The options of a replay (this one, benchmarks/hub_replay.py)."""
    ap = argparse.ArgumentParser(description=doc.splitlines()[0])
    ap.add_argument("--count", type=int, default=8)
    ap.add_argument("--agents-per-process", type=int, default=8)
    ap.add_argument("--steps", type=int, default=400)
    ap.add_argument("--rounds", type=int, default=5)
    return ap.parse_args()


def main() -> int:
    args = replay_args(__doc__)
    k = args.agents_per_process
    sc = load(SCENARIO, [f"fleet.count={args.count}", f"run.steps={args.steps}",
                         f"run.settle_steps={args.steps}"])
    with tempfile.TemporaryDirectory() as d:
        ins = recorded_ins(sc, k, Path(d))
    agents = list(range(min(k, args.count)))
    best = min((replay(sc, ins, agents) for _ in range(args.rounds)), key=lambda r: r[0])
    local_ms = 1000.0 / in_process_tps(sc)
    n = len(ins)
    print(f"{args.count} AUVs; the process of agents {agents[0]}-{agents[-1]}, {n} ticks "
          f"replayed, best of {args.rounds}\n")
    print("| per tick | ms |\n|---|---|")
    print(f"| split, decode, brains, encode, gather and sign | {1000 * best[0] / n:.3f} |")
    print(f"| of which the brains (Brain.step) | {1000 * best[1] / n:.3f} |")
    print(f"| the rest | {1000 * (best[0] - best[1]) / n:.3f} |")
    print(f"| in-process, the whole tick of all {args.count} AUVs | {local_ms:.3f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
