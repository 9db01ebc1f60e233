"""Benchmark: where a lockstep tick of a launched fleet goes, mark by mark.

Launches paper_static with ``fleet.count = N`` as a user would, with
``AUVHUNT_TRACE`` set (fleet/trace.py): every process notes the wall-clock
instant it passes each mark of a tick (the world's start of the tick, its
observations out, its record entry done, each command taken; each agent
process's first observation in, its answers ready and out; the channel's
packets in and its inboxes out; each Zenoh callback). On one host the
processes share one monotonic clock, so the marks line up. Prints the
median of each stretch of the tick over the ticks after ``--skip``: what
the world, the channel and each agent process do, and the hops between
them. The stretches are consecutive along the tick's critical path where
the table says "->"; they overlap where two processes work at once.
Usage: python benchmarks/tick_trace.py [--count N] [--agents-per-process K] [--hub yes|no]
       [--steps S] [--skip K]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "scenarios" / "paper_static.toml"
Marks = list[tuple[str, int, float]]
Tick = dict[str, float]  # the first and (name_last) the last instant of each mark


def by_tick(marks: Marks, start: str) -> list[Tick]:
    """A process's marks cut into ticks: a new one at each ``start`` mark."""
    ticks: list[Tick] = []
    cur: Tick | None = None
    for name, _, t in marks:
        if name == start:
            cur = {}
            ticks.append(cur)
        if cur is not None:
            cur.setdefault(name, t)
            cur[f"{name}_last"] = t
    return ticks


def agent_ticks(marks: Marks) -> list[Tick]:
    """An agent process's marks cut into ticks: one ends at each ``a_out``."""
    ticks: list[Tick] = []
    cur: Tick = {}
    for name, _, t in marks:
        cur.setdefault(name, t)
        cur[f"{name}_last"] = t
        if name == "a_out":
            ticks.append(cur)
            cur = {}
    return ticks


def channel_ticks(marks: Marks) -> dict[int, Tick]:
    """The channel's marks by the tick they belong to: its packets in of tick
    k, and the inboxes of tick k + 1 it hands out when it closes k."""
    out: dict[int, Tick] = {}
    for name, tick, t in marks:
        k = tick - 1 if name == "inbox_out" else tick
        if name in ("tx_in", "inbox_out") and k >= 0:
            d = out.setdefault(k, {})
            d.setdefault(name, t)
            d[f"{name}_last"] = t
    return out


def trace(count: int, per_process: int, hub: bool, steps: int) -> list[Marks]:
    """One traced launch; every process's marks."""
    with tempfile.TemporaryDirectory() as d:
        folder = Path(d) / "trace"
        folder.mkdir()
        cmd = [sys.executable, "-m", "auvhunt", "launch", str(SCENARIO), "--out",
               str(Path(d) / "run"), "--agents-per-process", str(per_process),
               "--set", f"fleet.count={count}", "--set", f"run.steps={steps}",
               "--set", f"run.settle_steps={steps}"] + ["--hub"] * hub
        res = subprocess.run(cmd, env={**os.environ, "AUVHUNT_TRACE": str(folder)},
                             capture_output=True, text=True, timeout=1800)
        if res.returncode != 0:
            raise SystemExit(f"the launch failed: {res.stderr[-800:]}")
        return [json.loads(p.read_text()) for p in sorted(folder.glob("*.json"))]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--count", type=int, default=8)
    ap.add_argument("--agents-per-process", type=int, default=4)
    ap.add_argument("--hub", choices=("yes", "no"), default="yes")
    ap.add_argument("--steps", type=int, default=1500)
    ap.add_argument("--skip", type=int, default=300, help="ticks left out at the start")
    args = ap.parse_args()
    procs = trace(args.count, args.agents_per_process, args.hub == "yes", args.steps)
    world = next(m for m in procs if any(x[0] == "w_start" for x in m))
    chan_marks = world if args.hub == "yes" else next(
        m for m in procs if m is not world and any(x[0] == "inbox_out" for x in m))
    agents = [agent_ticks(m) for m in procs if any(x[0] == "a_out" for x in m)]
    w, ch = by_tick(world, "w_start"), channel_ticks(chan_marks)
    ticks = range(args.skip, min(len(w), *(len(a) for a in agents)) - 2)

    def ms(f: Callable[[int], float]) -> str:
        got = []
        for k in ticks:
            try:
                got.append(f(k))
            except (KeyError, IndexError):
                continue
        return f"{1000 * statistics.median(got):.3f}" if got else "-"

    def last_out(k: int) -> float:
        return max(a[k]["a_out"] for a in agents)

    rows = [("world: tick start -> truth and observations out",
             ms(lambda k: w[k]["obs_out"] - w[k]["w_start"])),
            ("world: then the record entry of the tick before (beside the agents)",
             ms(lambda k: w[k]["rec_done"] - w[k]["obs_out"]))]
    for j, a in enumerate(agents):
        rows += [(f"agents {j}: observations out -> at its Zenoh callback",
                  ms(lambda k, a=a: a[k].get("cb_in", a[k].get("cb_obs", 0.0)) - w[k]["obs_out"])),
                 (f"agents {j}: callback -> its main thread",
                  ms(lambda k, a=a: a[k]["obs_in"] - a[k].get("cb_in", a[k].get("cb_obs", 0.0)))),
                 (f"agents {j}: observations in -> answers ready (decode, brains, encode)",
                  ms(lambda k, a=a: a[k]["a_think_done"] - a[k]["obs_in"])),
                 (f"agents {j}: answers ready -> put", ms(
                     lambda k, a=a: a[k]["a_out"] - a[k]["a_think_done"]))]
    rows += [("last agent process out -> the channel has the last packets",
              ms(lambda k: ch[k]["tx_in_last"] - last_out(k))),
             ("channel: last packets -> next inboxes out",
              ms(lambda k: ch[k]["inbox_out"] - ch[k]["tx_in_last"])),
             ("last agent process out -> the world has the last command",
              ms(lambda k: w[k]["cmd_in_last"] - last_out(k))),
             ("world: last command -> next tick's start (integrate, observe)",
              ms(lambda k: w[k + 1]["w_start"] - w[k]["cmd_last"])),
             ("the tick", ms(lambda k: w[k + 1]["w_start"] - w[k]["w_start"]))]
    print(f"{args.count} AUVs, {args.agents_per_process} agents per process, hub "
          f"{args.hub}; median ms over ticks {ticks.start}-{ticks.stop - 1}\n")
    print("| stretch | ms |\n|---|---|")
    for name, v in rows:
        print(f"| {name} | {v} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
