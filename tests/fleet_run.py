"""Launches for the tests of the distributed runtime: a fleet started as a
user starts it (``auvhunt launch``), waited for with a bound, and every node
it started killed at the end, pass or fail."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from auvhunt.engine.record import Record
from tests.conftest import ROOT

ACOUSTIC = ROOT / "scenarios" / "acoustic_static.toml"
REALTIME = ("run.clock=realtime", "run.realtime_factor=10")  # 100 ms per tick


def alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().split()[2] != "Z"
    except OSError:
        return False


def start(scenario: Path, out: Path, *extra: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "auvhunt", "launch", str(scenario),
                             "--out", str(out), *extra], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def wait_for(cond, timeout_s: float, what: str):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        v = cond()
        if v:
            return v
        time.sleep(0.05)
    raise AssertionError(f"timed out waiting for {what}")


def nodes_of(out: Path) -> dict[str, int]:
    p = out / "nodes.json"
    return json.loads(p.read_text())["nodes"] if p.exists() else {}


def ticks_written(out: Path) -> int:
    try:
        return len(Record.read(out / "record.msgpack").ticks)
    except (OSError, ValueError):
        return 0


def finish(proc: subprocess.Popen, out: Path, timeout_s: float = 120) -> tuple[int, str, str]:
    try:
        so, se = proc.communicate(timeout=timeout_s)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
        for pid in nodes_of(out).values():
            if alive(pid):
                os.kill(pid, signal.SIGKILL)
    return proc.returncode, so, se



def bus_counts(mcap_path: Path) -> dict[str, int]:
    """Messages per topic of a ``--record-bus`` file."""
    from mcap.reader import make_reader

    counts: dict[str, int] = {}
    with open(mcap_path, "rb") as fh:
        for _schema, channel, _message in make_reader(fh).iter_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
    return counts

