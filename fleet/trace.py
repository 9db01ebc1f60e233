"""Wall-clock marks along a node's tick, for ``benchmarks/tick_trace.py``.

With ``AUVHUNT_TRACE=DIR`` in its environment, each process of a fleet
keeps (mark, tick, ``time.monotonic()``) for every ``mark`` it passes and
writes them to ``DIR/PID.json`` as it exits; the clock is the machine's
one monotonic clock, so the marks of all the processes of one host line
up. Without it (the default) a mark is one test of a module global.
Nothing is decided on a mark.
"""

from __future__ import annotations

import atexit
import json
import os
import time
from pathlib import Path

TRACE_ENV = "AUVHUNT_TRACE"
_FOLDER = os.environ.get(TRACE_ENV)
_MARKS: list[tuple[str, int, float]] = []


def mark(name: str, tick: int = -1) -> None:
    """Note that this process passed ``name`` (of ``tick``, -1: not known here)."""
    if _FOLDER:
        _MARKS.append((name, tick, time.monotonic()))


def _write() -> None:
    if _FOLDER:
        Path(_FOLDER, f"{os.getpid()}.json").write_text(json.dumps(_MARKS))


atexit.register(_write)
