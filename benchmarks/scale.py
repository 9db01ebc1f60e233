"""Benchmark: in-process cost per AUV-tick against the fleet's size.

``paper_static`` with ``fleet.count = n`` (its 4-column start grid, so each
AUV has about as many neighbours in range whatever n), one warm-up episode
per n, then ``--ticks`` ticks, timed ``--repeat`` times round-robin over the
sizes (this machine's speed drifts: each size sees the same drift) and the
best kept. Prints ms per tick, us per AUV-tick and its ratio to the smallest
fleet's; with ``--record`` also the size of the in-process record of
``--record`` ticks at the largest n.

Usage: python benchmarks/scale.py [--sizes 8,32,64,128,256,1024] [--ticks 30]
       [--repeat 2] [--plot FILE.png] [--record TICKS]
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


def plot(path: str, sizes: list[int], us: list[float]) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(5.5, 3.5))
    ax.plot(sizes, us, "o-", label="in-process")
    ax.axhline(1.5 * us[0], color="grey", ls="--", lw=1, label=f"1.5 x the {sizes[0]}-AUV cost")
    ax.set_xscale("log", base=2)
    ax.set_xticks(sizes, [str(n) for n in sizes])
    ax.set_xlabel("AUVs")
    ax.set_ylabel("us per AUV-tick")
    ax.set_ylim(bottom=0)
    ax.set_title("paper_static, 30 ticks, best of the repeats")
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    print(f"figure: {path}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="8,32,64,128,256,1024")
    ap.add_argument("--ticks", type=int, default=30)
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--plot", help="also draw us per AUV-tick against n into this PNG")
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
    if args.plot:
        plot(args.plot, sizes, [best[n] / args.ticks / n * 1e6 for n in sizes])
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
