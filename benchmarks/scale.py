"""Benchmark: in-process cost per AUV-tick against the fleet's size.

``paper_static`` with ``fleet.count = n`` (its 4-column start grid, so each
AUV has about as many neighbours in range whatever n), one warm-up episode
per n, then ``--ticks`` ticks, timed ``--repeat`` times round-robin over the
sizes (this machine's speed drifts: each size sees the same drift) and the
best kept. Prints ms per tick, us per AUV-tick and its ratio to the smallest
fleet's; with ``--record`` also the size of the in-process record of
``--record`` ticks at the largest n. With ``--distributed 8,16,32,64`` also
the distributed runtime's cost per AUV-tick at those sizes: a lockstep
``auvhunt launch`` of ``--distributed-ticks`` ticks (no early end at the
capture) with ``--agents-per-process`` agents per process, beside the
in-process cost of the same ticks (best of ``--repeat`` episodes after a
warm-up), and their ratio; the figure then draws it too.

Usage: python benchmarks/scale.py [--sizes 8,32,64,128,256,1024] [--ticks 30]
       [--repeat 2] [--plot FILE.png] [--record TICKS]
       [--distributed 8,16,32,64 [--distributed-ticks 200] [--agents-per-process 8]]
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import platform
import tempfile
import time
from pathlib import Path

from auvhunt.engine import run_episode
from auvhunt.scenarios import Scenario, load

ROOT = Path(__file__).resolve().parents[1]


def scenario(n: int, ticks: int) -> Scenario:
    sc = load(ROOT / "scenarios" / "paper_static.toml", [f"fleet.count={n}"])
    return dataclasses.replace(sc, run=dataclasses.replace(sc.run, steps=ticks))


def episode_s(sc: Scenario) -> float:
    t0 = time.perf_counter()
    run_episode(sc)
    return time.perf_counter() - t0


def plot(path: str, sizes: list[int], us: list[float], ticks: int,
         spread: Spread | None = None) -> None:
    """us per AUV-tick against n, in-process and (``spread``) distributed."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker
    fig, ax = plt.subplots(figsize=(6.0, 3.8))
    ax.plot(sizes, us, "o-", label=f"in-process, {ticks} ticks")
    ax.axhline(1.5 * us[0], color="grey", ls="--", lw=1, label=f"1.5 x the {sizes[0]}-AUV cost")
    if spread is not None:
        ns = sorted(spread.launched)
        ax.plot(ns, [spread.launched[n] for n in ns], "s-", color="tab:red",
                label=f"distributed, {spread.ticks} ticks, {spread.per_process} agents/process")
        ax.plot(ns, [spread.local[n] for n in ns], "s:", color="tab:blue",
                label=f"in-process, the same {spread.ticks} ticks")
    ticks_at = sorted(set(sizes) | (set(spread.launched) if spread else set()))
    ax.set_xscale("log", base=2)
    ax.set_yscale("log")
    ax.yaxis.set_major_formatter(matplotlib.ticker.ScalarFormatter())
    ax.yaxis.set_minor_formatter(matplotlib.ticker.ScalarFormatter())
    ax.set_xticks(ticks_at, [str(n) for n in ticks_at])
    ax.set_xlabel("AUVs")
    ax.set_ylabel("us per AUV-tick")
    ax.set_title("paper_static (fleet.count = n), best of the repeats", fontsize=10)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    print(f"figure: {path}")


@dataclasses.dataclass
class Spread:
    """The distributed runtime's us per AUV-tick by fleet size (``launched``)
    and the in-process one over the same ticks (``local``)."""

    ticks: int
    per_process: int
    launched: dict[int, float] = dataclasses.field(default_factory=dict)
    local: dict[int, float] = dataclasses.field(default_factory=dict)


def distributed(sizes: list[int], ticks: int, per_process: int, repeat: int) -> Spread:
    """Launch each size once (lockstep, the whole length) and time the same
    ticks in-process; print both per AUV-tick and their ratio."""
    from fleet import in_process_tps, launched, lockstep_tps, processes  # benchmarks/fleet.py

    out = Spread(ticks, per_process)
    print(f"\ndistributed, {ticks} ticks, {per_process} agents per process:")
    print("| AUVs | processes | distributed us per AUV-tick | in-process us per AUV-tick "
          "| distributed / in-process |")
    print("|---|---|---|---|---|")
    for n in sizes:
        sc = load(ROOT / "scenarios" / "paper_static.toml",
                  [f"fleet.count={n}", f"run.steps={ticks}", f"run.settle_steps={ticks}"])
        local = 1e6 / in_process_tps(sc, repeat) / n
        rec = launched(sc, per_process)
        if isinstance(rec, str):
            print(f"| {n} | failed: {rec} |")
            continue
        out.launched[n], out.local[n] = 1e6 / lockstep_tps(rec) / n, local
        print(f"| {n} | {processes(n, per_process)} | {out.launched[n]:.0f} | {local:.0f} "
              f"| {out.launched[n] / local:.2f} |", flush=True)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="8,32,64,128,256,1024")
    ap.add_argument("--ticks", type=int, default=30)
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--plot", help="also draw us per AUV-tick against n into this PNG")
    ap.add_argument("--distributed", help="also launch the fleet at these sizes, e.g. 8,16,32,64")
    ap.add_argument("--distributed-ticks", type=int, default=200)
    ap.add_argument("--agents-per-process", type=int, default=8)
    ap.add_argument("--record", type=int, default=0,
                    help="also write a record of this many ticks at the largest size")
    args = ap.parse_args()
    sizes = [int(s) for s in args.sizes.split(",")]
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"Python {platform.python_version()}")
    cases = {n: scenario(n, args.ticks) for n in sizes}
    for sc in cases.values():
        run_episode(dataclasses.replace(sc, run=dataclasses.replace(sc.run, steps=3)))
    best = {n: float("inf") for n in sizes}
    for _ in range(args.repeat):
        for n in sizes:
            best[n] = min(best[n], episode_s(cases[n]))
    base = best[sizes[0]] / args.ticks / sizes[0]
    print(f"| AUVs | ms per tick | us per AUV-tick | ratio to n = {sizes[0]} |")
    print("|---|---|---|---|")
    for n in sizes:
        per = best[n] / args.ticks
        print(f"| {n} | {per * 1e3:.1f} | {per / n * 1e6:.0f} | {per / n / base:.2f} |")
    spread = None
    if args.distributed:
        spread = distributed([int(s) for s in args.distributed.split(",")],
                             args.distributed_ticks, args.agents_per_process, args.repeat)
    if args.plot:
        plot(args.plot, sizes, [best[n] / args.ticks / n * 1e6 for n in sizes], args.ticks,
             spread)
    if args.record:
        import auvhunt as ah
        n = sizes[-1]
        sc = scenario(n, args.record)
        with tempfile.TemporaryDirectory() as tmp:
            path = Path(tmp) / "record.msgpack"
            ah.run(sc).record.write(path)
            print(f"record of {n} AUVs x {args.record} ticks: "
                  f"{path.stat().st_size / 1e6:.1f} MB")


if __name__ == "__main__":
    main()
