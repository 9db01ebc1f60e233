"""Communication-aware HAP-IAPF against the paper's method, on paired seeds.

Every case runs every variant on the same seeds: plain HAP-IAPF; each
extension alone (ring margin, ring spacing, straggler rejoin, connectivity
keeping); all of them (``controller.hap-iapf.comms_aware``); all of them
but one (the ablation); all of them plus connectivity keeping, which
``comms_aware`` leaves off; plain and all without target-fix relay
(``fleet.relay_target_fix``, the gossip ablation); APF and OAPF. Per
variant: success with its Wilson 95 % interval, the paired difference to
plain HAP-IAPF with its 95 % interval (Newcombe's method 10), time to
capture (failures counted as the run length), mean age of the target fix,
the share of connected ticks and the share of runs that end with a
straggler. Prints markdown tables (docs/robustness.md).

Usage: python research/comms_aware.py [--seeds 0-99] [--sections loss,acoustic,sizes]
       [--variants plain,all,...] [--cases TEXT]
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from auvhunt.scenarios.schema import COMMS_AWARE, ScenarioError, load
from auvhunt.studies.montecarlo import paired_difference95, stats, wilson95
from auvhunt.studies.paired import folder_name, paired
from auvhunt.studies.study import StudyError, parse_seeds

ROOT = Path(__file__).resolve().parents[1]
STATIC = ROOT / "scenarios" / "paper_static.toml"
DYNAMIC = ROOT / "scenarios" / "paper_dynamic.toml"
ACOUSTIC = ROOT / "scenarios" / "acoustic_static.toml"
HAP = "controller.hap-iapf."

# name -> (controller, overrides)
VARIANTS: dict[str, tuple[str, list[str]]] = {
    "plain": ("hap-iapf", []),
    # each extension alone, at the value comms_aware gives it
    "ring": ("hap-iapf", [f"{HAP}ring_margin={COMMS_AWARE['ring_margin']}"]),
    "spacing": ("hap-iapf", [f"{HAP}ring_spacing_gain={COMMS_AWARE['ring_spacing_gain']}"]),
    "rejoin": ("hap-iapf", [f"{HAP}rejoin_silence_s={COMMS_AWARE['rejoin_silence_s']}"]),
    "all": ("hap-iapf", [f"{HAP}comms_aware=true"]),
    "all-ring": ("hap-iapf", [f"{HAP}comms_aware=true", f"{HAP}ring_margin=0"]),
    "all-spacing": ("hap-iapf", [f"{HAP}comms_aware=true", f"{HAP}ring_spacing_gain=0"]),
    "all-rejoin": ("hap-iapf", [f"{HAP}comms_aware=true", f"{HAP}rejoin_silence_s=0"]),
    "conn": ("hap-iapf", [f"{HAP}connectivity_gain=0.5"]),
    "all+conn": ("hap-iapf", [f"{HAP}comms_aware=true", f"{HAP}connectivity_gain=0.5"]),
    "plain-relay": ("hap-iapf", ["fleet.relay_target_fix=false"]),
    "all-relay": ("hap-iapf", [f"{HAP}comms_aware=true", "fleet.relay_target_fix=false"]),
    "apf": ("apf", []),
    "oapf": ("oapf", []),
}

KALMAN = ["fleet.estimator=kalman"]
NAV = ["world.nav_position_std_m=0.5", "world.nav_velocity_std_mps=0.1"]
FADE = ["channel.source_level_db=95", "channel.fading=rayleigh"]
SECTIONS: dict[str, list[tuple[str, Path, list[str]]]] = {
    "loss": [(f"static, loss {p}, kalman", STATIC,
              KALMAN + [f"channel.loss_probability={p}"]) for p in (0.0, 0.3, 0.5, 0.7)]
    + [("dynamic, loss 0.5, kalman", DYNAMIC, KALMAN + ["channel.loss_probability=0.5"])],
    "acoustic": [
        ("acoustic_static (nanomodem, TDMA)", ACOUSTIC, []),
        ("acoustic, ALOHA p = 0.3", ACOUSTIC, ["channel.mac=aloha",
                                               "channel.aloha_probability=0.3"]),
        ("acoustic, micromodem-psk", ACOUSTIC, ["channel.preset=micromodem-psk"]),
        ("acoustic, SL 95 dB, Rayleigh fading", ACOUSTIC, FADE),
        ("acoustic, nav noise 0.5 m", ACOUSTIC, NAV),
    ],
    "sizes": [(f"{world} world, {n} AUVs, ideal", path, [f"fleet.count={n}"])
              for world, path in (("static", STATIC), ("dynamic", DYNAMIC))
              for n in range(4, 17)],
}
DEFAULT_VARIANTS = {"loss": list(VARIANTS), "acoustic": list(VARIANTS),
                    "sizes": ["plain", "ring", "all"]}


HEAD = ("| variant | success [Wilson 95%] | safe success | minus plain [95%] | time to capture "
        "| target fix age s | connected share | runs ending with a straggler | "
        "success per block of 100 seeds |\n|---|---|---|---|---|---|---|---|---|")


def mean(s: dict[str, Any], spec: str) -> str:
    return "-" if s["mean"] is None else format(s["mean"], spec)


def blocks(ok: list[bool], size: int = 100) -> str:
    """Success in consecutive blocks of ``size`` seeds ('-' for one block)."""
    if len(ok) <= size:
        return "-"
    return ", ".join(f"{sum(ok[i:i + size]) / len(ok[i:i + size]):.2f}"
                     for i in range(0, len(ok), size))


def table(res: dict[str, list[dict[str, Any]]], steps: int) -> str:
    base = [bool(m["completed"]) for m in res.get("plain", [])]
    lines = [HEAD]
    for name, ms in res.items():
        ok = [bool(m["completed"]) for m in ms]
        lo, hi = wilson95(sum(ok), len(ok)) or (0.0, 1.0)
        diff = "-"
        if base and name != "plain":
            d, dlo, dhi = paired_difference95(ok, base)
            diff = f"{d:+.2f} [{dlo:+.2f}, {dhi:+.2f}]"
        ttc = stats(m["completion_step"] if m["completed"] else steps for m in ms)
        aoi = stats(m["target_aoi_s"]["mean"] for m in ms)
        conn = stats(m["connectivity"]["connected_share"] for m in ms)
        strag = sum(1 for m in ms if m["stragglers"]) / len(ms)
        safe = [bool(m["completed_safely"]) for m in ms]
        lines.append(f"| {name} | {sum(ok) / len(ok):.2f} [{lo:.2f}, {hi:.2f}] | "
                     f"{sum(safe) / len(safe):.2f} | {diff} | "
                     f"{mean(ttc, '.1f')} | {mean(aoi, '.1f')} | {mean(conn, '.2f')} | "
                     f"{strag:.2f} | {blocks(ok)} |")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0], allow_abbrev=False)
    ap.add_argument("--seeds", default="0-99", help="e.g. 0-99, 100-399 or 1,5,9")
    ap.add_argument("--sections", default=",".join(SECTIONS),
                    help="comma-separated: " + ", ".join(SECTIONS))
    ap.add_argument("--variants", default="",
                    help="comma-separated, default per section: " + ", ".join(VARIANTS))
    ap.add_argument("--cases", default="", help="only the cases whose label contains this")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="an override for every case (repeatable)")
    ap.add_argument("--figure", default="", metavar="OUT.png",
                    help="also draw every case's success (Wilson 95 %% bars) and time "
                    "to capture per variant")
    ap.add_argument("--out", type=Path, help="keep every case's runs as studies in "
                    "OUT/CASE/VARIANT (runs.csv, study.json)")
    ap.add_argument("--resume", action="store_true", help="complete the studies in --out")
    args = ap.parse_args()
    try:
        seeds = parse_seeds(args.seeds)
        load(STATIC, args.set)  # a misspelt or invalid --set fails here, in one line
    except (ScenarioError, StudyError) as exc:
        ap.error(str(exc))
    names = args.sections.split(",")
    for bad in [x for x in names if x not in SECTIONS]:
        ap.error(f"--sections: unknown {bad!r} (known: {', '.join(SECTIONS)})")
    chosen = [v for v in args.variants.split(",") if v]
    for bad in [v for v in chosen if v not in VARIANTS]:
        ap.error(f"--variants: unknown {bad!r} (known: {', '.join(VARIANTS)})")
    print(f"seeds {args.seeds}\n")
    drawn = []
    for section in names:
        for label, path, overrides in SECTIONS[section]:
            if args.cases not in label:
                continue
            variants = chosen or DEFAULT_VARIANTS[section]
            try:
                res = paired(load(path, overrides + args.set),
                             {v: VARIANTS[v] for v in variants}, seeds,
                             out=args.out and args.out / folder_name(label), resume=args.resume)
            except StudyError as exc:
                ap.error(str(exc))
            steps = load(path, overrides).run.steps
            print(f"### {label}\n\n{table(res, steps)}\n", flush=True)
            drawn.append((label, res, steps))
    if args.figure:
        figure(drawn, args.figure)
        print(f"wrote {args.figure}")


# How the figure names the variants that a reader meets first.
NAMES = {"plain": "HAP-IAPF", "all": "comms-aware", "apf": "APF", "oapf": "OAPF"}


def figure(cases: list[tuple[str, dict[str, list[dict[str, Any]]], int]], out: str) -> None:
    """Success with Wilson 95 % bars (top) and mean time to capture, failures
    counted as the run length (bottom), per case and variant."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    variants = list(dict.fromkeys(v for _, res, _ in cases for v in res))
    x = np.arange(len(cases))
    width = 0.8 / len(variants)
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(max(8, 1.1 * len(cases) + 3), 8),
                                      sharex=True)
    for k, name in enumerate(variants):
        rate, lo, hi, ttc = [], [], [], []
        for _, res, steps in cases:
            ok = [bool(m["completed"]) for m in res[name]]
            p = sum(ok) / len(ok)
            w = wilson95(sum(ok), len(ok)) or [0.0, 1.0]
            rate.append(p)
            lo.append(max(p - w[0], 0.0))  # 0 - 0.0 can round below zero
            hi.append(max(w[1] - p, 0.0))
            ttc.append(stats(m["completion_step"] if m["completed"] else steps
                             for m in res[name])["mean"])
        pos = x - 0.4 + width * (k + 0.5)
        top.bar(pos, rate, width, yerr=[lo, hi], capsize=2, label=name)
        bottom.bar(pos, ttc, width, label=name)
    top.set_ylabel("success (Wilson 95 %)")
    top.set_ylim(0, 1.05)
    top.legend([NAMES.get(v, v) for v in variants], ncol=min(len(variants), 6), fontsize=8,
               loc="lower center", bbox_to_anchor=(0.5, 1.0))
    bottom.set_ylabel("time to capture, steps\n(failures = run length)")
    bottom.set_xticks(x, [label for label, _, _ in cases], rotation=30, ha="right",
                      fontsize=8)
    for ax in (top, bottom):
        ax.grid(axis="y", alpha=0.3)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    main()
