"""The runs launched on this host: one small file per live launch, so that
``auvhunt status`` can list them and ``auvhunt stop RUN_ID`` can end one."""

from __future__ import annotations

import json
import os
import signal
import tempfile
import time
from pathlib import Path
from typing import NotRequired, TypedDict

from auvhunt.engine.files import write_text_atomic

RUNS_DIR_ENV = "AUVHUNT_RUNS_DIR"  # where the files go (default: per user, under the run dir)


class LiveRun(TypedDict):
    """A launch noted on this host (its file), with what ``live_runs`` and
    ``stop`` add."""

    run_id: str
    launcher_pid: int
    out: str           # its output folder
    scenario: str      # the scenario file
    started: float     # s since the epoch
    nodes: dict[str, int]  # node label -> pid
    nodes_alive: NotRequired[int]
    stopped: NotRequired[bool]


def runs_dir() -> Path:
    """This user's folder of live launches."""
    if os.environ.get(RUNS_DIR_ENV):
        return Path(os.environ[RUNS_DIR_ENV])
    base = os.environ.get("XDG_RUNTIME_DIR") or tempfile.gettempdir()
    return Path(base) / f"auvhunt-{os.getuid()}" / "runs"


def alive(pid: int) -> bool:
    """Whether process ``pid`` exists and has not ended (a zombie has)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except (FileNotFoundError, ProcessLookupError, PermissionError):
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


def register(run_id: str, out: Path, scenario: str, nodes: dict[str, int]) -> Path:
    """Note this launch (the calling process is its launcher); the file's path."""
    folder = runs_dir()
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{run_id}.json"
    run: LiveRun = {"run_id": run_id, "launcher_pid": os.getpid(), "out": str(out.resolve()),
                    "scenario": scenario, "started": time.time(), "nodes": nodes}
    write_text_atomic(path, json.dumps(run) + "\n")
    return path


def live_runs() -> list[LiveRun]:
    """Every launch noted here whose launcher still runs, with how many of
    its nodes do (``nodes_alive``); the files of ended ones are removed."""
    out = []
    folder = runs_dir()
    for path in sorted(folder.glob("*.json")) if folder.is_dir() else []:
        try:
            run: LiveRun = json.loads(path.read_text())
        except (OSError, ValueError):
            continue
        if not alive(int(run["launcher_pid"])):
            path.unlink(missing_ok=True)  # a launcher that died without its goodbye
            continue
        run["nodes_alive"] = sum(alive(int(p)) for p in run["nodes"].values())
        out.append(run)
    return out


def stop(run_id: str, timeout_s: float = 15.0) -> LiveRun | None:
    """End the launch ``run_id`` as Ctrl-C would (SIGTERM to its launcher:
    it stops every node and keeps the record and the metrics so far); wait
    up to ``timeout_s`` for it. The run, or None when no live launch has
    that id."""
    run = next((r for r in live_runs() if r["run_id"] == run_id), None)
    if run is None:
        return None
    pid = int(run["launcher_pid"])
    os.kill(pid, signal.SIGTERM)
    deadline = time.monotonic() + timeout_s
    while alive(pid) and time.monotonic() < deadline:
        time.sleep(0.05)
    run["stopped"] = not alive(pid)
    return run
