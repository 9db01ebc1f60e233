"""Ablations and range study behind docs/paper-notes.md.

Each row: one change to a paper scenario (``--set`` overrides), HAP-IAPF on
the same seeds; prints a markdown table of success rate, safe success (no
collision, no breach of the safety distance), collisions per run (hull on
hull, and hull on an obstacle), median completion step, minimum obstacle
distance, ring regularity and heading deflections. The seeds default to
2000-2099: the shipped gains were chosen on seeds 0-299 (docs/paper-notes.md,
open point 12), and a reading compared on those seeds would flatter the
shipped one.
Usage: python research/ablations.py [--seeds 2000-2099]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from held_out import add_seeds, seeds_of  # research/held_out.py

import auvhunt as ah
from auvhunt.scenarios.schema import load
from auvhunt.studies.montecarlo import summarise

ROOT = Path(__file__).resolve().parents[1]
S, D = ROOT / "scenarios" / "paper_static.toml", ROOT / "scenarios" / "paper_dynamic.toml"

ROWS: list[tuple[str, Path, list[str]]] = [
    ("static, as shipped", S, []),
    ("dynamic, as shipped", D, []),
    ("eq. 16 literal k_a = 2 mu", S, ["controller.hap-iapf.weights=literal"]),
    ("neighbour term balanced at the ring chord", S,
     ["controller.hap-iapf.neighbour_balance=chord"]),
    ("neighbour term not saturated", S, ["controller.hap-iapf.neighbour_force_max=1e9"]),
    ("neighbour term not saturated (dynamic)", D,
     ["controller.hap-iapf.neighbour_force_max=1e9"]),
    ("no target-velocity feed-forward", S, ["controller.hap-iapf.target_feedforward=false"]),
    ("target gain 1 (P gain 2/dt, edge of stability)", S,
     ["controller.hap-iapf.target_gain=1.0"]),
    ("force read as the acceleration (literal map)", S, ["fleet.command_map=acceleration"]),
    ("literal map, no braking governor", S,
     ["fleet.command_map=acceleration", "fleet.safety_governor=false"]),
    ("literal map (dynamic)", D, ["fleet.command_map=acceleration"]),
    ("no braking governor", S, ["fleet.safety_governor=false"]),
    ("no braking governor, obstacle gain 1000", S,
     ["fleet.safety_governor=false", "controller.hap-iapf.obstacle_gain=1000"]),
    ("no braking governor (dynamic)", D, ["fleet.safety_governor=false"]),
    ("estimator 'last' (no dead reckoning)", S, ["fleet.estimator=last"]),
    ("target escapes at constant V_T2", S, ["target.escape_model=constant"]),
    ("cruise heading spread 20 deg", S, ["target.cruise_heading_spread_deg=20"]),
    ("a_max 3 m/s^2", S, ["fleet.max_accel_mps2=3.0"]),
    ("n = 4, R_T = 5.5", S, ["fleet.count=4", "task.hunt_radius_m=5.5"]),
    ("n = 4, R_T = 10", S, ["fleet.count=4"]),
    ("n = 6, R_T = 7.5", S, ["fleet.count=6", "task.hunt_radius_m=7.5"]),
    ("n = 12, R_T = 10", S, ["fleet.count=12"]),
    ("n = 16, R_T = 10", S, ["fleet.count=16"]),
    ("target starts at [40, 130]", S, ["target.start_m=[40.0, 130.0]"]),
    ("target starts at [130, 70]", S, ["target.start_m=[130.0, 70.0]"]),
    ("target starts at [150, 150]", S, ["target.start_m=[150.0, 150.0]"]),
    ("four obstacles on the path", S, [
        "obstacles=[{center_m=[40.0,45.0]},{center_m=[55.0,58.0]},{center_m=[70.0,80.0]},"
        "{center_m=[85.0,92.0]}]"]),
    ("wall of five obstacles", S, [
        "obstacles=[{center_m=[50.0,75.0]},{center_m=[58.0,67.0]},{center_m=[66.0,59.0]},"
        "{center_m=[74.0,51.0]},{center_m=[82.0,43.0]}]"]),
    ("no obstacles", S, ["obstacles=[]"]),
    ("dynamic, n = 12", D, ["fleet.count=12"]),
]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0], allow_abbrev=False)
    add_seeds(ap)
    args = ap.parse_args()
    seeds = seeds_of(ap, args)
    print(f"HAP-IAPF, {len(seeds)} seeds per row (seeds {args.seeds}).\n")
    print("| change | success | safe success | hull-on-hull contacts per run "
          "| obstacle contacts per run | median step | min obstacle distance m "
          "| worst gap deg | worst radius std m | deflections |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for label, path, overrides in ROWS:
        sc = load(path, overrides)
        res = ah.monte_carlo(sc, controllers=["hap-iapf"], seeds=seeds,
                             progress=False).results["hap-iapf"]
        s = summarise(res, sc.run.steps)
        done = [m for m in res if m["completed"]]
        obs = [m["min_obstacle_distance_m"] for m in res
               if m["min_obstacle_distance_m"] is not None]
        med = f"{np.median([m['completion_step'] for m in done]):.0f}" if done else "-"
        gap = f"{max(m['formation']['max_gap_deg'] for m in done):.0f}" if done else "-"
        rstd = f"{max(m['formation']['radius_std_m'] for m in done):.2f}" if done else "-"
        mo = f"{min(obs):.2f}" if obs else "-"
        defl = np.mean([m["heading_deflections"] for m in res])
        hits = np.mean([m["safety"]["obstacle_contacts"] for m in res])
        print(f"| {label} | {s['success_rate']:.2f} | {s['safe_success_rate']:.2f} "
              f"| {s['hull_contacts']['mean']:.2f} | {hits:.2f} | {med} | {mo} | {gap} "
              f"| {rstd} | {defl:.2f} |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
