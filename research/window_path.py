"""Which HAP-IAPF gains meet every item of issue 2 at once, window path included?

Issue 2 asks HAP-IAPF to beat APF on the mean path length of the steps 20-40
window (static) as well as on completion, heading deflections, success and
ring regularity. In a fixed window the path is speed times time, so a shorter
one means a fleet that slows among the obstacles (docs/paper-notes.md, open
point 12). This study draws random sets of the five gains the paper leaves
open (open point 4), runs both paper cases, and says for each set which of
issue 2's items it misses. Then it re-checks on more seeds the sets with the
shortest static window path, and the sets that meet every item; with
--refine it perturbs the best of those (widest margin, see `margins`) and
re-checks the widest margins on many seeds. The shipped gains come from
that last table (docs/paper-notes.md, open point 4, says which row and why).

Usage: python research/window_path.py [--sets 60] [--runs 40] [--verify 5]
           [--verify-runs 100] [--seed 1] [--refine 0] [--refine-runs 60]
           [--refine-sigma 0.15] [--refine-seed 11] [--final 6] [--final-runs 300]
The shipped gains' study: --sets 400 --seed 7 --refine 150 (about 15 min).
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np

import auvhunt as ah
from auvhunt.scenarios.schema import load
from auvhunt.studies.montecarlo import summarise

ROOT = Path(__file__).resolve().parents[1]
CASES = {"static": (ROOT / "scenarios" / "paper_static.toml", (54, 74)),
         "dynamic": (ROOT / "scenarios" / "paper_dynamic.toml", (53, 73))}
# (key under controller.hap-iapf, low, high); the shipped values lie inside.
GAINS = [("target_force_max", 1.5, 3.5), ("neighbour_force_max", 0.8, 3.5),
         ("target_gain", 0.3, 0.8), ("obstacle_gain", 30.0, 200.0),
         ("neighbour_gain", 20.0, 120.0)]


def overrides(gains: dict[str, float]) -> list[str]:
    return [f"controller.hap-iapf.{k}={v:.4g}" for k, v in gains.items()]


def margins(h: dict[str, Any], apf: dict[str, Any],
            band: tuple[int, int]) -> dict[str, tuple[float, str]]:
    """Issue 2's items (acceptance 2) for one HAP-IAPF summary against APF's.

    Each item maps to (margin, what was measured). The margin is scaled so
    that 1 is a comfortable distance from the item's bound (5 points of
    success, 4 steps, 0.3 m, 10 deg, 0.1 m of radius std, 1 deflection,
    0.5 m of path); below 0 the item is missed.
    """
    med = h["completion_step"]["median"]
    ring = h["final_formation"]
    gap, std = ring["max_gap_deg_max"] or 360.0, ring["radius_std_m_max"] or 99.0
    closest = h["min_obstacle_distance_m"]["min"] or 0.0
    h_hi = h["completion_step_censored"]["ci95"][1]
    a_lo = apf["completion_step_censored"]["ci95"][0]
    defl, path = h["heading_deflections"]["mean"], h["path_length_m"]["mean"]
    return {
        "success": ((h["success_rate"] - 0.95) / 0.05, f"{h['success_rate']:.2f}"),
        "median": (-1.0 if med is None else min(med - band[0], band[1] - med) / 4, f"{med}"),
        "obstacle": ((closest - 3.0) / 0.3, f"{closest:.2f} m"),
        "ring": (min((60 - gap) / 10, (0.5 - std) / 0.1), f"gap {gap:.0f}, std {std:.2f}"),
        "completion apart": ((a_lo - h_hi) / 4, f"{h_hi:.1f} vs {a_lo:.1f}"),
        "deflections": ((apf["heading_deflections"]["mean"] - defl) / 1.0, f"{defl:.2f}"),
        "path": ((apf["path_length_m"]["mean"] - path) / 0.5, f"{path:.2f}"),
    }


STRICT = {"completion apart", "deflections", "path"}  # "beats": a tie misses


def misses(items: dict[str, tuple[float, str]]) -> list[str]:
    """The items of issue 2, as ``margins`` gives them, that are not met."""
    return [f"{k} {shown}" for k, (m, shown) in items.items()
            if m < 0 or (m == 0 and k in STRICT)]


def evaluate(gains: dict[str, float], runs: int,
             apf: dict[str, dict[str, Any]]) -> dict[str, Any]:
    row: dict[str, Any] = {"gains": gains}
    for case, (path, band) in CASES.items():
        sc = load(path, overrides(gains))
        h = summarise(ah.monte_carlo(sc, runs, ["hap-iapf"], progress=False).results["hap-iapf"],
                      sc.run.steps)
        items = margins(h, apf[case], band)
        row[case] = {"path": h["path_length_m"]["mean"], "success": h["success_rate"],
                     "median": h["completion_step"]["median"],
                     "margin": min(m for m, _ in items.values()), "misses": misses(items)}
    row["margin"] = min(row[case]["margin"] for case in CASES)
    row["ok"] = not any(row[case]["misses"] for case in CASES)
    return row


def apf_reference(runs: int) -> dict[str, dict[str, Any]]:
    ref = {}
    for case, (path, _) in CASES.items():
        sc = load(path)
        ref[case] = summarise(ah.monte_carlo(sc, runs, ["apf"], progress=False).results["apf"],
                              sc.run.steps)
    return ref


def table(title: str, rows: list[dict[str, Any]], apf: dict[str, dict[str, Any]],
          runs: int) -> str:
    lines = [f"### {title}", "",
             f"{runs} seeds per case; APF: static path "
             f"{apf['static']['path_length_m']['mean']:.2f} m, deflections "
             f"{apf['static']['heading_deflections']['mean']:.2f}; dynamic path "
             f"{apf['dynamic']['path_length_m']['mean']:.2f} m, deflections "
             f"{apf['dynamic']['heading_deflections']['mean']:.2f}", "",
             "| " + " | ".join(k for k, _, _ in GAINS)
             + " | static path m | success s/d | median s/d | margin | misses |",
             "|" + "---|" * (len(GAINS) + 5)]
    for r in rows:
        st, dy = r["static"], r["dynamic"]
        miss = [f"static {m}" for m in st["misses"]] + [f"dynamic {m}" for m in dy["misses"]]
        lines.append("| " + " | ".join(f"{r['gains'][k]:.4g}" for k, _, _ in GAINS)
                     + f" | {st['path']:.2f} | {st['success']:.2f} / {dy['success']:.2f}"
                     f" | {st['median']} / {dy['median']} | {r['margin']:.2f}"
                     f" | {', '.join(miss) or 'none'} |")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0], allow_abbrev=False)
    ap.add_argument("--sets", type=int, default=60, help="random gain sets")
    ap.add_argument("--runs", type=int, default=40, help="seeds per case and set")
    ap.add_argument("--verify", type=int, default=5,
                    help="sets re-checked: the shortest static paths below APF's")
    ap.add_argument("--verify-runs", type=int, default=100)
    ap.add_argument("--seed", type=int, default=1, help="seed of the gain draws")
    ap.add_argument("--refine", type=int, default=0,
                    help="perturbed sets drawn around the best set that meets every item")
    ap.add_argument("--refine-runs", type=int, default=60)
    ap.add_argument("--refine-sigma", type=float, default=0.15,
                    help="log-normal spread of each gain around that set")
    ap.add_argument("--refine-seed", type=int, default=11, help="seed of the perturbations")
    ap.add_argument("--final", type=int, default=6, help="refined sets re-checked")
    ap.add_argument("--final-runs", type=int, default=300)
    args = ap.parse_args()
    rng = np.random.default_rng(args.seed)
    apf = apf_reference(args.runs)
    shipped = load(CASES["static"][0]).controller.hap_iapf
    rows = [evaluate({k: float(getattr(shipped, k)) for k, _, _ in GAINS}, args.runs, apf)]
    for _ in range(args.sets):
        gains = {k: float(rng.uniform(lo, hi)) for k, lo, hi in GAINS}
        rows.append(evaluate(gains, args.runs, apf))
    print(f"as shipped ({args.runs} seeds): misses "
          f"{rows[0]['static']['misses'] + rows[0]['dynamic']['misses'] or 'none'}\n")
    rows = rows[1:]
    print(table("Random sets, by static window path",
                sorted(rows, key=lambda r: r["static"]["path"]), apf, args.runs))
    ok = [r for r in rows if r["ok"]]
    print(f"\n{len(ok)} of {len(rows)} random sets meet every item on {args.runs} seeds\n")
    short = [r for r in sorted(rows, key=lambda r: r["static"]["path"])
             if r["static"]["path"] < apf["static"]["path_length_m"]["mean"]][:args.verify]
    apf_v = apf_reference(args.verify_runs)
    if short:
        print(table("The shortest static window paths, re-checked",
                    [evaluate(r["gains"], args.verify_runs, apf_v) for r in short],
                    apf_v, args.verify_runs) + "\n")
    if not ok:
        return
    ok_v = sorted((evaluate(r["gains"], args.verify_runs, apf_v) for r in ok),
                  key=lambda r: -r["margin"])
    print(table("The sets that meet every item, re-checked", ok_v, apf_v,
                args.verify_runs) + "\n")
    if not args.refine:
        return
    centre = ok_v[0]["gains"]
    apf_r = apf_reference(args.refine_runs)
    rng = np.random.default_rng(args.refine_seed)
    near = [evaluate({k: v * float(np.exp(rng.normal(0.0, args.refine_sigma)))
                      for k, v in centre.items()}, args.refine_runs, apf_r)
            for _ in range(args.refine)] + [evaluate(centre, args.refine_runs, apf_r)]
    near.sort(key=lambda r: -r["margin"])
    print(table(f"Around the best of them (sigma {args.refine_sigma}), by margin",
                near[:20], apf_r, args.refine_runs) + "\n")
    apf_f = apf_reference(args.final_runs)
    print(table("The widest margins, re-checked",
                sorted((evaluate(r["gains"], args.final_runs, apf_f)
                        for r in near[:args.final]), key=lambda r: -r["margin"]),
                apf_f, args.final_runs))


if __name__ == "__main__":
    main()
