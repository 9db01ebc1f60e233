"""Benchmark: runs per second of a study on the local pool and on Dask.

A 200-run acoustic study (scenarios/acoustic_static.toml, HAP-IAPF) on the
local process pool (1 and 2 processes) and on a dask.distributed scheduler
with 1 and 2 one-thread workers on loopback (started warm: a worker's
imports are paid once in its life), local and Dask alternating in rounds so
that the machine's swings hit both; the ratio Dask / local per round.
Prints figures only.
Usage: python benchmarks/studies.py [--runs N] [--chunk 8] [--rounds 2]
"""

from __future__ import annotations

import argparse
import os
import signal
import statistics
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
    ap.add_argument("--chunk", type=int, default=8, help="runs per Dask work unit")
    ap.add_argument("--rounds", type=int, default=2, help="alternating rounds per pair")
    args = ap.parse_args()
    sc = ah.load(ROOT / "scenarios" / "acoustic_static.toml")
    ah.run(sc)  # imports and caches warm, outside the clock

    def timed(**kw: object) -> float:
        t0 = time.perf_counter()
        ah.monte_carlo(sc, runs=args.runs, progress=False, **kw)  # type: ignore[arg-type]
        return time.perf_counter() - t0

    print("| pair | round | local s | Dask s | Dask / local | local runs/s | Dask runs/s |")
    print("|---|---|---|---|---|---|---|")
    ratios: dict[int, list[float]] = {}
    extra: dict[int, list[float]] = {}  # Dask's wall time beyond local, per run (s)
    for workers in (1, 2):
        address, procs = cluster(workers)
        try:
            # a worker imports the model (and filterpy, scipy) at its first
            # run, once in its life: warm it up outside the clock
            ah.monte_carlo(sc, runs=4 * workers, progress=False, cluster=address, chunk=1)
            for r in range(args.rounds):  # alternating: the machine's phase hits both
                local = timed(jobs=workers)
                dask = timed(cluster=address, chunk=args.chunk)
                ratios.setdefault(workers, []).append(dask / local)
                extra.setdefault(workers, []).append((dask - local) / args.runs)
                print(f"| {workers} local process(es) vs {workers} Dask worker(s) | {r + 1} "
                      f"| {local:.2f} | {dask:.2f} | {dask / local:.2f} "
                      f"| {args.runs / local:.1f} | {args.runs / dask:.1f} |", flush=True)
        finally:
            stop(procs)
    for workers, rs in ratios.items():
        print(f"\n{workers} worker(s): Dask / local, median of {len(rs)} rounds: "
              f"{statistics.median(rs):.2f}; Dask's overhead per run (median): "
              f"{statistics.median(extra[workers]) * 1e3:+.1f} ms")


if __name__ == "__main__":
    main()
