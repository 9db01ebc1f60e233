"""Benchmark: runs per second of a study on the local pool and on Dask.

A 200-run acoustic study (scenarios/acoustic_static.toml, HAP-IAPF) on the
local process pool (1 and 2 processes) and on a dask.distributed scheduler
with 1 and 2 one-thread workers on loopback (started warm: a worker's
imports are paid once in its life), back to back in one run; then the Dask
overhead per run (1 worker against 1 local process) and the ratio of 2 Dask
workers to the 2-process pool. Prints figures only.
Usage: python benchmarks/studies.py [--runs N] [--chunks 1,4]
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import auvhunt as ah
from auvhunt.fleet.launcher import free_port

ROOT = Path(__file__).resolve().parents[1]
DASK = Path(sys.executable).with_name("dask")


# Dask's statistical profiler samples each worker's stack every 10 ms: for
# pure-Python work like an episode that costs a few per cent, so it is off,
# as docs/studies.md advises for study workers.
WORKER_ENV = {**os.environ, "DASK_DISTRIBUTED__WORKER__PROFILE__ENABLED": "False"}


def cluster(workers: int) -> tuple[str, list[subprocess.Popen]]:
    """A scheduler and ``workers`` one-thread workers on loopback."""
    from distributed import Client

    address = f"tcp://127.0.0.1:{free_port()}"
    port = address.rsplit(":", 1)[1]
    procs = [subprocess.Popen([str(DASK), "scheduler", "--host", "127.0.0.1", "--port", port,
                               "--no-dashboard"], stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL, start_new_session=True)]
    procs += [subprocess.Popen([str(DASK), "worker", address, "--nworkers", "1",
                                "--nthreads", "1", "--host", "127.0.0.1", "--no-dashboard"],
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                               start_new_session=True, env=WORKER_ENV)
              for _ in range(workers)]
    with Client(address, timeout="30s") as client:
        client.wait_for_workers(workers, timeout=60)
    return address, procs


def stop(procs: list[subprocess.Popen]) -> None:
    for p in procs:
        try:
            os.killpg(p.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        p.wait(timeout=10)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=200)
    ap.add_argument("--chunks", default="1,8", help="runs per Dask work unit to try")
    args = ap.parse_args()
    sc = ah.load(ROOT / "scenarios" / "acoustic_static.toml")
    ah.run(sc)  # imports and caches warm, outside the clock
    walls: dict[str, float] = {}

    def timed(name: str, **kw: object) -> None:
        t0 = time.perf_counter()
        mc = ah.monte_carlo(sc, runs=args.runs, progress=False, **kw)  # type: ignore[arg-type]
        walls[name] = time.perf_counter() - t0
        done = sum(r["completed"] for r in mc.rows)
        print(f"| {name} | {walls[name]:.2f} | {args.runs / walls[name]:.1f} | "
              f"{done}/{args.runs} |", flush=True)

    print("| where | wall s | runs/s | completed |")
    print("|---|---|---|---|")
    timed("local, 1 process", jobs=1)
    timed("local, 2 processes", jobs=2)
    for workers in (1, 2):
        address, procs = cluster(workers)
        try:
            # a worker imports the model (and filterpy, scipy) at its first
            # run, once in its life: warm it up outside the clock
            ah.monte_carlo(sc, runs=4 * workers, progress=False, cluster=address, chunk=1)
            for chunk in (int(c) for c in args.chunks.split(",")):
                timed(f"Dask, {workers} worker(s), chunk {chunk}", cluster=address, chunk=chunk)
        finally:
            stop(procs)
    one = min(v for k, v in walls.items() if k.startswith("Dask, 1 worker"))
    two = min(v for k, v in walls.items() if k.startswith("Dask, 2 worker"))
    print(f"\nDask overhead per run (best 1-worker chunk against 1 local process): "
          f"{(one - walls['local, 1 process']) / args.runs * 1e3:.1f} ms")
    print(f"2 Dask workers / 2 local processes (best chunk): "
          f"{two / walls['local, 2 processes']:.2f}")


if __name__ == "__main__":
    main()
