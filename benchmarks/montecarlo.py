"""Benchmark: wall time of the 100-run HAP-IAPF Monte Carlo on the static scenario.

Prints figures only (no pass/fail): the per-episode time in one process, and
the wall time of `auvhunt.monte_carlo` with 1 and 2 worker processes, with their ratio.
With another scenario than paper_static, ``--against-static`` also times the
paper_static Monte Carlo, alternating with it in the same run, and prints the
ratio of their medians.
Usage: python benchmarks/montecarlo.py [--runs N] [--scenario FILE] [--repeat K]
                                       [--against-static]
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import platform
import statistics
import time
from pathlib import Path

import auvhunt as ah
from auvhunt.engine import run_episode
from auvhunt.scenarios import Scenario, load

ROOT = Path(__file__).resolve().parents[1]


def episode_s(sc: Scenario, n: int = 20) -> float:
    """Mean wall time of one in-process episode over seeds 0..n-1 (after a warm-up)."""
    run_episode(sc)
    t0 = time.perf_counter()
    for s in range(n):
        run_episode(dataclasses.replace(sc, run=dataclasses.replace(sc.run, seed=s)))
    return (time.perf_counter() - t0) / n


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=100)
    ap.add_argument("--scenario", default=str(ROOT / "scenarios" / "paper_static.toml"))
    ap.add_argument("--controller", default="hap-iapf")
    ap.add_argument("--repeat", type=int, default=3,
                    help="repeats of the 2-process Monte Carlo (spread of this machine)")
    ap.add_argument("--against-static", action="store_true",
                    help="alternate with the paper_static Monte Carlo and print the ratio")
    args = ap.parse_args()
    sc = load(args.scenario)
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"Python {platform.python_version()}")
    per = episode_s(sc)
    print(f"one episode, in-process: {per * 1e3:.1f} ms")
    static = load(ROOT / "scenarios" / "paper_static.toml")
    if sc.run.name != static.run.name:
        # This machine's speed drifts by up to 1.8x: a ratio taken in one
        # run is the figure to compare across sessions.
        per_static = episode_s(static)
        print(f"one paper_static episode, same run: {per_static * 1e3:.1f} ms; "
              f"ratio {per / per_static:.2f}")
    walls = {}
    for jobs in (1, 2):
        mc = ah.monte_carlo(sc, args.runs, [args.controller], jobs=jobs, progress=False)
        walls[jobs] = mc.summary["wall_time_s"]
        done = sum(m["completed"] for m in mc.results[args.controller])
        print(f"{args.runs}-run {args.controller} Monte Carlo, {jobs} process(es): "
              f"{walls[jobs]:.2f} s wall ({done}/{args.runs} completed)")
    print(f"speed-up 2 vs 1 process: {walls[1] / walls[2]:.2f}x")
    if args.repeat > 1:
        # Other tenants slow this machine down in bursts: the spread of a few
        # repeats says more than one figure. (timeit's convention is the
        # minimum; the median is the cautious one.)
        more = [walls[2]]
        for _ in range(args.repeat - 1):
            more.append(ah.monte_carlo(sc, args.runs, [args.controller], jobs=2,
                                       progress=False).summary["wall_time_s"])
        print(f"2 processes, {len(more)} repeats: " + " ".join(f"{w:.2f}" for w in more)
              + f" s; min {min(more):.2f}, median {statistics.median(more):.2f} s")
    if args.against_static and sc.run.name != static.run.name:
        against(sc, static, args)
    if args.runs == 100:
        print(f"paper (MATLAB, i7-8700, 100 runs): 119.78 s; ours / paper = "
              f"{walls[2] / 119.78:.4f}")


def against(sc: Scenario, static: Scenario, args: argparse.Namespace) -> None:
    """The 2-process Monte Carlo of ``sc`` and of paper_static, alternating
    (the machine's drift hits both alike), and the ratio of the medians."""
    walls: dict[str, list[float]] = {"this": [], "static": []}
    for _ in range(max(args.repeat, 1)):
        for key, s in (("static", static), ("this", sc)):
            mc = ah.monte_carlo(s, args.runs, [args.controller], jobs=2, progress=False)
            walls[key].append(mc.summary["wall_time_s"])
    for key, name in (("this", sc.run.name), ("static", static.run.name)):
        print(f"{name}, {args.runs} runs, 2 processes: "
              + " ".join(f"{w:.2f}" for w in walls[key]) + " s")
    ratio = statistics.median(walls["this"]) / statistics.median(walls["static"])
    print(f"{sc.run.name} / {static.run.name} Monte Carlo (medians): {ratio:.2f}x")


if __name__ == "__main__":
    main()
