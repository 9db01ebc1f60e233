"""The ``auvhunt`` command line, a thin layer over ``auvhunt.api``.

Exit codes: 0 ok, 1 failure, 2 bad input, 130 interrupted.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path
from typing import Any, NoReturn

from auvhunt import api
from auvhunt.api import ArgumentError, FleetError
from auvhunt.scenarios.schema import (
    CONTROLLERS,
    Scenario,
    ScenarioError,
    digest,
    load,
    parse_override,
    to_dict,
)

EXIT_OK, EXIT_FAIL, EXIT_BAD_INPUT = 0, 1, 2


class BadInput(ArgumentError):
    """A command-line argument that is wrong (not a scenario key)."""


class _Help(argparse.ArgumentDefaultsHelpFormatter):
    """Shows each option's default, where it has one worth showing."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        if (action.default is None or isinstance(action.default, bool)
                or action.default == [] or action.help is None):
            return action.help
        return super()._get_help_string(action)


class _Parser(argparse.ArgumentParser):
    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("formatter_class", _Help)
        super().__init__(*args, **kwargs)

    def error(self, message: str) -> NoReturn:  # argparse exits 2 already; keep one line
        self.exit(EXIT_BAD_INPUT, f"auvhunt: error: {message}\n")


def _scenario_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("scenario", help="scenario TOML file")
    p.add_argument("--set", dest="overrides", action="append", default=[],
                   metavar="KEY=VALUE", help="override a scenario value by dotted key "
                   "(repeatable), e.g. --set fleet.count=12")


def _progress_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument("--no-progress", dest="progress", action="store_false",
                   help="no progress bar")


def _monte_carlo_args(p: argparse.ArgumentParser, controllers: str | None, out: str,
                      default_controllers: str) -> None:
    p.add_argument("--runs", type=int, default=100, help="seeds per controller (and point): "
                   "run.seed to run.seed + runs - 1")
    p.add_argument("--seeds", help="the seeds instead, e.g. 100-199 or 1,5,9 (what a seed "
                   "changes: docs/studies.md)")
    p.add_argument("--controllers", default=controllers,
                   help="comma-separated controllers, each run on the same seeds (the "
                   f"fleet.controller axis); default: {default_controllers}")
    p.add_argument("--jobs", type=int, default=0, help="worker processes (0: one per core)")
    p.add_argument("--out", help=f"output folder (default {out})")
    p.add_argument("--resume", action="store_true", help="complete the study in --out: "
                   "run only what its runs.csv lacks")
    p.add_argument("--force", action="store_true", help="start the study in --out again, "
                   "deleting its runs")
    p.add_argument("--cluster", metavar="ADDRESS", help="run on this dask.distributed "
                   "scheduler, e.g. tcp://HOST:8786, instead of local processes "
                   "(docs/studies.md)")
    p.add_argument("--chunk", type=int, default=1, help="with --cluster: runs per work "
                   "unit")
    _progress_arg(p)


def _study_args(args: argparse.Namespace) -> dict[str, Any]:
    """What montecarlo and sweep share: seeds, the fixed overrides, the folder."""
    if args.resume and args.force:
        raise BadInput("--resume and --force: give one")
    runs = _positive("--runs", args.runs)
    seeds = api.parse_seeds(args.seeds) if args.seeds else None
    fixed = {".".join(path): value for path, value in map(parse_override, args.overrides)}
    return {"runs": runs, "seeds": seeds, "jobs": _jobs(args.jobs), "fixed": fixed,
            "resume": args.resume, "force": args.force, "progress": args.progress,
            "cluster": args.cluster, "chunk": _positive("--chunk", args.chunk),
            "command": " ".join(["auvhunt", *sys.argv[1:]])}


def _ran(made: int, total: int, wall_s: float | None = None) -> str:
    took = f" in {wall_s:.2f} s" if wall_s is not None else ""
    return (f"ran {made} run(s){took}" + (f"; {total - made} were in the table already"
                                          if total > made else ""))


def _load(args: argparse.Namespace) -> Scenario:
    return load(args.scenario, args.overrides)


