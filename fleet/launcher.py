"""``auvhunt launch``: start every node as its own OS process, run, collect.

The world listens on a free loopback port; every other node connects to it
(Zenoh peer mode, multicast scouting off, no router). With ``--nodes`` it
starts one machine's part of a fleet spread over several (docs/distributed.md).
The nodes and their pids are written to ``DIR/nodes.json`` as soon as they
start. Ctrl-C or SIGTERM stops every node within a few seconds; the record
written so far stays readable. Nothing is left running, whatever happens.
"""

from __future__ import annotations

import contextlib
import json
import os
import secrets
import signal
import subprocess
import sys
import time
import uuid
from collections.abc import Callable
from contextlib import AbstractContextManager
from dataclasses import dataclass, field
from pathlib import Path
from types import FrameType
from typing import TYPE_CHECKING

from auvhunt.engine.files import write_text_atomic
from auvhunt.fleet.bustap import WAIT_ENV, tap_for
from auvhunt.fleet.endpoints import (
    default_listen,
    free_port,
    interface_addresses,
    parse_endpoint,
)
from auvhunt.fleet.keys import CPU_ENV, LAUNCHER_PID_ENV, RUN_KEY_ENV
from auvhunt.fleet.log import stamp
from auvhunt.fleet.names import NodeName, agent_groups, all_nodes_of, placed
from auvhunt.fleet.runs import register
from auvhunt.messages import Event
from auvhunt.scenarios.registry import PACKAGES_ENV, packages_text
from auvhunt.scenarios.schema import Scenario, to_dict

if TYPE_CHECKING:
    from auvhunt.fleet.bus import NodeOptions
    from auvhunt.fleet.bustap import BusTap
    from auvhunt.fleet.faults import FaultRunner


@dataclass
class Node:
    role: str
    index: int
    proc: subprocess.Popen[bytes]
    last: int | None = None  # a process of the agents index .. last
    hub: bool = False  # a world with the channel and the recorder (fleet/hub.py)

    @property
    def node(self) -> NodeName:
        return NodeName(self.role, self.index)

    @property
    def name(self) -> str:
        return self.node.label if self.last is None else f"agents {self.index}-{self.last}"

    @property
    def labels(self) -> list[str]:
        """The nodes this process runs ("agent 0" .. "agent 3" for a group)."""
        if self.hub:
            return [self.node.label, "channel", "recorder"]
        if self.last is None:
            return [self.node.label]
        return [NodeName("agent", i).label for i in range(self.index, self.last + 1)]


ZENOH_RUNTIME_SMALL = ("(app: (worker_threads: 1), acc: (worker_threads: 1), "
                       "tx: (worker_threads: 1), rx: (worker_threads: 1), "
                       "net: (worker_threads: 1))")


class LaunchError(RuntimeError):
    """The fleet did not run to the end (a node failed or was missing)."""


def node_command(role: str, index: int, scenario_path: Path, run_id: str,
                 connect: list[str], listen: list[str], record: Path | None,
                 start_timeout_s: float, zenoh_args: list[str] | None = None,
                 last: int | None = None, hub: bool = False) -> list[str]:
    ids = str(index) if last is None else f"{index}-{last}"
    cmd = [sys.executable, "-m", "auvhunt", "node", role, "--id", ids,
           "--scenario", str(scenario_path), "--run-id", run_id,
           "--start-timeout", str(start_timeout_s), *(zenoh_args or [])]
    for e in connect:
        cmd += ["--connect", e]
    for e in listen:
        cmd += ["--listen", e]
    if record is not None:
        cmd += ["--record", str(record)]
    if hub:
        cmd.append("--hub")
    return cmd


def _local(endpoint: str) -> str:
    """The world's listening endpoint as a node on its own machine reaches it."""
    e = parse_endpoint(endpoint)
    host = {"0.0.0.0": "127.0.0.1", "[::]": "[::1]"}.get(e.host, e.host)
    return f"{e.proto}/{host}:{e.port}"


