"""The distributed fleet: launch it (or this machine's part), make its
certificates, list and stop the launches of this host (how a launch ends:
``outcome``)."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from auvhunt.api.base import ArgumentError, FleetError, file_in_the_way, with_seed
from auvhunt.api.episodes import ASIDE, RUN_FILES, check_run_out, take_back
from auvhunt.api.nodes import OpenWarning, check_hub, check_part, records_here, warn_if_open
from auvhunt.api.outcome import (
    Fleet,
    IntegrityWarning,
    ended,
    interrupted,
    kept_clause,
    make_room,
)
from auvhunt.scenarios.schema import Scenario

if TYPE_CHECKING:
    from auvhunt.fleet.runs import LiveRun

__all__ = ["Fleet", "IntegrityWarning", "certs", "launch", "revoke", "status", "stop",
           "viewer_at"]


def viewer_at(viewer: int | str | None) -> tuple[str, int] | None:
    """``--viewer``: a port or "HOST:PORT" -> (host, port); ArgumentError
    naming it if it is neither. A host beyond loopback is warned about: the
    viewer's WebSocket has no access control."""
    if viewer is None:
        return None
    host, _, port = str(viewer).rpartition(":")
    host = host.strip("[]") or "127.0.0.1"
    try:
        number = int(port)
    except ValueError:
        number = -1
    if not 0 < number < 65536 or not host:
        raise ArgumentError(f"--viewer {viewer!r}: expected a port or HOST:PORT "
                            "(e.g. 8765 or 0.0.0.0:8765)")
    if host not in ("127.0.0.1", "localhost", "::1"):
        import warnings

        warnings.warn(OpenWarning(f"the viewer serves ws://{host}:{number} without access "
                                  "control: any host that reaches it watches the run"),
                      stacklevel=3)
    return host, number


def certs(sc: Scenario, folder: str | Path, days: float = 365.0,
          force: bool = False, add: bool = False) -> list[str]:
    """Make a fleet CA and a certificate and key per node of ``sc``'s fleet in
    ``folder``, for secure mode (``launch(..., secure=folder)``); returns the
    node names (the certificates' common names). A folder that holds a CA
    already is refused unless ``force``: certificates made now would not be
    trusted by nodes that hold the old one. ``add``: the CA there signs
    certificates for the nodes of ``sc`` that have none (a larger fleet),
    and only those names are returned."""
    from auvhunt.fleet.secure import SecureError, make_certs

    folder = Path(folder)
    if not days > 0:
        raise ArgumentError(f"--days: must be above 0, got {days:g}")
    if add and force:
        raise ArgumentError("--add and --force: give one (--force makes a new CA)")
    if add:
        try:
            return make_certs(folder, sc.fleet.count, days, add=True)
        except SecureError as exc:
            raise ArgumentError(str(exc)) from None
    if (folder / "ca.pem").exists() and not force:
        raise ArgumentError(f"{folder}: holds a fleet CA already (ca.pem); certificates made "
                            "now would not be trusted by nodes that hold the old one. Give "
                            "--add (add=True) for the nodes without one, signed by that CA, "
                            "or --force for a new CA and new certificates for every node")
    return make_certs(folder, sc.fleet.count, days)


def revoke(folder: str | Path, name: str, days: float = 365.0) -> str:
    """Revoke node ``name``'s certificate in the ``certs`` folder ``folder``
    (stolen, lost, or on a host no longer trusted): a new key pair under a
    new common name, recorded in ``folder/names.json``; returns that name.
    The old certificate can then put, read and declare nothing in any session
    that carries the new ``names.json``. Needs ``ca.key``."""
    from auvhunt.fleet.secure import SecureError
    from auvhunt.fleet.secure import revoke as revoke_cert

    if not days > 0:
        raise ArgumentError(f"--days: must be above 0, got {days:g}")
    try:
        return revoke_cert(Path(folder), name, days)
    except SecureError as exc:
        raise ArgumentError(str(exc)) from None


def _secure_args(sc: Scenario, secure: Path, part: list[tuple[str, int]] | None,
                 extra: list[str], start_timeout_s: float) -> list[str]:
    """``--secure DIR`` for the nodes, once every certificate this launch
    needs (its nodes', and ``extra`` names) is valid until the run can end."""
    from auvhunt.fleet.launcher import all_nodes_of, run_budget_s
    from auvhunt.fleet.secure import SecureError, check_identity, identity

    try:
        names = [identity(role, i) for role, i in part or all_nodes_of(sc.fleet.count)]
        for name in [*names, *extra]:
            check_identity(secure, name, run_budget_s(sc, start_timeout_s))
    except SecureError as exc:
        raise ArgumentError(str(exc)) from None
    return ["--secure", str(secure.resolve())]