def _controllers(text: str) -> list[str]:
    """``--controllers a,b``: the names (the API checks them)."""
    names = [c.strip() for c in text.split(",")]
    if any(not c for c in names):
        raise BadInput(f"--controllers {text!r}: an empty name (a stray comma?)")
    return names


def _positive(name: str, value: int) -> int:
    if value < 1:
        raise BadInput(f"{name}: must be at least 1, got {value}")
    return value


def _jobs(value: int) -> int:
    if value < 0:
        raise BadInput(f"--jobs: must be at least 0 (0: one per core), got {value}")
    return value


def cmd_run(args: argparse.Namespace) -> int:
    sc = _load(args)
    _lockstep_note(sc)
    ep = api.run(sc, seed=args.seed, controller=args.controller)
    sc = ep.scenario
    out = Path(args.out or f"out/{sc.run.name}/{sc.fleet.controller}-seed{sc.run.seed}")
    paths = ep.save(out)
    print(api.summary_line(ep.metrics))
    print(f"wrote {', '.join(map(str, paths))}")
    return EXIT_OK


def _lockstep_note(sc: Scenario) -> None:
    """The in-process runtime has no wall clock: say so when asked for one."""
    if sc.run.clock == "realtime":
        print("auvhunt: note: run.clock = \"realtime\" applies to `auvhunt launch`; "
              "this in-process run is lockstep", file=sys.stderr)


def cmd_launch(args: argparse.Namespace) -> int:
    sc = _load(args)
    _part(args, sc)
    zargs = _zenoh_args(args)
    seed = sc.run.seed if args.seed is None else args.seed
    out = Path(args.out or f"out/{sc.run.name}/launch-seed{seed}")
    whole = args.nodes is None and not args.listen and not args.connect
    try:
        fl = api.launch(sc, seed=args.seed, out=out, nodes=args.nodes, run_id=args.run_id,
                        listen=args.listen, connect=args.connect, zenoh_args=zargs,
                        start_timeout_s=args.start_timeout, secure=args.secure,
                        viewer_port=args.viewer)
    except KeyboardInterrupt:
        print(f"auvhunt: interrupted; every node stopped; record so far in "
              f"{out}/record.msgpack", file=sys.stderr)
        return 130
    except FleetError as exc:
        print(f"auvhunt: error: {exc}", file=sys.stderr)
        return EXIT_FAIL
    sc = fl.scenario
    if not whole:
        print(f"ran {', '.join(fl.nodes)} of run {fl.run_id} here, to the end")
    if fl.metrics is None:
        return EXIT_OK  # the metrics are made where the record is
    m = fl.metrics
    if whole:
        print(f"launched {len(fl.nodes)} processes (world, channel, recorder, "
              f"{sc.fleet.count} agents), run {fl.run_id}")
    print(api.summary_line(m))
    if sc.run.clock == "realtime":
        print(f"real-time clock x{sc.run.realtime_factor:g}: {m['late_commands']} late "
              f"command(s), {m['stale_commands']} stale")
    print(f"wrote {out}/metrics.json, {out}/record.msgpack, {out}/trajectory.png")
    return EXIT_OK


def _zenoh_args(args: argparse.Namespace) -> list[str]:
    """``launch``'s Zenoh options, checked, as each node's command line takes
    them (``--secure`` goes to the API, which checks the certificates)."""
    from auvhunt.fleet.bus import NodeOptions, OptionError, check_options, exposed

    try:
        check_options(NodeOptions("check", args.connect, args.listen, args.zenoh_config,
                                  args.cfg, secure=args.secure))
    except OptionError as exc:
        raise BadInput(str(exc)) from None
    if not args.secure and exposed(args.listen):
        _open_warning(args.listen)
    extra = ["--zenoh-config", str(Path(args.zenoh_config).resolve())] if args.zenoh_config else []
    return extra + [a for item in args.cfg for a in ("--cfg", item)]


def _open_warning(listen: list[str]) -> None:
    print(f"auvhunt: warning: listening on {', '.join(listen)} without --secure: any "
          "host that reaches it can read the run and put commands (docs/distributed.md, "
          "secure mode)", file=sys.stderr)


