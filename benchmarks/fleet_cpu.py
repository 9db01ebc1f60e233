"""Benchmark: the CPU each node of a launched fleet spends per tick, without a profiler.

Launches paper_static with ``fleet.count = N`` (lockstep, a long run with no
early end) as a user would (``auvhunt launch``), and reads every node's CPU
time (user and system, all its threads: Zenoh's Rust runtime too, and
its main thread's alone: the node's loop; the Python of its subscriber
callbacks runs on Zenoh's threads) from /proc at two
instants of the run, and the world's tick at each from
``telemetry.jsonl``. Prints CPU ms per tick per kind of node, the wall time
per tick, how many of the cores the nodes kept busy, and the in-process
episode's time per tick of the same scenario in the same run, the faster of
one taken before the launch and one after (Linux only).
Usage: python benchmarks/fleet_cpu.py [--count N] [--agents-per-process K] [--window S]
       [--hub yes|no|both] [--pin yes|no|both] [--rounds R]
       (both: a run with and one without, back to back; R rounds of them)
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from auvhunt.fleet.recording import read_telemetry
from auvhunt.scenarios import load
from fleet import in_process_tps  # benchmarks/fleet.py

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "scenarios" / "paper_static.toml"
TICKS = 20_000  # longer than any window: the run is stopped when measured
HZ = os.sysconf("SC_CLK_TCK")


def node_cpu(launcher: int) -> dict[int, tuple[str, float, float]]:
    """pid -> (kind of node, CPU s so far, of which its main thread's: the
    node's loop; the rest is Zenoh's threads, the subscriber callbacks
    among them) for every node the launcher started."""
    out: dict[int, tuple[str, float, float]] = {}
    for pid in Path(f"/proc/{launcher}/task/{launcher}/children").read_text().split():
        try:
            args = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
            total, main = (_cpu_s(Path(f"/proc/{pid}/{p}stat")) for p in ("", f"task/{pid}/"))
        except FileNotFoundError:
            continue
        if b"node" in args:
            out[int(pid)] = (args[args.index(b"node") + 1].decode(), total, main)
    return out


def _cpu_s(stat: Path) -> float:
    """User and system CPU seconds of a process's or a thread's ``stat``."""
    fields = stat.read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / HZ


def world_tick(out: Path) -> int:
    """The world's latest tick in the run's ``telemetry.jsonl`` (-1: none yet)."""
    ticks = [ln["tick"] for ln in read_telemetry(out / "record.msgpack")
             if ln.get("from") == "world"]
    return ticks[-1] if ticks else -1


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--count", type=int, default=8)
    ap.add_argument("--agents-per-process", type=int, default=8)
    ap.add_argument("--window", type=float, default=3.0, help="seconds measured")
    ap.add_argument("--hub", choices=("yes", "no", "both"), default="no",
                    help="the channel and the recorder in the world's process (--hub)")
    ap.add_argument("--pin", choices=("yes", "no", "both"), default="no",
                    help="each process on one CPU (--pin-cores)")
    ap.add_argument("--rounds", type=int, default=1)
    args = ap.parse_args()
    which = {"yes": [True], "no": [False], "both": [False, True]}
    for _ in range(args.rounds):
        for hub in which[args.hub]:
            for pin in which[args.pin]:
                measure(args, hub, pin)
    return 0


def measure(args: argparse.Namespace, hub: bool, pin: bool = False) -> tuple[float, float]:
    """One launch, measured; its table printed. Returns its wall ms per
    tick and the in-process ms per tick of the same run."""
    sets = [f"fleet.count={args.count}", f"run.steps={TICKS}", f"run.settle_steps={TICKS}"]
    # in-process before and after the launch, the faster taken (the machine
    # swings; the slower would flatter the distributed runtime)
    local = load(SCENARIO, sets[:1] + ["run.steps=300", "run.settle_steps=300"])
    before_tps = in_process_tps(local)
    with tempfile.TemporaryDirectory() as d:
        out = Path(d) / "run"
        cmd = [sys.executable, "-m", "auvhunt", "launch", str(SCENARIO), "--out", str(out),
               "--agents-per-process", str(args.agents_per_process)] + ["--hub"] * hub + [
                   "--pin-cores"] * pin
        for s in sets:
            cmd += ["--set", s]
        with open(Path(d) / "launch.log", "wb") as log:
            proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT)
        try:
            deadline = time.monotonic() + 60
            while world_tick(out) < 200 and time.monotonic() < deadline and proc.poll() is None:
                time.sleep(0.2)
            if world_tick(out) < 200:
                why = (Path(d) / "launch.log").read_text(errors="replace")[-500:]
                raise SystemExit(f"the launch did not get going: {why}")
            k0, c0, t0 = world_tick(out), node_cpu(proc.pid), time.monotonic()
            time.sleep(args.window)
            k1, c1, t1 = world_tick(out), node_cpu(proc.pid), time.monotonic()
        finally:
            proc.terminate()  # the launcher stops its nodes; they die with it anyway
            try:
                proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(timeout=30)
    ticks = k1 - k0
    if ticks <= 0:
        raise SystemExit(f"no tick in the {args.window:g} s measured: the fleet stalled")
    per_kind: dict[str, float] = {}
    mains: dict[str, float] = {}
    for pid, (kind, cpu, main) in c1.items():
        if pid in c0:
            per_kind[kind] = per_kind.get(kind, 0.0) + cpu - c0[pid][1]
            mains[kind] = mains.get(kind, 0.0) + main - c0[pid][2]
    local_ms = 1000.0 / max(before_tps, in_process_tps(local))
    print(f"{args.count} AUVs, {args.agents_per_process} agents per process"
          f"{', hub' if hub else ''}{', pinned' if pin else ''}, {ticks} ticks in "
          f"{t1 - t0:.2f} s\n")
    print("| node | processes | CPU ms per tick | of which main threads |\n|---|---|---|---|")
    for kind in sorted(per_kind):
        n = sum(1 for p, (k, *_) in c1.items() if k == kind and p in c0)
        print(f"| {kind} | {n} | {1000 * per_kind[kind] / ticks:.2f} | "
              f"{1000 * mains[kind] / ticks:.2f} |")
    total = sum(per_kind.values())
    wall_ms = 1000 * (t1 - t0) / ticks
    print(f"\nall nodes: {1000 * total / ticks:.2f} CPU ms per tick, {total / (t1 - t0):.2f} "
          f"cores busy; {wall_ms:.2f} ms per tick against {local_ms:.2f} in-process "
          f"(ratio {wall_ms / local_ms:.2f})\n")
    return wall_ms, local_ms


if __name__ == "__main__":
    raise SystemExit(main())
