"""Benchmark: the distributed runtime against the in-process one, same scenario.

For 8, 16 and 32 AUVs: lockstep ticks per second of `auvhunt launch` (from
the world's first tick to its last), the time from starting the processes to
the first tick, and in-process ticks per second, with their ratio; with
``--agents-per-process 1,4`` each count is launched once per K, back to back,
with ``--hub no,yes`` once without and once with the hub (the channel
and the recorder in the world's process), and with ``--pin no,yes`` once
with the processes where the system puts them and once each on one CPU
(launch --pin-cores).
With ``--rx 1,8,28``: instead, lockstep ticks per second of 8 AUVs with
that many Zenoh rx workers per node, in alternating rounds (the ratio to
the first is the figure). With ``--realtime 10,50,100``: instead, the
real-time clock at each of these factors (8 AUVs, 1 s ticks): the tick it
asks for, the pace it kept and the commands that came late, i.e. how far
the fleet can be sped up on this machine before agents fall behind.
Usage: python benchmarks/fleet.py [--steps N] [--counts 8,16,32] [--agents-per-process 1,4]
       [--hub no,yes] [--pin no,yes]
       [--realtime F1,F2,...] [--rx K1,K2,... [--rounds R]]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from auvhunt.engine import Record, run_episode
from auvhunt.fleet.launcher import launch
from auvhunt.scenarios import Scenario, load

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "scenarios" / "paper_static.toml"


def launched(sc: Scenario, per_process: int = 1, hub: bool = False, pin: bool = False
             ) -> Record | str:
    """The record of one `auvhunt launch` of the fleet, or why it failed."""
    with tempfile.TemporaryDirectory() as d:
        res = launch(sc, Path(d), start_timeout_s=60.0, agents_per_process=per_process,
                     hub=hub, pin_cores=pin)
        if res.world_rc != 0:
            return str(res.errors)
        return Record.read(res.record)


def lockstep_tps(rec: Record) -> float:
    """A launched record's ticks per second, from the world's first tick to its end."""
    foot = rec.footer or {}
    return (len(rec.ticks) - 1) / (foot["end_wall"] - foot["first_tick_wall"])


def processes(n: int, per_process: int, hub: bool = False) -> int:
    """A fleet's processes: world, channel, recorder (or the world alone,
    the hub) and the agents' ceil(n / K)."""
    return (1 if hub else 3) + -(-n // per_process)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--counts", default="8,16,32")
    ap.add_argument("--realtime", help="real-time clock factors to try, e.g. 10,50,100")
    ap.add_argument("--rx", help="Zenoh rx workers per node to compare, e.g. 1,8,28")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--agents-per-process", default="1",
                    help="agents per process to compare, e.g. 1,4 (launch --agents-per-process)")
    ap.add_argument("--hub", default="no", help="no, yes or no,yes: without and with the "
                    "hub (launch --hub)")
    ap.add_argument("--pin", default="no", help="no, yes or no,yes: each process on one "
                    "CPU (launch --pin-cores)")
    args = ap.parse_args()
    hubs = [{"no": False, "yes": True}[h] for h in args.hub.split(",")]
    pins = [{"no": False, "yes": True}[p] for p in args.pin.split(",")]
    if args.rx:
        rx_workers(args.steps, [int(k) for k in args.rx.split(",")], args.rounds)
        return
    if args.realtime:
        realtime(args.steps, [float(f) for f in args.realtime.split(",")])
        return
    print("| AUVs | agents per process | hub | pinned | processes | launch to first tick s "
          "| distributed ticks/s | in-process ticks/s | in-process / distributed |")
    print("|---|---|---|---|---|---|---|---|---|")
    for n in (int(c) for c in args.counts.split(",")):
        # the whole length (no early end at the capture), so that the
        # distributed rate is taken over many ticks
        overrides = [f"fleet.count={n}", f"run.steps={args.steps}",
                     f"run.settle_steps={args.steps}"]
        sc = load(SCENARIO, overrides)
        local_tps = in_process_tps(sc)
        for k in (int(x) for x in args.agents_per_process.split(",")):
            for hub, pin in ((h, p) for h in hubs for p in pins):
                wall0 = time.time()
                rec = launched(sc, k, hub, pin)
                said = f"{'yes' if hub else 'no'} | {'yes' if pin else 'no'}"
                if isinstance(rec, str):
                    print(f"| {n} | {k} | {said} | failed: {rec} |")
                    continue
                dist_tps = lockstep_tps(rec)
                first = (rec.footer or {})["first_tick_wall"] - wall0
                print(f"| {n} | {k} | {said} | {processes(n, k, hub)} | {first:.2f} "
                      f"| {dist_tps:.0f} | {local_tps:.0f} | {local_tps / dist_tps:.2f} |",
                      flush=True)


def in_process_tps(sc: Scenario, rounds: int = 3) -> float:
    """In-process ticks per second of ``sc``: the best of ``rounds`` episodes
    after a warm-up one."""
    run_episode(sc)
    best = 0.0
    for _ in range(rounds):
        t0 = time.perf_counter()
        ep = run_episode(sc)
        best = max(best, (len(ep.record.ticks) - 1) / (time.perf_counter() - t0))
    return best


def rx_workers(steps: int, counts: list[int], rounds: int) -> None:
    """Lockstep ticks/s of 8 AUVs per rx pool size, rounds alternating."""
    import os

    sc = load(SCENARIO, [f"run.steps={steps}", f"run.settle_steps={steps}"])
    got: dict[int, list[float]] = {k: [] for k in counts}
    for _ in range(rounds):
        for k in counts:
            os.environ["ZENOH_RUNTIME"] = (
                "(app: (worker_threads: 1), acc: (worker_threads: 1), tx: (worker_threads: 1), "
                f"rx: (worker_threads: {k}), net: (worker_threads: 1))")
            rec = launched(sc)
            if isinstance(rec, str):
                print(f"rx {k}: failed: {rec}")
                continue
            got[k].append(lockstep_tps(rec))
    base = max(got[counts[0]])
    print("| rx workers per node | lockstep ticks/s (best of rounds) | ratio to first |")
    print("|---|---|---|")
    for k in counts:
        best = max(got[k])
        print(f"| {k} | {best:.0f} | {best / base:.2f} |")


def realtime(steps: int, factors: list[float]) -> None:
    print("| factor | tick asked ms | ticks/s asked | ticks/s kept | late commands "
          "| of | stale |")
    print("|---|---|---|---|---|---|---|")
    for f in factors:
        overrides = ["run.clock=realtime", f"run.realtime_factor={f:g}",
                     f"run.steps={steps}"]
        sc = load(SCENARIO, overrides)
        rec = launched(sc)
        if isinstance(rec, str):
            print(f"| {f:g} | failed: {rec} |")
            continue
        foot = rec.footer or {}
        late = sum(e["event"] == "command_late" for t in rec.ticks for e in t.events)
        period = sc.run.dt_s / f
        kept = (len(rec.ticks) - 2) / (foot["end_wall"] - foot["first_tick_wall"])
        print(f"| {f:g} | {1000 * period:.1f} | {1 / period:.0f} | {kept:.0f} | {late} "
              f"| {(len(rec.ticks) - 1) * sc.fleet.count} | {foot.get('stale_commands', 0)} |",
              flush=True)


if __name__ == "__main__":
    main()