def _check_grouping(sc: Scenario, per_process: int, secure: str | Path | None) -> None:
    """``--agents-per-process``: a count of 1 or more; above 1, plain mode
    (each agent's certificate is its own) and no scripted fault on an agent
    (it would hit every agent of its process)."""
    what = f"--agents-per-process {per_process!r}"
    if isinstance(per_process, bool) or not isinstance(per_process, int) or per_process < 1:
        raise ArgumentError(f"{what}: give a whole number, 1 or more")
    if per_process == 1:
        return
    if secure is not None:
        raise ArgumentError(f"{what}: in secure mode each agent runs in a process of its "
                            "own (its own certificate); leave it out with --secure")
    hit = [f"faults[{i}] ({f.kind} of {', '.join(names)})" for i, f in enumerate(sc.faults)
           if (names := [n for n in (f.node, *f.nodes) if n.startswith("agent")])]
    if hit:
        raise ArgumentError(f"{what}: {', '.join(hit)} would hit every agent of its "
                            "process; leave it out for scenarios with faults on agents")


def _check_bus_path(record_bus: str | Path, force: bool, out: Path) -> None:
    """``--record-bus``: a file (made, with its folder, like --out's), not
    one already there unless ``force``, and none of the files the launch
    writes or clears in ``out``."""
    if not str(record_bus).strip() or Path(record_bus).is_dir() or str(record_bus).endswith("/"):
        raise ArgumentError(f"--record-bus {str(record_bus)!r}: needs a file name (an .mcap "
                            "file to write), not a folder")
    bus, folder = Path(record_bus).resolve(), out.resolve()
    if bus.is_relative_to(folder):
        first = bus.relative_to(folder).parts[0]
        if first in (*RUN_FILES, ASIDE, ASIDE + ".part"):
            raise ArgumentError(
                f"--record-bus {record_bus}: {out / first} is the launch's own (it writes "
                f"or clears it in --out {out}); give another name, e.g. {out / 'bus.mcap'}")
    if Path(record_bus).exists() and not force:
        raise ArgumentError(f"--record-bus {record_bus}: the file is already there; give "
                            "another name, or --force to replace it")
    if (found := file_in_the_way(Path(record_bus).parent)) is not None:
        raise ArgumentError(f"--record-bus {record_bus}: {found} is a file, not a folder; "
                            "give a file name in a folder")
    Path(record_bus).parent.mkdir(parents=True, exist_ok=True)


def _check_launch(sc: Scenario, part: list[tuple[str, int]] | None, start_timeout_s: float,
                  secure: str | Path | None, listen: Sequence[str], agents_per_process: int,
                  hub: bool) -> None:
    """The launch's options that need no file: ArgumentError for a bad one;
    plain Zenoh listening beyond loopback is an OpenWarning."""
    from auvhunt.fleet.options import OptionError, check_start_timeout

    try:
        check_start_timeout(start_timeout_s)
    except OptionError as exc:
        raise ArgumentError(str(exc)) from None
    _check_grouping(sc, agents_per_process, secure)
    check_hub(sc, part, secure, hub)
    _check_plugins_installed(sc)
    if secure is None:
        warn_if_open(listen)


def _check_plugins_installed(sc: Scenario) -> None:
    """A plugin the nodes must find: one registered in this process only
    (``ah.register_controller``) is in no node's, which load it by its
    package's entry point."""
    from auvhunt.scenarios.registry import REGISTRY, setting_key

    for kind, chosen in (("controller", sc.fleet.controller),
                         ("estimator", sc.fleet.estimator), ("channel", sc.channel.model)):
        plugin = REGISTRY.get(kind, chosen)
        if not plugin.builtin and plugin.package is None:
            raise ArgumentError(f"{setting_key(kind)} = {chosen!r}: registered in this process "
                                "only; a launched node finds a plugin through an installed "
                                f"package's entry point (group auvhunt.{kind}s, "
                                "docs/plugins.md)")


