"""A real dask.distributed scheduler and two workers on loopback, for the
tests that run studies on a cluster."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

from auvhunt.fleet.launcher import free_port
from tests.conftest import ROOT


class Cluster:
    """A scheduler and two one-thread workers on loopback, each in a process
    group of its own, all ended (SIGKILL) on exit."""

    def __init__(self, tmp: Path, python: str = sys.executable) -> None:
        port = free_port()
        dask = [python, "-m", "dask"]
        self.address = f"tcp://127.0.0.1:{port}"
        self.procs: list[subprocess.Popen] = []
        self._start([*dask, "scheduler", "--host", "127.0.0.1", "--port", str(port),
                     "--no-dashboard"], tmp / "scheduler.log")
        self.workers = [self._start([*dask, "worker", self.address, "--nworkers", "1",
                                     "--nthreads", "1", "--host", "127.0.0.1",
                                     "--no-dashboard"], tmp / f"worker{i}.log")
                        for i in range(2)]
        from distributed import Client

        with Client(self.address, timeout="30s") as client:
            client.wait_for_workers(2, timeout=60)

    def _start(self, cmd: list[str], log: Path) -> subprocess.Popen:
        with open(log, "wb") as fh:
            p = subprocess.Popen(cmd, stdout=fh, stderr=subprocess.STDOUT, cwd=ROOT,
                                 start_new_session=True)
        self.procs.append(p)
        return p

    def kill(self, p: subprocess.Popen) -> None:
        try:
            os.killpg(p.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        p.wait(timeout=10)

    def __enter__(self) -> Cluster:
        return self

    def __exit__(self, *exc: object) -> None:
        for p in self.procs:
            self.kill(p)