def _part(args: argparse.Namespace, sc: Scenario) -> list[tuple[str, int]] | None:
    """The nodes of ``launch --nodes`` (None: the whole fleet on this machine),
    with the options a fleet spread over machines needs, checked."""
    from auvhunt.fleet.bus import OptionError, check_endpoint
    from auvhunt.fleet.launcher import parse_nodes

    if args.nodes is None and not args.listen and not args.connect:
        return None
    try:
        part = parse_nodes(args.nodes or "world,channel,recorder,agents", sc.fleet.count)
        for flag, endpoints in (("--listen", args.listen), ("--connect", args.connect)):
            for e in endpoints:
                check_endpoint(flag, e)
    except (ValueError, OptionError) as exc:
        raise BadInput(str(exc)) from None
    if not args.run_id:
        raise BadInput("--run-id: a fleet spread over machines needs one run id, the "
                       "same on every machine (e.g. --run-id trial-7)")
    if ("world", 0) not in part and not args.connect:
        raise BadInput(f"--connect: --nodes {args.nodes!r} has no world; give the "
                       f"world's endpoint (e.g. --connect tcp/HOST:7447)")
    if any(e.split("?")[0].split("#")[0].endswith(":0") for e in args.listen):
        raise BadInput(f"--listen {args.listen[0]!r}: give a fixed port; the other "
                       f"machines connect to it")
    if ("world", 0) in part and not args.listen:
        raise BadInput(f"--listen: --nodes {args.nodes!r} runs the world; give where it "
                       f"listens for the other machines (e.g. --listen tcp/0.0.0.0:7447)")
    if ("world", 0) in part and args.connect:
        raise BadInput("--connect: this part runs the world, which others connect to; "
                       "give it --listen instead")
    return part


def cmd_certs(args: argparse.Namespace) -> int:
    sc = _load(args)
    folder = Path(args.dir)
    if (folder / "ca.pem").exists() and not args.force:
        raise BadInput(f"{folder}: holds a fleet CA already (ca.pem); certificates made "
                       "now would not be trusted by nodes that hold the old one. Give "
                       "--force to make a new CA and new certificates for every node")
    if args.days <= 0:
        raise BadInput(f"--days: must be above 0, got {args.days:g}")
    names = api.certs(sc, folder, days=args.days)
    print(f"wrote {folder}/ca.pem (and ca.key: keep it offline) and a certificate and "
          f"key for each of {len(names)} nodes: {', '.join(names)}, valid "
          f"{args.days:g} days")
    print(f"copy ca.pem and each node's NAME.pem and NAME.key to its machine; then "
          f"auvhunt launch {sc.source} --secure {folder}")
    return EXIT_OK


def cmd_node(args: argparse.Namespace) -> int:
    from auvhunt.fleet.bus import (
        NodeOptions,
        OptionError,
        check_options,
        default_listen,
        exposed,
    )
    from auvhunt.fleet.nodes import run_node
    from auvhunt.fleet.secure import SecureError, check_identity, identity

    extra = [f"run.seed={args.seed}"] if args.seed is not None else []
    sc = load(args.scenario, [*args.overrides, *extra])
    opts = NodeOptions(args.run_id, args.connect, args.listen, args.zenoh_config, args.cfg,
                       args.start_timeout, scenario_digest=digest(sc),
                       scenario_values=to_dict(sc),
                       secure=str(Path(args.secure).resolve()) if args.secure else None,
                       fleet_count=sc.fleet.count)
    try:
        check_options(opts)
        if args.secure:
            check_identity(Path(args.secure), identity(args.role, args.id or 0))
    except (OptionError, SecureError) as exc:
        raise BadInput(str(exc)) from None
    if not args.secure and (exposed(args.listen) or (
            not args.listen and exposed(default_listen(args.connect)))):
        _open_warning(args.listen or default_listen(args.connect))
    if args.role == "agent" and (args.id is None or not 0 <= args.id < sc.fleet.count):
        raise BadInput(f"--id: an agent needs an id in 0..{sc.fleet.count - 1}, "
                       f"got {args.id}")
    index = args.id if args.role == "agent" else 0
    return run_node(args.role, sc, opts, index, Path(args.record) if args.record else None,
                    (args.host, args.port))


