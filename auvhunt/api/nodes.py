"""Joining Zenoh: the checks of a fleet's part and of a node's options, made
before any session opens, and one node run to its end."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from auvhunt.api.base import ArgumentError
from auvhunt.scenarios.schema import Scenario

PART_DEFAULT = "world,channel,recorder,agents"


def zenoh_args(connect: Sequence[str] = (), listen: Sequence[str] = (),
               config_file: str | Path | None = None, cfg: Sequence[str] = (),
               secure: str | Path | None = None) -> list[str]:
    """A launch's Zenoh options, checked as a node would check them (an
    endpoint Zenoh would refuse, a config file that does not parse, a bad
    KEY:VALUE pair), as the node command line takes them."""
    from auvhunt.fleet.options import NodeOptions, OptionError, check_options

    try:
        check_options(NodeOptions("check", list(connect), list(listen),
                                  None if config_file is None else str(config_file),
                                  list(cfg), secure=None if secure is None else str(secure)))
    except OptionError as exc:
        raise ArgumentError(str(exc)) from None
    extra = ["--zenoh-config", str(Path(config_file).resolve())] if config_file else []
    return extra + [a for item in cfg for a in ("--cfg", item)]


class OpenWarning(UserWarning):
    """A plain (not secure) node or launch listens beyond this machine's
    loopback: anyone who reaches it can read the run and put commands."""


def warn_if_open(listen: Sequence[str], connect: Sequence[str] = (),
                 node: bool = False) -> None:
    """Warn (OpenWarning) when plain Zenoh would listen beyond loopback; a
    node told nowhere to listen uses the default for its ``connect``."""
    import warnings

    from auvhunt.fleet.endpoints import default_listen, exposed

    where = list(listen) or (default_listen(list(connect)) if node else [])
    if exposed(where):
        warnings.warn(OpenWarning(
            f"listening on {', '.join(where)} without --secure: any host that reaches it "
            "can read the run and put commands (docs/distributed.md, secure mode)"),
            stacklevel=3)


def records_here(part: list[tuple[str, int]] | None, hub: bool) -> bool:
    """Whether a launch of ``part`` (``check_part``; None: the whole fleet)
    writes the record here: its part has the recorder, or the world with
    ``hub``."""
    roles = {"world", "recorder"} if part is None else {role for role, _ in part}
    return "recorder" in roles or (hub and "world" in roles)


def check_part(sc: Scenario, nodes: str | None, run_id: str | None,
               listen: Sequence[str], connect: Sequence[str]) -> list[tuple[str, int]] | None:
    """This machine's part of a fleet spread over machines (None: the whole
    fleet here, with ``listen`` or not), with what such a part needs: one run
    id on every machine,
    the world's endpoint for a part without it, a fixed port to listen on
    for the part with it."""
    from auvhunt.fleet.endpoints import parse_endpoint
    from auvhunt.fleet.names import parse_nodes
    from auvhunt.fleet.options import OptionError, check_endpoint

    if nodes is None and not connect:
        # every node here: a --listen is where the world also listens (for a
        # viewer elsewhere); the run keeps its own run id and signed 'ctl'
        try:
            for e in listen:
                check_endpoint("--listen", e)
        except OptionError as exc:
            raise ArgumentError(str(exc)) from None
        if any(parse_endpoint(e).port == "0" for e in listen):
            raise ArgumentError(f"--listen {listen[0]!r}: give a fixed port; the other "
                                f"machines connect to it")
        return None
    try:
        part = parse_nodes(PART_DEFAULT if nodes is None else nodes, sc.fleet.count)
        for flag, endpoints in (("--listen", listen), ("--connect", connect)):
            for e in endpoints:
                check_endpoint(flag, e)
    except (ValueError, OptionError) as exc:
        raise ArgumentError(str(exc)) from None
    world = ("world", 0) in part
    given = f"--nodes {nodes!r}" if nodes is not None else f"no --nodes ({PART_DEFAULT})"
    if not run_id:
        raise ArgumentError("--run-id: a fleet spread over machines needs one run id, the "
                            "same on every machine (e.g. --run-id trial-7)")
    if not world and not connect:
        raise ArgumentError(f"--connect: {given} has no world; give the "
                            f"world's endpoint (e.g. --connect tcp/HOST:7447)")
    if any(parse_endpoint(e).port == "0" for e in listen):
        raise ArgumentError(f"--listen {listen[0]!r}: give a fixed port; the other "
                            f"machines connect to it")
    if world and not listen:
        raise ArgumentError(f"--listen: {given} runs the world; give where it "
                            f"listens for the other machines (e.g. --listen tcp/0.0.0.0:7447)")
    if world and connect:
        raise ArgumentError("--connect: this part runs the world, which others connect to; "
                            "give it --listen instead")
    return part


def check_hub(sc: Scenario, part: list[tuple[str, int]] | None,
              secure: str | Path | None, hub: bool) -> None:
    """``--hub``: plain mode (the channel's and the recorder's certificates
    are their own), with the world in this machine's part, and no scripted
    fault on the world, the channel or the recorder (it would hit all three);
    nothing to check without it."""
    if not hub:
        return
    if secure is not None:
        raise ArgumentError("--hub: in secure mode the channel and the recorder run in "
                            "processes of their own (their own certificates); leave it out "
                            "with --secure")
    if part is not None and ("world", 0) not in part:
        raise ArgumentError("--hub: the channel and the recorder run in the world's process; "
                            "give it to the part with the world (--nodes world,...), not to "
                            "this one")
    hit = [f"faults[{i}] ({f.kind} of {', '.join(names)})" for i, f in enumerate(sc.faults)
           if (names := [n for n in (f.node, *f.nodes)
                         if n in ("world", "channel", "recorder")])]
    if hit:
        raise ArgumentError(f"--hub: {', '.join(hit)} would hit the world, the channel and "
                            "the recorder at once (one process); leave --hub out for this "
                            "scenario")


def node(role: str, sc: Scenario, run_id: str, index: int | None = None,
         connect: Sequence[str] = (), listen: Sequence[str] = (),
         config_file: str | Path | None = None, cfg: Sequence[str] = (),
         start_timeout_s: float = 20.0, secure: str | Path | None = None,
         record: str | Path | None = None,
         viewer_at: tuple[str, int] = ("127.0.0.1", 8765), last: int | None = None,
         hub: bool = False) -> int:
    """Run one node of run ``run_id`` (``role`` world, channel, recorder,
    agent with its ``index``, or viewer) in this process to its end; its exit
    code (0, or 1 with a one-line reason on stderr). An agent node with
    ``last`` hosts the agents ``index`` .. ``last`` (plain mode only: in
    secure mode each agent has its own certificate). A world node with
    ``hub`` also runs the channel and the recorder (writing ``record``;
    plain mode only). Every option is checked before the session opens
    (ArgumentError)."""
    from auvhunt.fleet.nodes import run_node
    from auvhunt.fleet.options import NodeOptions, OptionError, check_options
    from auvhunt.fleet.secure import SecureError, check_identity, identity
    from auvhunt.scenarios.schema import digest, to_dict

    folder = None if secure is None else str(Path(secure).resolve())
    opts = NodeOptions(run_id, list(connect), list(listen),
                       None if config_file is None else str(config_file), list(cfg),
                       start_timeout_s, scenario_digest=digest(sc), scenario_values=to_dict(sc),
                       secure=folder, fleet_count=sc.fleet.count)
    try:
        check_options(opts)
        if folder is not None:
            check_identity(Path(folder), identity(role, index or 0))
    except (OptionError, SecureError) as exc:
        raise ArgumentError(str(exc)) from None
    if folder is None:
        warn_if_open(listen, connect, node=True)
    if role == "agent" and (index is None or not 0 <= index < sc.fleet.count):
        raise ArgumentError(f"--id: an agent needs an id in 0..{sc.fleet.count - 1}, "
                            + ("and none was given" if index is None else f"got {index}"))
    if hub and role != "world":
        raise ArgumentError(f"--hub: only the world node hosts the hub, not the {role}")
    check_hub(sc, None, folder, hub)
    if last is not None:
        if role != "agent" or index is None or not index <= last < sc.fleet.count:
            raise ArgumentError(f"--id {index}-{last}: several agents in one node are agent "
                                f"ids A-B with A <= B <= {sc.fleet.count - 1}")
        if folder is not None and last > index:
            raise ArgumentError(f"--id {index}-{last}: in secure mode each agent runs in a "
                                "process of its own (its own certificate)")
    return run_node(role, sc, opts, index if role == "agent" and index is not None else 0,
                    None if record is None else Path(record), viewer_at, last, hub)
