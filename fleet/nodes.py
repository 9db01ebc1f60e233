"""One node of a fleet, by role: what ``auvhunt node`` runs in each process."""

from __future__ import annotations

import dataclasses
import os
import signal
from collections.abc import Callable
from pathlib import Path

from auvhunt.engine.process import die_with
from auvhunt.fleet.bus import NodeError, NodeOptions, say
from auvhunt.fleet.keys import CPU_ENV, LAUNCHER_PID_ENV, PROFILE_ENV
from auvhunt.fleet.names import NodeName
from auvhunt.scenarios.generate import realise
from auvhunt.scenarios.schema import Scenario, ScenarioError


def node_options(sc: Scenario, opts: NodeOptions) -> NodeOptions:
    """``opts`` as the scenario needs them: under the real-time clock silence
    between ticks is the clock, not a stall."""
    if sc.run.clock != "realtime":
        return opts
    period_s = sc.run.dt_s / sc.run.realtime_factor
    return dataclasses.replace(opts, stall_timeout_s=max(opts.stall_timeout_s, 3.0 * period_s))


def run_node(role: str, sc: Scenario, opts: NodeOptions, index: int = 0,
             record: Path | None = None, viewer_at: tuple[str, int] = ("127.0.0.1", 8765),
             last: int | None = None, hub: bool = False) -> int:
    """Run one node to its end; exit code 0, or 1 with a one-line reason on
    stderr (``auvhunt node ROLE I: error: ...``) when it cannot go on. An agent
    node with ``last`` hosts the agents ``index`` .. ``last``; a world node
    with ``hub`` also the channel and the recorder (fleet/hub.py)."""
    opts = node_options(sc, opts)
    cpu = os.environ.get(CPU_ENV)
    if cpu:  # this thread, before the session opens: the Zenoh threads it starts follow
        os.sched_setaffinity(0, {int(cpu)})
        say(role, index, "info", "runs on CPU "
            + ",".join(map(str, sorted(os.sched_getaffinity(0)))))
    launcher = os.environ.get(LAUNCHER_PID_ENV)
    if launcher and launcher.isdigit():  # started by `auvhunt launch`: end with it
        die_with(int(launcher), signal.SIGTERM)
    folder = os.environ.get(PROFILE_ENV)
    if folder:
        return _profiled(Path(folder), NodeName(role, index),
                         lambda: _run_role(role, sc, opts, index, record, viewer_at, last,
                                           hub))
    return _run_role(role, sc, opts, index, record, viewer_at, last, hub)


def _run_role(role: str, sc: Scenario, opts: NodeOptions, index: int, record: Path | None,
              viewer_at: tuple[str, int], last: int | None, hub: bool) -> int:
    try:
        sc = realise(sc)  # every node draws the seed's world alike
        path = record or Path(f"out/{sc.run.name}/{opts.run_id}/record.msgpack")
        if role == "world":
            from auvhunt.fleet import world_node
            return world_node.main(sc, opts, path if hub else None)
        if role == "channel":
            from auvhunt.fleet import channel_node
            return channel_node.main(sc, opts)
        if role == "recorder":
            from auvhunt.fleet import recorder_node
            return recorder_node.main(sc, opts, path)
        if role == "viewer":
            from auvhunt.fleet import viewer_node
            return viewer_node.main(sc, opts, *viewer_at)
        from auvhunt.fleet import agent_node
        return agent_node.main(sc, opts, index, last)
    except (NodeError, ScenarioError) as exc:
        say(role, index, "error", str(exc))
        return 1


def _profiled(folder: Path, name: NodeName, run: Callable[[], int]) -> int:
    """``run`` under cProfile (``AUVHUNT_PROFILE=DIR``,
    benchmarks/fleet_profile.py): its profile in DIR/NAME.prof, and in
    DIR/NAME.json the process's CPU seconds since the process started (user,
    system: every thread, Zenoh's too; imports included) and the wall
    seconds from the start of the role to its end."""
    import cProfile
    import json
    import resource
    import time

    folder.mkdir(parents=True, exist_ok=True)
    stem = name.log_file.removesuffix(".log")
    prof = cProfile.Profile()
    t0 = time.monotonic()
    prof.enable()
    try:
        return run()
    finally:
        prof.disable()
        use = resource.getrusage(resource.RUSAGE_SELF)
        prof.dump_stats(folder / f"{stem}.prof")
        (folder / f"{stem}.json").write_text(json.dumps({
            "node": name.label, "user_s": use.ru_utime, "system_s": use.ru_stime,
            "wall_s": time.monotonic() - t0, "voluntary_switches": use.ru_nvcsw,
            "involuntary_switches": use.ru_nivcsw}))