def cmd_montecarlo(args: argparse.Namespace) -> int:
    kw = _study_args(args)
    if args.controllers:
        controllers: list[str] | None = _controllers(args.controllers)
    elif "fleet.controller" in kw["fixed"]:
        controllers = None  # --set fleet.controller=X: that one
    else:
        controllers = list(CONTROLLERS)
    sc = _load(args)
    if "run.clock" not in kw["fixed"]:  # given with --set it is an error, below
        _lockstep_note(sc)
    out = Path(args.out or f"out/{sc.run.name}/montecarlo")
    try:
        mc = api.monte_carlo(sc, controllers=controllers, out=out, **kw)
    except KeyboardInterrupt:
        return _interrupted(out)
    print(mc.markdown())
    where = (f"the cluster at {args.cluster}" if args.cluster
             else f"{mc.summary['jobs']} process(es)")
    print(f"{_ran(mc.made, len(mc.rows), mc.summary['wall_time_s'])} on {where}")
    print(f"wrote {out}/runs.csv, {out}/study.json, {out}/summary.json, {out}/summary.md, "
          f"{out}/summary.png")
    return EXIT_OK


def _interrupted(out: Path) -> int:
    table, n = api.finished_runs(out)
    print(f"auvhunt: interrupted; {n} finished run(s) in {table}; the same command with "
          "--resume completes the study", file=sys.stderr)
    return 130


def cmd_sweep(args: argparse.Namespace) -> int:
    axes = api.parse_axes(args.vary)
    controllers = _controllers(args.controllers) if args.controllers else None
    kw = _study_args(args)
    sc = _load(args)  # the base scenario; every point is checked before any runs
    if "run.clock" not in kw["fixed"]:  # given with --set it is an error, below
        _lockstep_note(sc)
    out = Path(args.out or f"out/{sc.run.name}/sweep")
    try:
        sw = api.sweep(sc, axes, controllers=controllers, out=out, **kw)
    except KeyboardInterrupt:
        return _interrupted(out)
    print((out / "sweep.md").read_text(encoding="utf-8"))
    print(_ran(sw.made, len(sw.rows)))
    names = ["runs.csv", "study.json", "sweep.json", "sweep.md", "sweep.png",
             "sweep_heatmap.png"]
    print("wrote " + ", ".join(f"{out}/{n}" for n in names if (out / n).exists())
          + f" ({len(sw.points)} points)")
    return EXIT_OK


def cmd_reproduce(args: argparse.Namespace) -> int:
    if args.resume and args.force:
        raise BadInput("--resume and --force: give one")
    index = api.reproduce(args.out or "out/reproduce", _positive("--runs", args.runs),
                          _jobs(args.jobs), args.progress, args.resume, args.force,
                          " ".join(["auvhunt", *sys.argv[1:]]))
    print(f"wrote {index}")
    return EXIT_OK


def cmd_validate(args: argparse.Namespace) -> int:
    sc = _load(args)
    g = sc.world.generate
    drawn = (f" + {g.obstacles + g.moving_obstacles} drawn per seed"
             if g.obstacles + g.moving_obstacles else "")
    print(f"{sc.source}: ok ({sc.fleet.count} AUVs, {len(sc.obstacles)} obstacles{drawn}, "
          f"controller {sc.fleet.controller}, channel {sc.channel.model})")
    return EXIT_OK


def cmd_keys(args: argparse.Namespace) -> int:
    if not args.write:
        print(api.keys_markdown())
        return EXIT_OK
    print(f"wrote {api.write_keys(args.write)}")
    return EXIT_OK


def cmd_export(args: argparse.Namespace) -> int:
    ticks = api.export(args.record, args.mcap)
    print(f"wrote {args.mcap}: {ticks} ticks on /scene and /metrics (open it in Foxglove; "
          "layout: docs/foxglove-layout.json)")
    return EXIT_OK


