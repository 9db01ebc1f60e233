"""Heading deflections over the horizons a comparison could take.

The metric (``heading_deflections``: turns above 90 degrees between
consecutive velocities, per AUV, averaged over the AUVs) counts a whole run,
and runs differ in length: a capture ends its run ``run.settle_steps``
after it, a run without one goes on to ``run.steps``. So HAP-IAPF, which
captures, is counted over fewer steps than APF, which mostly does not. Per
case and controller, over the same seeds, this prints the mean per AUV over
the whole run (the metric), up to the capture (the whole run when there is
none; the paper's runs end at completion), over the first H steps of every
run (H: the shortest run of the case, the same horizon for all), and in the
steps after a capture (the ring held at V_min), with the 95 % interval of
each mean. The seeds default to 2000-2099, which nothing was chosen on.
Usage: python research/deflections.py [--seeds 2000-2099] [--controllers hap-iapf,apf]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from held_out import add_seeds, seeds_of  # research/held_out.py

from auvhunt.engine import run_episode
from auvhunt.scenarios.schema import CONTROLLERS, load
from auvhunt.studies.measures import heading_deflections

ROOT = Path(__file__).resolve().parents[1]
CASES = {"static": ROOT / "scenarios" / "paper_static.toml",
         "dynamic": ROOT / "scenarios" / "paper_dynamic.toml"}


def runs(path: Path, controller: str, seeds: list[int]) -> list[tuple[np.ndarray, int | None]]:
    """Each run's velocities (ticks, AUVs, 2) and completion step."""
    out = []
    for seed in seeds:
        run = run_episode(load(path, [f"run.seed={seed}", f"fleet.controller={controller}"]))
        out.append((run.record.velocities, run.completion_step))
    return out


def mean_ci(values: list[float]) -> str:
    """Mean [95 % interval, normal approximation] of per-run values."""
    v = np.asarray(values, dtype=float)
    if len(v) == 0:
        return "-"
    half = 1.96 * v.std(ddof=1) / np.sqrt(len(v)) if len(v) > 1 else 0.0
    return f"{v.mean():.2f} [{v.mean() - half:.2f}, {v.mean() + half:.2f}]"


def row(case: str, controller: str, got: list[tuple[np.ndarray, int | None]],
        horizon: int) -> str:
    """One table row: the four horizons of a case's runs of ``controller``."""
    whole = [float(heading_deflections(v).mean()) for v, _ in got]
    to_capture = [float(heading_deflections(v if c is None else v[:c + 1]).mean())
                  for v, c in got]
    common = [float(heading_deflections(v[:horizon + 1]).mean()) for v, _ in got]
    after = [float(heading_deflections(v[c:]).mean()) for v, c in got if c is not None]
    steps = np.mean([len(v) - 1 for v, _ in got])
    return (f"| {case} | {controller} | {steps:.1f} | {mean_ci(whole)} | {mean_ci(to_capture)} "
            f"| {mean_ci(common)} | {len(after)} | {mean_ci(after)} |")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0], allow_abbrev=False)
    add_seeds(ap)
    ap.add_argument("--controllers", default="hap-iapf,apf")
    args = ap.parse_args()
    seeds = seeds_of(ap, args)
    controllers = args.controllers.split(",")
    if not set(controllers) <= set(CONTROLLERS):
        ap.error(f"--controllers {args.controllers!r}: give some of {', '.join(CONTROLLERS)}, "
                 "comma-separated")
    print(f"Seeds {args.seeds}; heading deflections per AUV, mean over the runs [95 %].\n")
    print("| case | controller | steps per run | whole run (the metric) | to capture "
          "(whole run without one) | first H steps | runs captured | after capture |")
    print("|---|---|---|---|---|---|---|---|")
    for case, path in CASES.items():
        got = {c: runs(path, c, seeds) for c in controllers}
        horizon = min(len(v) - 1 for g in got.values() for v, _ in g)
        for c in controllers:
            print(row(case, c, got[c], horizon))
        print(f"| {case} | H = {horizon} | | | | | | |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
