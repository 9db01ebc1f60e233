"""Safe capture on worlds nobody tuned for, on paired seeds.

Every case runs every variant on the same seeds: plain HAP-IAPF (the
paper's method), communication-aware HAP-IAPF with the safety layer off
(``comms_aware`` with ``fleet.safety_barrier=false``), communication-aware
HAP-IAPF as it ships (the layer on), APF and OAPF. Cases: the three
generated families (scenarios/worlds_*.toml) and the paper's two worlds at
packet loss 0 / 0.3 / 0.6 with Kalman tracks, and acoustic_static.

Per variant: success and safe success (captured, no collision, no safety
breach) with Wilson 95 % intervals, the paired difference of safe success
to plain HAP-IAPF with its 95 % interval (Newcombe's method 10), hull
contacts per run, the share of runs without any hull contact, and time to
capture (failures counted as the run length), and how many failed runs
never had the target within any AUV's own sensing range. Prints markdown tables
(docs/robustness.md). ``--check`` also prints, per case, whether the bounds
asked of the shipped comms-aware variant hold: safe success at least 0.95
(0.90 at 60 % loss), never below plain HAP-IAPF, 99 % of runs without a hull
contact.

Usage: python research/safe_capture.py [--seeds 1000-1199] [--cases TEXT]
       [--variants plain,ca,ca+layer,apf,oapf] [--check] [--set KEY=VALUE ...]

``--set`` adds an override to the two comms-aware variants, to try a
setting of the method (on seeds below 1000) against the paper's.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from auvhunt.scenarios.schema import ScenarioError, load
from auvhunt.studies.montecarlo import paired_difference95, stats, wilson95
from auvhunt.studies.paired import folder_name, paired
from auvhunt.studies.study import StudyError, parse_seeds

ROOT = Path(__file__).resolve().parents[1]
S = ROOT / "scenarios"
CA = "controller.hap-iapf.comms_aware=true"

# name -> (controller, overrides)
VARIANTS: dict[str, tuple[str, list[str]]] = {
    "plain": ("hap-iapf", []),
    "ca": ("hap-iapf", [CA, "fleet.safety_barrier=false"]),
    "ca+layer": ("hap-iapf", [CA]),
    "apf": ("apf", []),
    "oapf": ("oapf", []),
}
KALMAN = ["fleet.estimator=kalman"]
LOSSES = (0.0, 0.3, 0.6)
# (case, scenario file, overrides, acceptance bound on the safe success of
# ca+layer or None)
CASES: list[tuple[str, Path, list[str], float | None]] = [
    *[(f"{fam}, loss {p}", S / f"worlds_{fam}.toml", [*KALMAN, f"channel.loss_probability={p}"],
       0.90 if p == 0.6 else 0.95)
      for fam in ("open", "cluttered", "moving") for p in LOSSES],
    *[(f"paper {w}, loss {p}", S / f"paper_{w}.toml", [*KALMAN, f"channel.loss_probability={p}"],
       None) for w in ("static", "dynamic") for p in LOSSES],
    ("acoustic_static", S / "acoustic_static.toml", [], 0.95),
]


HEAD = ("| variant | success [Wilson 95%] | safe success [Wilson 95%] "
        "| safe minus plain [95%] | hull contacts per run | runs without a hull contact "
        "| time to capture | failed runs: target never sensed |\n"
        "|---|---|---|---|---|---|---|---|")


def rate(ok: list[bool]) -> str:
    lo, hi = wilson95(sum(ok), len(ok)) or (0.0, 1.0)
    return f"{sum(ok) / len(ok):.2f} [{lo:.2f}, {hi:.2f}]"


def table(res: dict[str, list[dict[str, Any]]], steps: int) -> str:
    base = [bool(m["completed_safely"]) for m in res.get("plain", [])]
    lines = [HEAD]
    for name, ms in res.items():
        ok = [bool(m["completed"]) for m in ms]
        safe = [bool(m["completed_safely"]) for m in ms]
        hulls = [m["safety"]["hull_contacts"] for m in ms]
        diff = "-"
        if base and name != "plain":
            d, lo, hi = paired_difference95(safe, base)
            diff = f"{d:+.2f} [{lo:+.2f}, {hi:+.2f}]"
        cap = stats(m["completion_step"] if m["completed"] else steps for m in ms)
        failed = [m for m in ms if not m["completed"]]
        unseen = sum(m["first_detection_tick"] is None for m in failed)
        lines.append(f"| {name} | {rate(ok)} | {rate(safe)} | {diff} "
                     f"| {sum(hulls) / len(hulls):.2f} "
                     f"| {sum(h == 0 for h in hulls) / len(hulls):.2f} | {cap['mean']:.1f} "
                     f"| {unseen} of {len(failed)} |")
    return "\n".join(lines)


def check(res: dict[str, list[dict[str, Any]]], bound: float | None) -> str:
    """The acceptance bounds for ca+layer: safe success at least ``bound``,
    the paired interval against plain not wholly below 0, and at least 99 %
    of runs without a hull contact."""
    ms = res.get("ca+layer")
    if ms is None or bound is None:
        return ""
    safe = [bool(m["completed_safely"]) for m in ms]
    free = sum(m["safety"]["hull_contacts"] == 0 for m in ms) / len(ms)
    rate_ = sum(safe) / len(safe)
    parts = [f"safe success {rate_:.2f} >= {bound:.2f}: {'yes' if rate_ >= bound else 'NO'}",
             f"hull-contact-free {free:.2f} >= 0.99: {'yes' if free >= 0.99 else 'NO'}"]
    if "plain" in res:
        _, _, hi = paired_difference95(safe, [bool(m["completed_safely"]) for m in res["plain"]])
        parts.append(f"not below plain (interval's high end {hi:+.2f} >= 0): "
                     f"{'yes' if hi >= 0 else 'NO'}")
    return "Acceptance: " + "; ".join(parts) + "."


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0], allow_abbrev=False)
    ap.add_argument("--seeds", default="1000-1199")
    ap.add_argument("--cases", default="", help="only cases whose name contains this")
    ap.add_argument("--variants", default=",".join(VARIANTS))
    ap.add_argument("--check", action="store_true")
    ap.add_argument("--out", type=Path, help="keep every case's runs as studies in "
                    "OUT/CASE/VARIANT (runs.csv, study.json)")
    ap.add_argument("--resume", action="store_true", help="complete the studies in --out")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="an override for the comms-aware variants (ca, ca+layer)")
    args = ap.parse_args(argv)
    try:
        seeds = parse_seeds(args.seeds)
    except StudyError as exc:
        print(f"safe_capture.py: {exc}", file=sys.stderr)
        return 2
    variants = [v.strip() for v in args.variants.split(",") if v.strip()]
    unknown = [v for v in variants if v not in VARIANTS]
    if unknown or not variants:
        print(f"safe_capture.py: --variants: {', '.join(unknown) or 'none'}: not one of "
              f"{', '.join(VARIANTS)}", file=sys.stderr)
        return 2
    chosen = {v: (VARIANTS[v][0], [*VARIANTS[v][1], *(args.set if v.startswith("ca") else [])])
              for v in variants}
    for name, path, overrides, bound in CASES:
        if args.cases not in name:
            continue
        try:
            steps = load(path, overrides).run.steps
            res = paired(load(path, overrides), chosen, seeds,
                         out=args.out and args.out / folder_name(name), resume=args.resume)
        except (ScenarioError, StudyError) as exc:
            print(f"safe_capture.py: {exc}", file=sys.stderr)
            return 2
        print(f"### {name} (seeds {args.seeds})\n\n{table(res, steps)}\n")
        if args.check and bound is not None:
            print(check(res, bound) + "\n")
        sys.stdout.flush()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
