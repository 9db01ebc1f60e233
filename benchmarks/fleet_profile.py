"""Benchmark: where a launched fleet's time goes, node by node.

Launches paper_static with ``fleet.count = N`` (lockstep) twice, for S and
3 S ticks, with every node under cProfile (``AUVHUNT_PROFILE``,
fleet/nodes.py). The difference of the two is what 2 S ticks cost, without
the start-up and the end: per kind of node its CPU seconds per tick (user and
system, all threads: Zenoh's Rust runtime too) and context switches, the
total against the in-process episodes of the same lengths (under cProfile
as well), and the functions of the longer launch that took most time over
all nodes. cProfile slows Python code alike in both runtimes, so the ratio
is the figure; the absolute times are inflated.
Usage: python benchmarks/fleet_profile.py [--count N] [--steps S] [--top K] [--keep DIR]
       [--agents-per-process K] [--hub]
"""

from __future__ import annotations

import argparse
import cProfile
import json
import os
import pstats
import tempfile
import time
from collections import defaultdict
from pathlib import Path

from auvhunt.engine import run_episode
from auvhunt.fleet.keys import PROFILE_ENV
from auvhunt.fleet.launcher import launch
from auvhunt.scenarios import Scenario, load

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "scenarios" / "paper_static.toml"


def in_process_cpu_s(sc: Scenario) -> float:
    """CPU seconds of one in-process episode under cProfile (after a warm-up)."""
    run_episode(sc)
    prof = cProfile.Profile()
    t0 = time.process_time()
    prof.enable()
    run_episode(sc)
    prof.disable()
    return time.process_time() - t0


def profiled_launch(sc: Scenario, folder: Path, per_process: int = 1, hub: bool = False
                    ) -> dict[str, list[dict[str, float]]]:
    """Launch ``sc`` with every node profiled into ``folder``; the nodes'
    figures (fleet/nodes.py: _profiled) by kind."""
    os.environ[PROFILE_ENV] = str(folder / "profiles")
    try:
        res = launch(sc, folder / "out", start_timeout_s=60.0, agents_per_process=per_process,
                     hub=hub)
    finally:
        del os.environ[PROFILE_ENV]
    if res.world_rc != 0:
        raise SystemExit(f"the launch failed: {res.errors}")
    kinds: dict[str, list[dict[str, float]]] = defaultdict(list)
    for f in sorted((folder / "profiles").glob("*.json")):
        row = json.loads(f.read_text())
        kinds[row["node"].split(" ")[0]].append(row)
    return kinds


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--count", type=int, default=8)
    ap.add_argument("--steps", type=int, default=100)
    ap.add_argument("--top", type=int, default=15)
    ap.add_argument("--keep", help="keep the profiles in this folder")
    ap.add_argument("--agents-per-process", type=int, default=1,
                    help="launch --agents-per-process K")
    ap.add_argument("--hub", action="store_true",
                    help="launch --hub: the channel and the recorder in the world's process")
    args = ap.parse_args()
    lengths = (args.steps, 3 * args.steps)
    scs = [load(SCENARIO, [f"fleet.count={args.count}", f"run.steps={n}",
                           f"run.settle_steps={n}"]) for n in lengths]
    local = in_process_cpu_s(scs[1]) - in_process_cpu_s(scs[0])
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(args.keep or tmp)
        short, long = (profiled_launch(sc, root / f"steps{n}", args.agents_per_process,
                                              args.hub)
                       for sc, n in zip(scs, lengths, strict=True))
        report(short, long, local, lengths[1] - lengths[0])
        stats = pstats.Stats(*map(str, sorted((root / f"steps{lengths[1]}" / "profiles")
                                              .glob("*.prof"))))
        print(f"\nthe {args.top} functions with most own time over all nodes, "
              f"{lengths[1]} ticks (cProfile):")
        stats.sort_stats("tottime").print_stats(args.top)


def report(short: dict[str, list[dict[str, float]]], long: dict[str, list[dict[str, float]]],
           local_cpu_s: float, ticks: int) -> None:
    def cpu(rows: list[dict[str, float]]) -> float:
        return sum(r["user_s"] + r["system_s"] for r in rows)

    def switches(rows: list[dict[str, float]]) -> tuple[float, float]:
        return (sum(r["voluntary_switches"] for r in rows),
                sum(r["involuntary_switches"] for r in rows))

    print(f"What {ticks} more ticks cost (the longer launch minus the shorter):\n")
    print("| node | processes | CPU ms per tick | per process | context switches per tick "
          "(voluntary / involuntary) |")
    print("|---|---|---|---|---|")
    total = 0.0
    for kind, rows in long.items():
        if len(short.get(kind, [])) != len(rows):  # a node left no profile (killed)
            print(f"| {kind} | {len(rows)} | left out: {len(short.get(kind, []))} profiles "
                  f"in the shorter launch |")
            continue
        more = cpu(rows) - cpu(short[kind])
        total += more
        (v1, i1), (v0, i0) = switches(rows), switches(short[kind])
        print(f"| {kind} | {len(rows)} | {1e3 * more / ticks:.2f} | "
              f"{1e3 * more / ticks / len(rows):.2f} | {(v1 - v0) / ticks:.1f} / "
              f"{(i1 - i0) / ticks:.1f} |")
    print(f"\nall nodes: {1e3 * total / ticks:.2f} CPU ms per tick; in-process: "
          f"{1e3 * local_cpu_s / ticks:.2f}; ratio {total / local_cpu_s:.1f}")


if __name__ == "__main__":
    main()
