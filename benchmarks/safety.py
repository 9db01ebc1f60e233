"""Benchmark: what the safety watch (collision and safety-breach events)
costs an in-process episode.

Episodes of scenarios/paper_static.toml and acoustic_static.toml, each run
with the watch as shipped and with its check replaced by one that finds
nothing, alternating in rounds so that the machine's swings hit both; prints
the median time per episode of each and the ratio per round. Prints figures
only.
Usage: python benchmarks/safety.py [--episodes 20] [--rounds 5]
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

from auvhunt.engine.inprocess import run_episode
from auvhunt.scenarios.schema import load
from auvhunt.world.world import SafetyWatch

ROOT = Path(__file__).resolve().parents[1]


def timed(scenario: Path, episodes: int) -> float:
    t0 = time.perf_counter()
    for seed in range(episodes):
        run_episode(load(scenario, {"run.seed": seed}))
    return (time.perf_counter() - t0) / episodes


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=20)
    ap.add_argument("--rounds", type=int, default=5)
    args = ap.parse_args()
    shipped = SafetyWatch.check
    print("| scenario | with the watch (ms) | without (ms) | ratio, median of rounds |")
    print("|---|---|---|---|")
    for name in ("paper_static", "acoustic_static"):
        path = ROOT / "scenarios" / f"{name}.toml"
        on, off, ratios = [], [], []
        for _ in range(args.rounds):
            SafetyWatch.check = shipped  # type: ignore[method-assign]
            a = timed(path, args.episodes)
            SafetyWatch.check = lambda self, tick, pos, obs: []  # type: ignore[method-assign]
            b = timed(path, args.episodes)
            on.append(a)
            off.append(b)
            ratios.append(a / b)
        SafetyWatch.check = shipped  # type: ignore[method-assign]
        print(f"| {name} | {1000 * statistics.median(on):.1f} | "
              f"{1000 * statistics.median(off):.1f} | {statistics.median(ratios):.3f} |")


if __name__ == "__main__":
    main()