def _expand(endpoint: str) -> list[str]:
    """The endpoints a world listening on ``endpoint`` can be reached at: its
    own address, or every interface's for 0.0.0.0."""
    e = parse_endpoint(endpoint)
    if e.host != "0.0.0.0":
        return [endpoint]
    try:
        return [f"{e.proto}/{a}:{e.port}" for a in interface_addresses()] or [endpoint]
    except (OSError, ImportError):
        return [endpoint]


def write_scenario(sc: Scenario, path: Path) -> None:
    """The scenario as the nodes load it: every value written out (presets and
    derived values included), so a node rebuilds exactly ``sc``."""
    import tomli_w

    path.write_text(tomli_w.dumps(to_dict(sc)), encoding="utf-8")


@dataclass
class Launched:
    """What became of the nodes one launcher started."""

    record: Path                # where the recorder writes (if it ran here)
    nodes: dict[str, int]       # node label -> pid
    world_rc: int | None        # the world's exit code; None: it ran elsewhere
    errors: dict[str, str]      # node label -> its log, for each that failed
    run_id: str
    faults: list[Event] = field(default_factory=list)  # the faults carried out
    fault_errors: list[str] = field(default_factory=list)       # and those that could not be
    bus: BusTap | None = None  # the raw bus recording (--record-bus), closed


def launch(sc: Scenario, out: Path, start_timeout_s: float = 20.0, skip: tuple[str, ...] = (),
           nodes_to_start: list[tuple[str, int]] | None = None, run_id: str | None = None,
           listen: list[str] | None = None, connect: list[str] | None = None,
           zenoh_args: list[str] | None = None, viewer: tuple[str, int] | None = None,
           record_bus: Path | None = None, agents_per_process: int = 1,
           hub: bool = False, pin_cores: bool = False,
           on_start: Callable[[str, dict[str, int]], None] | None = None) -> Launched:
    """Run the fleet, or this machine's part of it; what became of its nodes.

    The whole fleet (the default) meets on a free loopback port. A part
    (``nodes_to_start``, for a fleet spread over machines) needs the run id
    every machine shares; the part with the world listens on ``listen``, a
    part without it connects to ``connect``, and its nodes listen on every
    interface once the fleet spans machines. ``zenoh_args`` go to every
    node started; ``skip`` names nodes not to start ("agent 3"), for tests
    of a missing one. The nodes load ``sc`` from ``out/scenario.toml``.
    ``record_bus``, ``agents_per_process``, ``hub``, ``pin_cores`` (CPUs by
    ``placed``) and ``on_start(run id, node -> pid)`` as for ``ah.launch``."""
    out.mkdir(parents=True, exist_ok=True)
    write_scenario(sc, out / "scenario.toml")
    specs = nodes_to_start or all_nodes_of(sc.fleet.count)
    local = specs == all_nodes_of(sc.fleet.count) and not connect  # every node here
    whole = local and not listen  # ... and on loopback only
    run_id = run_id or f"{sc.run.name}-{sc.run.seed}-{uuid.uuid4().hex[:8]}"
    has_world = ("world", 0) in specs
    if hub:  # in the world's process
        specs = [sp for sp in specs if sp[0] not in ("channel", "recorder")]
    meet = _meeting(has_world, listen, connect, "--secure" in (zenoh_args or []))
    env = _node_env(whole, local)
    if record_bus is not None and has_world:  # the world waits for the bus tap
        env[WAIT_ENV] = "1"
    stopping: dict[str, int | None] = {"signal": None}

    def on_signal(signum: int, _frame: FrameType | None) -> None:
        stopping["signal"] = signum

    # Ctrl-C, a kill, and the hang-up of the terminal (an ssh session that
    # drops) all stop every node; the nodes also die with this process.
    old = {s: signal.signal(s, on_signal) for s in STOP_SIGNALS}
    if viewer is not None:
        specs = [*specs, ("viewer", 0)]
    nodes: list[Node] = []
    note: Path | None = None  # this launch in the host's list (auvhunt status)
    tap = None if record_bus is None else tap_for(
        record_bus, sc, _launcher_opts(sc, run_id, meet.hub, zenoh_args), agents_per_process, hub)
    try:
        if tap is not None:
            tap.__enter__()
        started = [(role, i, last) for role, i, last in agent_groups(specs, agents_per_process)
                   if NodeName(role, i).label not in skip]
        cpus: list[int | None] = [*placed(len(started))] if pin_cores else [None] * len(started)
        for (role, i, last), cpu in zip(started, cpus, strict=True):
            cmd = _command(role, i, last, out, run_id, meet, start_timeout_s, zenoh_args,
                           viewer, hub)
            nodes.append(_start(NodeName(role, i), cmd, out,
                                env if cpu is None else {**env, CPU_ENV: str(cpu)}, last,
                                hub and role == "world"))
        pids = _write_nodes(out, run_id, meet, nodes, cpus)
        note = register(run_id, out, sc.source, pids)
        if on_start is not None:
            on_start(run_id, pids)
        with _faults(sc, pids, has_world, run_id, meet.hub, zenoh_args) as faults:
            res = _run(sc, out, nodes, pids, has_world, start_timeout_s, stopping,
                       out / "record.msgpack", run_id)
        if faults.events or faults.errors:  # also where no record is made
            (out / "faults.json").write_text(json.dumps(
                {"faults": faults.events, "errors": faults.errors}, indent=2) + "\n")
        res.faults, res.fault_errors, res.bus = faults.events, faults.errors, tap
        return res
    finally:
        _stop_all(nodes, out)
        if tap is not None:
            tap.__exit__(None, None, None)
        if note is not None:
            note.unlink(missing_ok=True)
        for s, h in old.items():
            signal.signal(s, h)


