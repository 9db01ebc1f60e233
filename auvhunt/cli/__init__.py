"""The ``auvhunt`` command line, a thin layer over ``auvhunt.api`` (its arguments:
``parser.py``; the study commands: ``studies.py``; what they share: ``common.py``).

Exit codes: 0 ok, 1 failure, 2 bad input, 3 integrity events under ``launch
--strict``, 130 interrupted.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import os
import sys
import time
from pathlib import Path
from typing import TextIO

from auvhunt import api
from auvhunt.api import ArgumentError, ControllerError, FleetError, Scenario, ScenarioError
from auvhunt.cli.common import (
    EXIT_FAIL,
    EXIT_INTEGRITY,
    EXIT_OK,
    BadInput,
    load_scenario,
    lockstep_note,
    unused_tables_note,
    wrote_line,
)
from auvhunt.cli.parser import EXIT_BAD_INPUT, build_parser
from auvhunt.cli.studies import cmd_compare, cmd_montecarlo, cmd_reproduce, cmd_sweep


def cmd_run(args: argparse.Namespace) -> int:
    sc = load_scenario(args)
    lockstep_note(sc)
    seed = sc.run.seed if args.seed is None else args.seed
    controller = args.controller or sc.fleet.controller
    unused_tables_note(sc, args.overrides, controller)
    out = Path(args.out or f"out/{sc.run.name}/{controller}-seed{seed}")
    said = {"run.seed": f"--seed {seed}", "fleet.controller": f"--controller {controller}"}
    api.check_run_out(out, sc.replace({"run.seed": seed, "fleet.controller": controller}, said),
                      args.force)  # before the run: nothing held is lost
    ep = api.run(sc, seed=args.seed, controller=args.controller)
    paths = ep.save(out, force=args.force)
    print(api.summary_line(ep.metrics))
    print(f"wrote {', '.join(map(str, paths))}")
    return EXIT_OK


def _recorder_here(args: argparse.Namespace, sc: Scenario) -> bool:
    """Whether this launch (checked: ``api.launch`` took it) wrote the record
    here: its part has the recorder, or the world with ``--hub``."""
    from auvhunt.api.nodes import check_part, records_here

    return records_here(check_part(sc, args.nodes, args.run_id, args.listen, args.connect),
                        args.hub)


def _launched(sc: Scenario, run_id: str, nodes: dict[str, int], pinned: bool) -> str:
    """What a whole launch started: its processes and run id."""
    procs = len(set(nodes.values()))
    grouped = len({pid for name, pid in nodes.items() if name.startswith("agent")})
    agents = (f"{sc.fleet.count} agents" if grouped == sc.fleet.count
              else f"{sc.fleet.count} agents in {grouped}")
    central = ("world with channel and recorder" if nodes.get("channel") == nodes.get("world")
               else "world, channel, recorder")
    viewer = ", viewer" if "viewer" in nodes else ""
    pin = "; each on one CPU, nodes.json names it" if pinned else ""
    return (f"launched {procs} processes ({central}, {agents}{viewer}{pin}), run {run_id} "
            f"(auvhunt stop {run_id} ends it)")


def cmd_launch(args: argparse.Namespace) -> int:
    sc = load_scenario(args)
    unused_tables_note(sc, args.overrides, sc.fleet.controller)
    zargs = api.zenoh_args(args.connect, args.listen, args.zenoh_config, args.cfg, args.secure)
    seed = sc.run.seed if args.seed is None else args.seed
    out = Path(args.out or f"out/{sc.run.name}/launch-seed{seed}")
    whole = args.nodes is None and not args.listen and not args.connect

    def started(run_id: str, nodes: dict[str, int]) -> None:
        # at the start, so that a long run's id is on the screen for `auvhunt stop`
        with contextlib.suppress(BrokenPipeError):  # no reader: the run goes on
            print(_launched(sc, run_id, nodes, args.pin_cores) if whole else
                  f"started {', '.join(nodes)} of run {run_id} here", flush=True)
    begun = time.time()
    try:
        fl = api.launch(sc, seed=args.seed, out=out, nodes=args.nodes, run_id=args.run_id,
                        listen=args.listen, connect=args.connect, zenoh_args=zargs,
                        start_timeout_s=args.start_timeout, secure=args.secure,
                        viewer=args.viewer, record_bus=args.record_bus, force=args.force,
                        agents_per_process=args.agents_per_process, hub=args.hub,
                        pin_cores=args.pin_cores, on_start=started)
    except KeyboardInterrupt:
        if before := _from_before(out, begun):
            print(f"auvhunt: interrupted before the first tick; every node stopped; the run "
                  f"from before kept in {out} ({', '.join(before)})", file=sys.stderr)
            return 130
        if _ended(out):  # the stop came after the record's end: it cut nothing
            print(f"auvhunt: interrupted after the run had ended; every node stopped; its "
                  f"record, metrics and trajectory in {out}", file=sys.stderr)
            return 130
        kept = [f"record so far in {out}/record.msgpack"] * (out / "record.msgpack").is_file()
        if (out / "metrics.json").exists():
            kept.append(f"metrics so far (partial) in {out}/metrics.json")
        if (out / "trajectory.png").exists():
            kept.append(f"its trajectory in {out}/trajectory.png")
        if args.record_bus and Path(args.record_bus).is_file():
            kept.append(f"the bus so far in {args.record_bus}")
        none = ("before the first tick: no record" if _recorder_here(args, sc)
                else "the record is on the recorder's host")
        print(f"auvhunt: interrupted; every node stopped; {', '.join(kept) or none}",
              file=sys.stderr)
        return 130
    except FleetError as exc:
        print(f"auvhunt: error: {exc}", file=sys.stderr)
        return EXIT_FAIL
    sc = fl.scenario
    if not whole:
        print(f"ran {', '.join(fl.nodes)} of run {fl.run_id} here, to the end")
    if fl.bus is not None:
        b = fl.bus
        print(f"recorded the bus to {b['file']}: {b['messages']} messages on {b['topics']} "
              f"keys, from tick {b['first_truth_tick']}")
    if fl.metrics is None:  # the metrics are made where the record is
        return EXIT_INTEGRITY if args.strict and fl.refused_sessions else EXIT_OK
    m = fl.metrics
    print(api.summary_line(m))
    if m["auvs_lost"]:
        print(f"AUVs lost during the run: {m['auvs_lost']}, re-admitted: "
              f"{m['auvs_regained']}; active at the end: {m['live_auvs']} of "
              f"{sc.fleet.count}")
    if sc.run.clock == "realtime":
        print(f"real-time clock x{sc.run.realtime_factor:g}: {m['late_commands']} late "
              f"command(s), {m['stale_commands']} stale")
    print(wrote_line(out, list(api.RUN_FILES)))
    if args.strict and m["security"]["events"]:
        return EXIT_INTEGRITY
    return EXIT_OK


def cmd_status(args: argparse.Namespace) -> int:
    import json
    import time

    runs = api.status()
    if args.json:
        print(json.dumps(runs, indent=2))
        return EXIT_OK
    if not runs:
        print("no launch running on this host")
    for r in runs:
        print(f"{r['run_id']}: {r['nodes_alive']} of {len(r['nodes'])} nodes alive, launcher "
              f"pid {r['launcher_pid']}, up {time.time() - r['started']:.0f} s, "
              f"{r['scenario']} -> {r['out']}")
    return EXIT_OK


def _ended(out: Path) -> bool:
    """Whether the metrics in ``out`` are of a run that reached its end (its
    record has the footer), though the launch was stopped."""
    import json

    try:
        return json.loads((out / "metrics.json").read_text()).get("partial") is False
    except (OSError, ValueError, AttributeError):
        return False


def _from_before(out: Path, begun: float) -> list[str]:
    """The results in ``out`` of the run from before ``begun`` (Unix time),
    which a launch that recorded no tick leaves as they were."""
    return [name for name in ("record.msgpack", "metrics.json", "trajectory.png")
            if (out / name).is_file() and (out / name).stat().st_mtime < begun]


def cmd_stop(args: argparse.Namespace) -> int:
    run = api.stop(args.run_id)
    if not run["stopped"]:
        print(f"auvhunt: error: {args.run_id}: the launcher (pid {run['launcher_pid']}) is "
              "still running", file=sys.stderr)
        return EXIT_FAIL
    out = Path(run["out"])
    kept = [name for name in ("record.msgpack", "metrics.json", "trajectory.png")
            if (out / name).is_file()]
    before = _from_before(out, run["started"])
    what = (f"stopped before its first tick; the run from before kept in {out} "
            f"({', '.join(before)})" if before else
            f"the run had ended: {', '.join(kept)} in {out}" if _ended(out) else
            f"kept {', '.join(kept)} (so far) in {out}" if "metrics.json" in kept else
            f"stopped before its first tick: {' and '.join(kept) or 'nothing'} in {out}")
    print(f"stopped {args.run_id}: every node stopped; {what}")
    return EXIT_OK


def cmd_certs(args: argparse.Namespace) -> int:
    folder = Path(args.dir)
    if args.revoke:
        cn = api.revoke(folder, args.revoke, days=args.days)
        print(f"revoked {args.revoke}'s certificate: {folder}/{args.revoke}.pem and .key now "
              f"hold a new one with common name {cn} ({folder}/names.json). Copy them to "
              f"{args.revoke}'s host and names.json to every host; the old certificate "
              "may do nothing in a session that has the new names.json")
        return EXIT_OK
    if not args.scenario:
        raise BadInput("certs: --scenario is needed (its fleet.count says how many "
                                "agent certificates to make), unless --revoke NAME")
    sc = load_scenario(args)
    names = api.certs(sc, folder, days=args.days, force=args.force, add=args.add)
    if args.add:
        print(f"signed with {folder}/ca.pem a certificate and key for each of {len(names)} "
              f"nodes that had none: {', '.join(names) or 'none (every node has one)'}, "
              f"valid {args.days:g} days")
    else:
        print(f"wrote {folder}/ca.pem (and ca.key: keep it offline) and a certificate and "
              f"key for each of {len(names)} nodes: {', '.join(names)}, valid "
              f"{args.days:g} days")
    print(f"copy ca.pem and each node's NAME.pem and NAME.key to its machine; then "
          f"auvhunt launch {sc.source} --secure {folder}")
    return EXIT_OK


def cmd_node(args: argparse.Namespace) -> int:
    extra = [f"run.seed={args.seed}"] if args.seed is not None else []
    sc = api.load(args.scenario, [*args.overrides, *extra])
    first, last = args.id if args.id is not None else (None, None)
    return api.node(args.role, sc, args.run_id, first, args.connect, args.listen,
                    args.zenoh_config, args.cfg, args.start_timeout, args.secure,
                    args.record, (args.host, args.port), last, args.hub)


def cmd_validate(args: argparse.Namespace) -> int:
    sc = load_scenario(args)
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
    ticks = api.export(args.record, args.mcap, force=args.force)
    print(f"wrote {args.mcap}: {ticks} ticks on /scene, /metrics, /commands and /packets, "
          "the run's events and telemetry, its metadata (open it in Foxglove; "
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
        print(f"wrote {', '.join(map(str, api.plot_record(path, args.out, args.force)))}")
    return EXIT_OK


def cmd_check(args: argparse.Namespace) -> int:
    report = api.check_plugin(args.kind, args.name, args.scenario, launch=not args.no_launch)
    if report.bad_input:  # a typo in the name, a scenario that does not load: one line
        bad = next(i for i in report.items if not i.ok)
        print(f"auvhunt: error: {bad.reason}", file=sys.stderr)
        return EXIT_BAD_INPUT
    print(report.text())
    return EXIT_OK if report.ok else EXIT_FAIL


def cmd_plugins(args: argparse.Namespace) -> int:
    found = api.list_plugins(args.kind)
    for line in api.refused_plugins():
        print(f"auvhunt: warning: {line}", file=sys.stderr)
    if not found:
        print("no plugins installed or registered (entry point groups auvhunt.controllers, "
              "auvhunt.estimators, auvhunt.channels)")
    for p in found:
        keys = len(dataclasses.fields(p.config)) if p.config is not None else 0
        where = f"{p.package} {p.version}" if p.package else "registered in this process"
        state = f"; cannot load: {p.error}" if p.error else ""
        print(f"{p.kind} {p.name}: {where}, {keys} keys{state}")
    return EXIT_OK


def _note(message: Warning | str, category: type[Warning], filename: str = "",
          lineno: int = 0, file: TextIO | None = None, line: str | None = None) -> None:
    """Warnings as one line each: a study's notes, anything else by its kind."""
    kind = {"StudyNote": "note", "OpenWarning": "warning", "IntegrityWarning": "warning",
            "CutRecord": "warning"}.get(category.__name__, category.__name__)
    print(f"auvhunt: {kind}: {message}", file=sys.stderr)


COMMANDS = {"run": cmd_run, "launch": cmd_launch, "certs": cmd_certs, "node": cmd_node,
            "status": cmd_status, "stop": cmd_stop,
            "montecarlo": cmd_montecarlo, "sweep": cmd_sweep, "compare": cmd_compare,
            "reproduce": cmd_reproduce,
            "validate": cmd_validate, "keys": cmd_keys, "plot": cmd_plot, "export": cmd_export,
            "check": cmd_check, "plugins": cmd_plugins}


def main(argv: list[str] | None = None) -> int:
    import warnings

    warnings.showwarning = _note
    args = build_parser().parse_args(argv)
    try:
        return int(COMMANDS[args.command](args))
    except (ScenarioError, ArgumentError) as exc:
        print(f"auvhunt: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("auvhunt: interrupted", file=sys.stderr)
        return 130
    except ControllerError as exc:  # a controller's code, not the input: exit 1
        print(f"auvhunt: error: {exc}", file=sys.stderr)
        return EXIT_FAIL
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
