"""Studies beyond one machine: a real dask.distributed scheduler and workers."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
import time
from pathlib import Path

import pytest

from auvhunt.fleet.launcher import free_port
from tests.conftest import ROOT, STATIC
from tests.dask_cluster import Cluster

pytestmark = pytest.mark.process
STUDY = ["sweep", str(STATIC), "--vary", "channel.loss_probability=0,0.3", "--runs", "40",
         "--no-progress"]


def table(out: Path) -> list[tuple]:
    """runs.csv's rows without the wall-clock column, sorted."""
    return sorted(tuple((k, v) for k, v in r.items() if k != "compute_time_s")
                  for r in csv.DictReader((out / "runs.csv").open()))


def rows_in(out: Path) -> int:
    try:
        return max(0, len((out / "runs.csv").read_text().splitlines()) - 1)
    except OSError:
        return 0


def alive(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except FileNotFoundError:
        return False


def auvhunt(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "auvhunt", *args], cwd=ROOT,
                          capture_output=True, text=True, timeout=600)


def test_a_sweep_on_dask_equals_the_local_one_and_survives_a_lost_worker(
        tmp_path: Path) -> None:
    local = tmp_path / "local"
    assert auvhunt(*STUDY, "--out", str(local)).returncode == 0
    with Cluster(tmp_path) as cluster:
        pids = [p.pid for p in cluster.procs]
        on_dask = tmp_path / "dask"
        r = auvhunt(*STUDY, "--out", str(on_dask), "--cluster", cluster.address)
        assert r.returncode == 0, r.stderr
        assert table(on_dask) == table(local)
        ran = json.loads((on_dask / "study.json").read_text())["history"][-1]
        assert ran["cluster"] == cluster.address and ran["jobs"] is None  # no local pool
        # one worker killed mid-study: Dask runs its share again on the other
        cut = tmp_path / "cut"
        p = subprocess.Popen([sys.executable, "-m", "auvhunt", *STUDY, "--out", str(cut),
                              "--cluster", cluster.address], cwd=ROOT,
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        try:
            deadline = time.monotonic() + 120
            while rows_in(cut) < 10 and time.monotonic() < deadline and p.poll() is None:
                time.sleep(0.02)
            assert p.poll() is None, "the study ended before a worker could be killed"
            cluster.kill(cluster.workers[0])
            _, err = p.communicate(timeout=300)
        finally:
            if p.poll() is None:
                p.kill()
                p.communicate()
        assert p.returncode == 0, err
        assert table(cut) == table(local)
    assert not any(alive(pid) for pid in pids)
    leftovers = subprocess.run(["pgrep", "-f", cluster.address], capture_output=True,
                               text=True)
    assert leftovers.stdout.strip() == ""


def test_a_cluster_address_that_answers_nothing_is_one_line(tmp_path: Path) -> None:
    r = auvhunt(*STUDY[:-3], "--runs", "2", "--no-progress", "--out", str(tmp_path / "x"),
                "--cluster", f"tcp://127.0.0.1:{free_port()}")
    assert r.returncode != 0 and "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1, r.stderr
    bad = auvhunt(*STUDY[:-3], "--runs", "2", "--cluster", "localhost")
    assert bad.returncode == 2 and "tcp://HOST:8786" in bad.stderr