def _write_nodes(out: Path, run_id: str, meet: Meeting, nodes: list[Node],
                 cpus: list[int | None]) -> dict[str, int]:
    """``out/nodes.json``: the run id, where the world listens, each node's
    pid and, when pinned, its CPU (``cpus``, one per process of ``nodes``);
    the pids by node."""
    pids = {label: n.proc.pid for n in nodes for label in n.labels}
    info: dict[str, object] = {
        "run_id": run_id, "endpoint": meet.hub[0],
        "world_listens": [x for e in meet.world_listen for x in _expand(e)], "nodes": pids}
    if any(cpu is not None for cpu in cpus):
        info["cpus"] = {label: cpu for n, cpu in zip(nodes, cpus, strict=True)
                        for label in n.labels}
    write_text_atomic(out / "nodes.json", json.dumps(info, indent=2) + "\n")
    return pids


def _command(role: str, i: int, last: int | None, out: Path, run_id: str, meet: Meeting,
             start_timeout_s: float, zenoh_args: list[str] | None,
             viewer: tuple[str, int] | None, hub: bool) -> list[str]:
    """The command line of one node this launcher starts (a world with the
    ``hub`` writes the record)."""
    central = hub and role == "world"
    cmd = node_command(role, i, out / "scenario.toml", run_id,
                       [] if role == "world" else meet.hub,
                       meet.world_listen if role == "world" else meet.others_listen,
                       out / "record.msgpack" if role == "recorder" or central else None,
                       start_timeout_s, zenoh_args, last, central)
    if role == "viewer" and viewer is not None:
        cmd += ["--host", viewer[0], "--port", str(viewer[1])]
    return cmd


@dataclass(frozen=True)
class Meeting:
    """Where this launcher's nodes meet: the world's listening endpoints (none
    when it runs elsewhere), the endpoints the others connect to (``hub``) and
    where the others listen."""

    world_listen: list[str]
    hub: list[str]
    others_listen: list[str]


def _meeting(has_world: bool, listen: list[str] | None, connect: list[str] | None,
             secure: bool) -> Meeting:
    if has_world:
        world_listen = listen or [f"{'tls' if secure else 'tcp'}/127.0.0.1:{free_port()}"]
        hub = connect or [_local(e) for e in world_listen]
        outward = world_listen
    else:
        if not connect:
            raise ValueError("a part of the fleet without the world needs --connect "
                             "(the world's endpoint)")
        world_listen, hub, outward = [], connect, connect
    return Meeting(world_listen, hub, default_listen(outward, secure))


STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)


def _node_env(whole: bool, local: bool) -> dict[str, str]:
    """The environment of the nodes this launcher starts: ``local`` when it
    starts every node of the run, ``whole`` when they also meet on loopback
    only."""
    env = {**os.environ, "PYTHONUNBUFFERED": "1", LAUNCHER_PID_ENV: str(os.getpid())}
    env.pop(CPU_ENV, None)  # set per node, with pin_cores only
    if plugins := packages_text():  # a node without one names the package to install
        env[PACKAGES_ENV] = plugins
    # One worker per Zenoh runtime pool: a dozen sessions on a 2-core machine
    # otherwise spend the time switching between their thread pools
    # (docs/benchmarks.md). A user's setting wins.
    # A fleet across machines keeps the nodes' own default (auvhunt/fleet/options.py:
    # more receive workers, so a vanished host costs one linger, not one each).
    if whole:
        env.setdefault("ZENOH_RUNTIME", ZENOH_RUNTIME_SMALL)
    if local:
        # the run's key, which signs the world's 'ctl' (fleet/keys.py); the
        # parts of a fleet over machines share the user's, if any
        env.setdefault(RUN_KEY_ENV, secrets.token_hex(16))
    return env


def _start(name: NodeName, cmd: list[str], out: Path, env: dict[str, str],
           last: int | None = None, hub: bool = False) -> Node:
    """One node's process, its stderr and stdout (where Zenoh's own log goes,
    with RUST_LOG) in ``out/logs``."""
    logs = out / "logs"
    logs.mkdir(exist_ok=True)
    log = open(logs / name.log_file, "wb")
    proc = subprocess.Popen(cmd, env=env, start_new_session=True, stdout=log, stderr=log)
    log.close()
    return Node(name.kind, name.index, proc, last, hub)


def _launcher_opts(sc: Scenario, run_id: str, hub: list[str],
                   zenoh_args: list[str] | None) -> NodeOptions:
    """How the launcher's own sessions (faults, the bus recording) join: as
    the ``launcher`` identity, connecting where this launcher's nodes do."""
    from auvhunt.fleet.bus import NodeOptions
    from auvhunt.scenarios.schema import digest

    args = list(zenoh_args or [])
    secure = dict(zip(args[::2], args[1::2], strict=True)).get("--secure")
    opts = NodeOptions(run_id, connect=hub,
                       listen=[f"{'tls' if secure else 'tcp'}/127.0.0.1:0"],
                       secure=secure, fleet_count=sc.fleet.count,
                       scenario_digest=digest(sc), scenario_values=to_dict(sc))
    for flag, value in zip(args[::2], args[1::2], strict=True):
        if flag == "--cfg":
            opts.cfg.append(value)
        elif flag == "--zenoh-config":
            opts.zenoh_config = value
    return opts


def _faults(sc: Scenario, pids: dict[str, int], has_world: bool, run_id: str,
            hub: list[str], zenoh_args: list[str] | None
            ) -> AbstractContextManager[FaultRunner]:
    """The scenario's faults that fall to this launcher, running (a no-op
    without any)."""
    from auvhunt.fleet.faults import FaultRunner

    # with the world here and faults in the scenario, the world waits for
    # the launcher's Zenoh session (even if no fault falls to this machine)
    return FaultRunner(sc, pids, cuts=has_world).running(
        _launcher_opts(sc, run_id, hub, zenoh_args), has_world and bool(sc.faults))


def run_budget_s(sc: Scenario, start_timeout_s: float) -> float:
    """How long a launch waits for its run before it gives up (s): generous,
    as lockstep runs at hundreds of ticks per second, and the real-time
    clock takes dt / factor per tick by design."""
    paced = sc.run.dt_s / sc.run.realtime_factor if sc.run.clock == "realtime" else 0.0
    return start_timeout_s + 60.0 + (2.0 + paced) * sc.run.steps