def cmd_plot(args: argparse.Namespace) -> int:
    path = Path(args.record)
    if path.is_dir():  # a study's folder: its figure, from its table
        wrote, what = api.plot_study(path, args.out)
        print(f"wrote {', '.join(map(str, wrote))} ({what})")
    elif args.animate:
        frames = api.animate(path, args.animate)
        print(f"wrote {args.animate} ({frames} frames, one per tick)")
    else:
        print(f"wrote {', '.join(map(str, api.plot_record(path, args.out)))}")
    return EXIT_OK


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="auvhunt", description="Cooperative hunting by AUV swarms "
                "(HAP-IAPF, APF, OAPF) under weak underwater communication.")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)

    r = sub.add_parser("run", help="run one episode in this process")
    _scenario_args(r)
    r.add_argument("--controller", choices=CONTROLLERS)
    r.add_argument("--seed", type=int)
    r.add_argument("--out", help="output folder (default out/NAME/CONTROLLER-seedN)")
    r.set_defaults(func=cmd_run)

    la = sub.add_parser("launch", help="run one episode as a fleet of processes over Zenoh")
    _scenario_args(la)
    la.add_argument("--seed", type=int)
    la.add_argument("--out", help="output folder (default out/NAME/launch-seedN)")
    la.add_argument("--start-timeout", type=float, default=20.0,
                    help="seconds the world waits for every node, and each node for "
                    "the world (default 20)")
    la.add_argument("--nodes", help="start only these nodes, for a fleet spread over "
                    "machines: e.g. world,channel,recorder,agents:0-3 on one, agents:4-7 "
                    "on another (default: every node)")
    la.add_argument("--run-id", help="the run id every machine of the fleet shares "
                    "(needed with --nodes, --listen or --connect)")
    la.add_argument("--listen", action="append", default=[], metavar="ENDPOINT",
                    help="the part with the world: where it listens, e.g. "
                    "tcp/0.0.0.0:7447")
    la.add_argument("--connect", action="append", default=[], metavar="ENDPOINT",
                    help="a part without the world: the world's endpoint, e.g. "
                    "tcp/HOST:7447")
    la.add_argument("--zenoh-config", help="Zenoh JSON5 config file for every node "
                    "started (replaces the default)")
    la.add_argument("--cfg", action="append", default=[], metavar="KEY:VALUE",
                    help="one Zenoh config key for every node started, e.g. "
                    "'mode:\"client\"'")
    la.add_argument("--secure", metavar="DIR", help="secure mode: mutual TLS with the "
                    "certificates of DIR (auvhunt certs) and access rules that let each "
                    "node put and read only its own keys")
    la.add_argument("--viewer", nargs="?", type=int, const=8765, metavar="PORT",
                    help="also start a viewer node: the fleet live in Foxglove at "
                    "ws://127.0.0.1:PORT (default 8765)")
    la.set_defaults(func=cmd_launch)

    ce = sub.add_parser("certs", help="make a fleet CA and a certificate per node, for "
                        "--secure")
    ce.add_argument("dir", help="folder to write them to")
    ce.add_argument("--scenario", required=True, help="scenario TOML file (its "
                    "fleet.count says how many agents)")
    ce.add_argument("--set", dest="overrides", action="append", default=[],
                    metavar="KEY=VALUE", help="override a scenario value by dotted key")
    ce.add_argument("--days", type=float, default=365.0, help="validity (default 365)")
    ce.add_argument("--force", action="store_true", help="replace a CA already there")
    ce.set_defaults(func=cmd_certs)

    nd = sub.add_parser("node", help="run one node alone (for fleets started by hand or "
                        "across machines)")
    nd.add_argument("role", choices=("world", "channel", "recorder", "agent", "viewer"))
    nd.add_argument("--id", type=int, help="agent id")
    nd.add_argument("--scenario", required=True)
    nd.add_argument("--run-id", required=True, help="namespaces every key of the run")
    nd.add_argument("--set", dest="overrides", action="append", default=[],
                    metavar="KEY=VALUE")
    nd.add_argument("--seed", type=int)
    nd.add_argument("--connect", action="append", default=[], metavar="ENDPOINT",
                    help="Zenoh endpoint to connect to, e.g. tcp/10.0.0.1:7447")
    nd.add_argument("--listen", action="append", default=[], metavar="ENDPOINT")
    nd.add_argument("--zenoh-config", help="Zenoh JSON5 config file (replaces the "
                    "loopback default)")
    nd.add_argument("--cfg", action="append", default=[], metavar="KEY:VALUE",
                    help="one Zenoh config key, JSON5 value")
    nd.add_argument("--record", help="recorder: where to write the record")
    nd.add_argument("--secure", metavar="DIR", help="secure mode: this node's certificate "
                    "and the fleet CA from DIR (auvhunt certs)")
    nd.add_argument("--host", default="127.0.0.1", help="viewer: the address its "
                    "Foxglove WebSocket server binds (default 127.0.0.1)")
    nd.add_argument("--port", type=int, default=8765, help="viewer: its port (default 8765)")
    nd.add_argument("--start-timeout", type=float, default=20.0)
    nd.set_defaults(func=cmd_node)

    m = sub.add_parser("montecarlo", help="many seeds per controller, in parallel")
    _scenario_args(m)
    _monte_carlo_args(m, None, "out/NAME/montecarlo",
                      "hap-iapf,apf,oapf, or the one of --set fleet.controller")
    m.set_defaults(func=cmd_montecarlo)

    sw = sub.add_parser("sweep", help="a Monte Carlo at every point of a grid of "
                        "scenario values (robustness studies)")
    _scenario_args(sw)
    sw.add_argument("--vary", action="append", default=[], metavar="KEY=V1,V2,...",
                    help="an axis of the grid (repeatable; the grid is every "
                    "combination), e.g. --vary channel.loss_probability=0,0.1,0.3")
    _monte_carlo_args(sw, None, "out/NAME/sweep", "the scenario's own")
    sw.set_defaults(func=cmd_sweep)

    rp = sub.add_parser("reproduce", help="the paper's figures and tables")
    rp.add_argument("--runs", type=int, default=100, help="Monte Carlo runs per case")
    rp.add_argument("--jobs", type=int, default=0)
    rp.add_argument("--out", help="output folder (default out/reproduce)")
    rp.add_argument("--resume", action="store_true", help="complete the Monte Carlo studies "
                    "in --out (OUT/paper_static, OUT/paper_dynamic): run only what they lack")
    rp.add_argument("--force", action="store_true", help="start them again, deleting their "
                    "runs")
    _progress_arg(rp)
    rp.set_defaults(func=cmd_reproduce)

    v = sub.add_parser("validate", help="check a scenario file")
    _scenario_args(v)
    v.set_defaults(func=cmd_validate)

    k = sub.add_parser("keys", help="print every scenario key as a markdown table")
    k.add_argument("--write", metavar="FILE", help="replace the key table at the end of "
                   "FILE (docs/scenarios.md) instead of printing it")
    k.set_defaults(func=cmd_keys)

    pl = sub.add_parser("plot", help="draw the figures of a run record, or of a sweep")
    pl.add_argument("record", help="record.msgpack of a run, or the folder of a study "
                    "(montecarlo or sweep; an unfinished one too)")
    pl.add_argument("--out", help="output folder (default: beside the record)")
    pl.add_argument("--animate", metavar="FILE", help="a replay of a record instead, one "
                    "frame per tick: FILE.gif (or .mp4, with ffmpeg)")
    pl.set_defaults(func=cmd_plot)

    ex = sub.add_parser("export", help="turn a run record into an MCAP file for Foxglove")
    ex.add_argument("record", help="record.msgpack of a run (in-process or launched)")
    ex.add_argument("--mcap", required=True, metavar="FILE", help="the MCAP file to write")
    ex.set_defaults(func=cmd_export)
    return p


def _note(message: Warning | str, category: type[Warning], *_: Any, **__: Any) -> None:
    """Warnings as one line each: a study's notes, anything else by its kind."""
    kind = "note" if category.__name__ == "StudyNote" else category.__name__
    print(f"auvhunt: {kind}: {message}", file=sys.stderr)


def main(argv: list[str] | None = None) -> int:
    import warnings

    warnings.showwarning = _note  # type: ignore[assignment]
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args))
    except (ScenarioError, ArgumentError) as exc:
        print(f"auvhunt: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("auvhunt: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # The reader of our output went away (`auvhunt run ... | head -1`):
        # the work is done; say nothing more and do not fail on exit's flush.
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return EXIT_OK
    except ConnectionError as exc:  # (after BrokenPipeError, one of them) a Dask
        print(f"auvhunt: error: {exc}", file=sys.stderr)  # scheduler out of reach
        return EXIT_FAIL


if __name__ == "__main__":
    sys.exit(main())
