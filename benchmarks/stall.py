"""A stalled agent under the real-time clock, with and without the vehicle watchdog.

Launches the paper's static fleet (seed 0) at 100 ms per tick, stops agent
3's process (SIGSTOP) when the record reaches tick 27, right as the fleet
passes the obstacles, for 1.3 s, and prints per `fleet.command_timeout_s`
how many ticks it was late, how close its AUV came to an obstacle centre,
and whether the hunt completed. One run per row: a stall lands on a
slightly different tick each time.
Usage: python benchmarks/stall.py [--timeouts 0,2,3]
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

import auvhunt as ah
from auvhunt.engine import Record

ROOT = Path(__file__).resolve().parents[1]


def ticks_written(path: Path) -> int:
    try:
        return len(Record.read(path).ticks)
    except (OSError, ValueError):
        return 0


def stall_agent_3(out: Path, stop: threading.Event) -> None:
    """Wait (bounded) for tick 27 in the record, then SIGSTOP agent 3 for 1.3 s."""
    deadline = time.monotonic() + 90
    while not stop.is_set() and time.monotonic() < deadline:
        nodes = out / "nodes.json"
        if nodes.exists() and ticks_written(out / "record.msgpack") >= 27:
            pid = json.loads(nodes.read_text())["nodes"]["agent 3"]
            os.kill(pid, signal.SIGSTOP)
            try:
                time.sleep(1.3)
            finally:
                os.kill(pid, signal.SIGCONT)
            return
        time.sleep(0.02)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--timeouts", default="0,2,3", help="fleet.command_timeout_s values")
    args = ap.parse_args()
    base = ah.load(ROOT / "scenarios" / "paper_static.toml",
                   {"run.clock": "realtime", "run.realtime_factor": 10})
    print("| command_timeout_s | late ticks | AUV 3 min obstacle distance m | completed "
          "| ring radius m |")
    print("|---|---|---|---|---|")
    for timeout in (float(t) for t in args.timeouts.split(",")):
        sc = base.replace({"fleet.command_timeout_s": timeout})
        with tempfile.TemporaryDirectory() as d:
            out = Path(d) / "fleet"
            stop = threading.Event()
            staller = threading.Thread(target=stall_agent_3, args=(out, stop))
            staller.start()
            try:
                fl = ah.launch(sc, seed=0, out=out)
            finally:
                stop.set()
                staller.join()
        m, rec = fl.metrics, fl.record
        d3 = np.linalg.norm(rec.positions[:, 3, None, :] - rec.obstacles, axis=2).min()
        done = f"step {m['completion_step']}" if m["completed"] else "no"
        form = m["formation"] or {}
        print(f"| {timeout:g} | {m['late_commands']} | {d3:.2f} | {done} | "
              f"{form.get('radius_mean_m', float('nan')):.1f} +- "
              f"{form.get('radius_std_m', float('nan')):.1f} |", flush=True)


if __name__ == "__main__":
    main()