def _run(sc: Scenario, out: Path, nodes: list[Node], pids: dict[str, int], has_world: bool,
         start_timeout_s: float, stopping: dict[str, int | None], record: Path,
         run_id: str) -> Launched:
    """Wait for the nodes of this launcher to finish; what became of them."""
    world = next((n for n in nodes if n.role == "world"), None)
    budget_s = run_budget_s(sc, start_timeout_s)
    if world is None and not has_world:  # the world runs elsewhere: wait for ours
        _watch(lambda: all(n.proc.poll() is not None for n in nodes), stopping, budget_s)
        errors = {n.name: _why(out, n) for n in nodes if n.proc.returncode != 0}
        return Launched(record, pids, None, errors, run_id)
    _watch(lambda: world is None or world.proc.poll() is not None, stopping, budget_s)
    world_rc = world.proc.returncode if world is not None else 1
    if world_rc == 0:  # the others finish on the world's 'end'
        recorder = next((n for n in nodes if n.role == "recorder"), None)
        if recorder is not None:
            _wait(recorder.proc, 10.0)
        for n in nodes:
            _wait(n.proc, 5.0)
    else:  # the world failed: nobody will tick, stop them now
        _stop_all(nodes, out)
    # the nodes that failed on their own; a node killed by a signal is a cause
    # only when it is the world (the others may be a scripted fault's, or
    # stopped here after the world failed)
    errors = {n.name: _why(out, n) for n in nodes
              if n.proc.returncode is not None
              and (n.proc.returncode > 0 or (n is world and n.proc.returncode < 0))}
    return Launched(record, pids, world_rc, errors, run_id)


def _watch(done: Callable[[], bool], stopping: dict[str, int | None],
           budget_s: float) -> None:
    """Poll until ``done()``; a signal to the launcher or the budget ends it."""
    deadline = time.monotonic() + budget_s
    while not done():
        if stopping["signal"] is not None:
            raise KeyboardInterrupt
        if time.monotonic() > deadline:
            raise LaunchError("the run did not finish in time")
        time.sleep(0.05)


def _wait(proc: subprocess.Popen[bytes], timeout_s: float) -> None:
    try:
        proc.wait(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        pass


def _why(out: Path, node: Node) -> str:
    """Why a node ended badly, in one line: the signal that killed it, or the
    last warning or error of its log (not the info lines around it)."""
    rc = node.proc.returncode
    if rc is not None and rc < 0:
        try:
            name = signal.Signals(-rc).name
        except ValueError:
            name = "an unknown signal"
        return f"killed by signal {-rc} ({name})"
    try:
        lines = (out / "logs" / node.node.log_file).read_text(errors="replace").splitlines()
    except OSError:
        return ""
    # its own lines first: a secure node's log also holds Zenoh's
    said = [line for line in lines if line.strip() and ": info: " not in line]
    own = [line for line in said if " auvhunt node " in line]
    return (own or said)[-1].strip() if said else (lines[-1].strip() if lines else "")


def _stop_all(nodes: list[Node], out: Path, grace_s: float = 3.0) -> None:
    """SIGTERM every node still running, then SIGKILL what is left after
    grace_s; each stopped node's log ends with a line saying so."""
    live = [n for n in nodes if n.proc.poll() is None]
    for n in live:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(n.proc.pid, signal.SIGTERM)
    deadline = time.monotonic() + grace_s
    for n in live:
        _wait(n.proc, max(0.0, deadline - time.monotonic()))
    killed = set()
    for n in nodes:
        if n.proc.poll() is None:
            killed.add(n.name)
            with contextlib.suppress(ProcessLookupError):
                os.killpg(n.proc.pid, signal.SIGKILL)
            _wait(n.proc, 2.0)
    for n in live:
        how = f"SIGTERM, then SIGKILL after {grace_s:g} s" if n.name in killed else "SIGTERM"
        with contextlib.suppress(OSError), open(out / "logs" / n.node.log_file, "a") as fh:
            fh.write(f"{stamp()} auvhunt launch: stopped {n.name} ({how}) as the launch "
                     "ended (the launch's own output says why)\n")