def launch(sc: Scenario, seed: int | None = None, out: str | Path | None = None,
           nodes: str | None = None, run_id: str | None = None,
           listen: Sequence[str] = (), connect: Sequence[str] = (),
           zenoh_args: Sequence[str] = (), start_timeout_s: float = 20.0,
           secure: str | Path | None = None, viewer: int | str | None = None,
           record_bus: str | Path | None = None, force: bool = False,
           agents_per_process: int = 1, hub: bool = False, pin_cores: bool = False,
           on_start: Callable[[str, dict[str, int]], None] | None = None) -> Fleet:
    """Run one episode as a fleet of OS processes over Zenoh (lockstep or
    real time, as ``run.clock`` says) and wait for its end; no process is
    left behind, whatever happens (docs/api.md, docs/distributed.md).

    ``out`` (default ``out/NAME/launch-seedN``) gets the record, the node
    logs, ``nodes.json``, ``scenario.toml``, ``metrics.json`` and
    ``trajectory.png``. ``nodes``: this machine's part of a fleet spread
    over machines ("world,channel,recorder,agents:0-3"), with the shared
    ``run_id`` and ``listen`` (the world's part) or ``connect``. FleetError
    if the fleet did not run to the end, ArgumentError for a bad part, an
    ``out`` of another run or a ``record_bus`` file there (unless
    ``force``). ``secure``: a folder of ``certs`` (mutual TLS, access
    rules). ``viewer``: a port or "HOST:PORT" for Foxglove. ``record_bus``:
    an .mcap of every sample reaching this host (``Fleet.bus`` sums it up).
    ``agents_per_process`` K: up to K agents per process and session;
    ``hub``: the channel and the recorder in the world's process (plain
    mode, no scripted fault on those nodes); ``pin_cores``: each process on
    one CPU, in turn; ``on_start(run_id, {node: pid})`` once all started."""
    from auvhunt.fleet.launcher import LaunchError
    from auvhunt.fleet.launcher import launch as start_fleet

    sc = with_seed(sc, seed, None)
    folder = Path(out) if out else Path(f"out/{sc.run.name}/launch-seed{sc.run.seed}")
    part = check_part(sc, nodes, run_id, listen, connect)
    # before the run: nothing held is lost, unless force replaces another run
    check_run_out(folder, sc, force, launch=True)
    _check_launch(sc, part, start_timeout_s, secure, listen, agents_per_process, hub)
    zargs = list(zenoh_args)
    if secure is not None:
        extra = ["launcher"] * (bool(sc.faults) or record_bus is not None) + [
            "viewer"] * (viewer is not None)
        zargs += _secure_args(sc, Path(secure), part, extra, start_timeout_s)
    if record_bus is not None:
        _check_bus_path(record_bus, force, folder)
    make_room(folder, records_here(part, hub))
    try:
        res = start_fleet(sc, folder, start_timeout_s, nodes_to_start=part, run_id=run_id,
                          listen=list(listen), connect=list(connect),
                          zenoh_args=zargs, viewer=viewer_at(viewer),
                          record_bus=None if record_bus is None else Path(record_bus),
                          agents_per_process=agents_per_process, hub=hub,
                          pin_cores=pin_cores, on_start=on_start)
    except LaunchError as exc:
        raise FleetError(f"{exc}; every node stopped; {kept_clause(folder, take_back(folder))}"
                         f"node logs in {folder}/logs") from None
    except KeyboardInterrupt:  # Ctrl-C, SIGTERM, SIGHUP: every node is stopped
        interrupted(sc, folder)
        raise
    except BaseException:  # whatever ended it, the run from before is not left hidden
        take_back(folder)
        raise
    return ended(sc, res, folder, take_back(folder))


def status() -> list[LiveRun]:
    """The launches running on this host: per run its id, output folder,
    scenario, launcher PID, start time (s since the epoch), nodes (name ->
    pid) and how many of them are alive."""
    from auvhunt.fleet.runs import live_runs

    return live_runs()


def stop(run_id: str, timeout_s: float = 15.0) -> LiveRun:
    """End the launch ``run_id`` on this host as Ctrl-C would: every node
    stopped, the record, the metrics (partial) and the trajectory figure so
    far kept in its folder.
    ArgumentError when no launch here has that id."""
    from auvhunt.fleet.runs import live_runs
    from auvhunt.fleet.runs import stop as stop_run

    run = stop_run(run_id, timeout_s)
    if run is None:
        known = ", ".join(r["run_id"] for r in live_runs()) or "none"
        raise ArgumentError(f"{run_id}: no launch of that run id on this host (running: "
                            f"{known}; auvhunt status lists them)")
    return run
