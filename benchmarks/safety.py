"""Benchmark: what the safety watch (collision and safety-breach events)
and the safety layer (``fleet.safety_barrier``: sonar contacts and the
barrier filter) cost an in-process episode.

The watch: episodes of scenarios/paper_static.toml and acoustic_static.toml,
each run with the watch as shipped and with its check replaced by one that
finds nothing. The layer: comms-aware episodes with the layer on and off on
the paper's static world at 60 % loss (Kalman), acoustic_static and the
cluttered family; the layer changes the run, so the figure is time per
tick. Both alternate in rounds so that the machine's swings hit both sides;
prints the median of each and the ratio per round. Prints figures only.
Usage: python benchmarks/safety.py [--episodes 20] [--rounds 5] [--part watch,layer]
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

from auvhunt.engine.inprocess import run_episode
from auvhunt.scenarios.schema import load
from auvhunt.world.safety import SafetyWatch

ROOT = Path(__file__).resolve().parents[1]


def timed(scenario: Path, episodes: int) -> float:
    t0 = time.perf_counter()
    for seed in range(episodes):
        run_episode(load(scenario, {"run.seed": seed}))
    return (time.perf_counter() - t0) / episodes


def per_tick(scenario: Path, overrides: list[str], episodes: int) -> float:
    """Seconds per tick over ``episodes`` seeds."""
    ticks, t0 = 0, time.perf_counter()
    for seed in range(episodes):
        ticks += len(run_episode(load(scenario, [*overrides, f"run.seed={seed}"])).record.ticks)
    return (time.perf_counter() - t0) / ticks


LAYER_CASES = [("paper_static, 60 % loss, kalman", "paper_static",
                ["channel.loss_probability=0.6", "fleet.estimator=kalman"]),
               ("acoustic_static", "acoustic_static", []),
               ("worlds_cluttered, 60 % loss, kalman", "worlds_cluttered",
                ["channel.loss_probability=0.6", "fleet.estimator=kalman"])]


def layer(episodes: int, rounds: int) -> None:
    print("| case (comms_aware) | layer on (us per tick) | off (us per tick) "
          "| ratio, median of rounds |")
    print("|---|---|---|---|")
    ca = "controller.hap-iapf.comms_aware=true"
    for label, name, over in LAYER_CASES:
        path = ROOT / "scenarios" / f"{name}.toml"
        per_tick(path, [*over, ca], 1)  # warm-up: imports (filterpy, scipy) and caches
        on, off, ratios = [], [], []
        for _ in range(rounds):
            a = per_tick(path, [*over, ca], episodes)
            b = per_tick(path, [*over, ca, "fleet.safety_barrier=false"], episodes)
            on.append(a)
            off.append(b)
            ratios.append(a / b)
        print(f"| {label} | {1e6 * statistics.median(on):.0f} | "
              f"{1e6 * statistics.median(off):.0f} | {statistics.median(ratios):.3f} |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=20)
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--part", default="watch,layer")
    args = ap.parse_args()
    parts = args.part.split(",")
    if "layer" in parts:
        layer(args.episodes, args.rounds)
    if "watch" not in parts:
        return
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
