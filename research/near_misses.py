"""How the fleet missed the target in the runs it did not capture.

For each failed run of a family of generated worlds (scenarios/worlds_*.toml)
with the shipped communication-aware HAP-IAPF (Kalman tracks), the closest
any AUV came to the target and when, whether that was within the hunters'
own sensing range L, whether the target sensed the fleet (within r_T), and
how far the fleet's centre ended from the target. A failure in which the
nearest AUV passed between L and r_T is a near miss: the target saw the
fleet and turned away before any AUV saw it. Prints a markdown table and a
summary line.

Usage: python research/near_misses.py [--family open] [--seeds 0-99] [--set KEY=VALUE ...]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from auvhunt.engine import run_episode
from auvhunt.scenarios.schema import ScenarioError, load
from auvhunt.studies.study import StudyError, parse_seeds

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = ["fleet.estimator=kalman", "controller.hap-iapf.comms_aware=true"]


def miss(path: Path, seed: int, overrides: list[str]) -> dict[str, float | int | bool] | None:
    """The closest approach of a failed run of ``seed``; None if it captured."""
    sc = load(path, [*SHIPPED, *overrides, f"run.seed={seed}"])
    run = run_episode(sc)
    if run.completion_step is not None:
        return None
    ticks = run.record.ticks
    pos = np.array([t.pos for t in ticks], dtype=float).reshape(len(ticks), -1, 2)
    tgt = np.array([t.target for t in ticks], dtype=float).reshape(len(ticks), 2)
    nearest = np.linalg.norm(pos - tgt[:, None, :], axis=2).min(axis=1)
    k = int(nearest.argmin())
    return {"seed": seed, "closest_m": float(nearest[k]), "tick": k,
            "within_L": bool(nearest[k] <= sc.fleet.sensing_range_m),
            "target_saw_fleet": bool((nearest <= sc.target.sensing_range_m).any()),
            "centre_to_target_end_m": float(np.linalg.norm(pos[-1].mean(axis=0) - tgt[-1]))}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0], allow_abbrev=False)
    ap.add_argument("--family", default="open", choices=("open", "cluttered", "moving"))
    ap.add_argument("--seeds", default="0-99")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    args = ap.parse_args(argv)
    path = ROOT / "scenarios" / f"worlds_{args.family}.toml"
    try:
        seeds = parse_seeds(args.seeds)
        misses = [m for s in seeds if (m := miss(path, s, args.set)) is not None]
    except (ScenarioError, StudyError) as exc:
        print(f"near_misses: {exc}", file=sys.stderr)
        return 2
    print("| seed | closest AUV m | at tick | within L | target saw the fleet "
          "| fleet centre to target at the end m |\n|---|---|---|---|---|---|")
    for m in misses:
        print(f"| {m['seed']} | {m['closest_m']:.1f} | {m['tick']} | {m['within_L']} "
              f"| {m['target_saw_fleet']} | {m['centre_to_target_end_m']:.1f} |")
    near = [m for m in misses if not m["within_L"] and m["target_saw_fleet"]]
    print(f"\nworlds_{args.family}, seeds {args.seeds}: {len(misses)} failed of {len(seeds)}; "
          f"{len(near)} near misses (the nearest AUV between L and r_T, never within L)"
          + (f", closest {min(m['closest_m'] for m in near):.1f}-"
             f"{max(m['closest_m'] for m in near):.1f} m" if near else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())
