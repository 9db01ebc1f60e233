"""The ``auvhunt`` command line's arguments: one parser, a subcommand per use."""

from __future__ import annotations

import argparse
from typing import Any, NoReturn

EXIT_BAD_INPUT = 2


class _Help(argparse.ArgumentDefaultsHelpFormatter):
    """Shows each option's default, where it has one worth showing."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        if (action.default is None or isinstance(action.default, bool)
                or action.default == [] or action.help is None
                or "(default" in action.help):  # it says so itself
            return action.help
        return super()._get_help_string(action)


class _Parser(argparse.ArgumentParser):
    def __init__(self, *args: Any, **kwargs: Any) -> None:
        # no prefixes of options: a typo such as --forc is an error, not --force
        kwargs.setdefault("allow_abbrev", False)
        super().__init__(*args, **kwargs)

    def _get_formatter(self) -> argparse.HelpFormatter:  # every parser's help: _Help
        return _Help(prog=self.prog)

    def error(self, message: str) -> NoReturn:  # argparse exits 2 already; keep one line
        self.exit(EXIT_BAD_INPUT, f"auvhunt: error: {message}\n")


def agent_ids(text: str) -> tuple[int, int | None]:
    """``node --id``: 'I' (one agent) or 'A-B' (the agents A to B in one process)."""
    first, dash, last = text.partition("-")
    try:
        return int(first), (int(last) if dash else None)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: give an agent id, or A-B") from None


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
    p.add_argument("--runs", type=int, help="seeds per controller (and point): "
                   "run.seed to run.seed + runs - 1 (default: 100; not with --seeds)")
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


Commands = argparse._SubParsersAction  # what add_subparsers returns, to add commands to


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="auvhunt", description="Cooperative hunting by AUV swarms "
                "(HAP-IAPF, APF, OAPF) under weak underwater communication.")
    p.add_argument("--version", action="version", version=f"auvhunt {_version()}")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)
    _episode_commands(sub)
    _node_commands(sub)
    _study_commands(sub)
    _file_commands(sub)
    _plugin_commands(sub)
    return p


def _version() -> str:
    """The installed package's version ("unknown" in a tree never installed)."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("auvhunt")
    except PackageNotFoundError:
        return "unknown"


def _plugin_commands(sub: Commands[_Parser]) -> None:
    ck = sub.add_parser("check", help="the conformance check of a controller, estimator or "
                        "channel model (a plugin or a built-in): exit 0 if it passes, 1 if not, 2 "
                        "for a name or --scenario it cannot start on")
    ck.add_argument("kind", choices=("controller", "estimator", "channel"))
    ck.add_argument("name")
    ck.add_argument("--scenario", help="the world to check it on (default "
                    "scenarios/paper_static.toml)")
    ck.add_argument("--no-launch", action="store_true",
                    help="skip the launched fleet (a plugin registered by a script only)")
    pl = sub.add_parser("plugins", help="the installed plugins: kind, name, package, keys")
    pl.add_argument("--kind", choices=("controller", "estimator", "channel"))


def _episode_commands(sub: Commands[_Parser]) -> None:
    r = sub.add_parser("run", help="run one episode in this process")
    _scenario_args(r)
    r.add_argument("--controller", help="hap-iapf, apf, oapf or a plugin's name "
                   "(default: the scenario's fleet.controller)")
    r.add_argument("--seed", type=int)
    r.add_argument("--out", help="output folder (default out/NAME/CONTROLLER-seedN)")
    r.add_argument("--force", action="store_true", help="replace another run's files in --out")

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
    for flag, metavar, what in (
            ("--listen", "ENDPOINT", "the part with the world: where it listens, e.g. "
             "tcp/0.0.0.0:7447"),
            ("--connect", "ENDPOINT", "a part without the world: the world's endpoint, "
             "e.g. tcp/HOST:7447"),
            ("--cfg", "KEY:VALUE", "one Zenoh config key for every node started, e.g. "
             "'mode:\"client\"'")):
        la.add_argument(flag, action="append", default=[], metavar=metavar, help=what)
    la.add_argument("--zenoh-config", help="Zenoh JSON5 config file for every node "
                    "started (replaces the default)")
    la.add_argument("--secure", metavar="DIR", help="secure mode: mutual TLS with the "
                    "certificates of DIR (auvhunt certs) and access rules that let each "
                    "node put and read only its own keys")
    la.add_argument("--strict", action="store_true", help="exit 3 when the nodes refused "
                    "anything the fleet's own nodes never send, or Zenoh refused a TLS "
                    "session (metrics.json: security; a part without the recorder: at "
                    "its own nodes)")
    la.add_argument("--record-bus", metavar="FILE.mcap", help="also record every message "
                    "of the run that reaches this host, raw (msgpack), to an MCAP file")
    la.add_argument("--agents-per-process", type=int, default=1, metavar="K",
                    help="run up to K agents in one process (one Zenoh session), for "
                    "large fleets on few cores (default 1: a process per AUV)")
    la.add_argument("--hub", action="store_true", help="run the channel and the recorder "
                    "in the world's process: only the agents' messages cross Zenoh, for a "
                    "faster lockstep tick (default: a process each)")
    la.add_argument("--pin-cores", action="store_true", help="run each process it starts "
                    "on one CPU, the CPUs in turn (Linux; nodes.json names them): with few "
                    "processes on few cores, at times a shorter lockstep tick (default: "
                    "where the system puts them)")
    la.add_argument("--force", action="store_true", help="replace another run's files in "
                    "--out, and a --record-bus file already there")
    la.add_argument("--viewer", nargs="?", const="8765", metavar="[HOST:]PORT",
                    help="also start a viewer node: the fleet live in Foxglove at "
                    "ws://HOST:PORT (default 127.0.0.1:8765)")


def _node_commands(sub: Commands[_Parser]) -> None:
    ce = sub.add_parser("certs", help="make a fleet CA and a certificate per node, for "
                        "--secure")
    ce.add_argument("dir", help="folder to write them to")
    ce.add_argument("--scenario", help="scenario TOML file (its fleet.count says how "
                    "many agents); needed except with --revoke")
    ce.add_argument("--set", dest="overrides", action="append", default=[],
                    metavar="KEY=VALUE", help="override a scenario value by dotted key")
    ce.add_argument("--days", type=float, default=365.0, help="validity (default 365)")
    ce.add_argument("--force", action="store_true", help="replace a CA already there")
    ce.add_argument("--add", action="store_true", help="with a CA already there: sign "
                    "certificates for the nodes of the scenario that have none (a larger "
                    "fleet), keeping the CA, the others and the revocations")
    ce.add_argument("--revoke", metavar="NAME", help="revoke node NAME's certificate "
                    "(agent-3, world ...): a new one under a new common name, and "
                    "names.json binding the access rules to it; copy both to the hosts")

    st = sub.add_parser("status", help="the launches running on this host and their nodes")
    st.add_argument("--json", action="store_true", help="as JSON")
    sp = sub.add_parser("stop", help="end a launch running on this host, as Ctrl-C would "
                        "(the record and the metrics so far are kept)")
    sp.add_argument("run_id", help="its run id (auvhunt status lists them)")

    nd = sub.add_parser("node", help="run one node alone (for fleets started by hand or "
                        "across machines)")
    nd.add_argument("role", choices=("world", "channel", "recorder", "agent", "viewer"))
    nd.add_argument("--id", type=agent_ids, help="agent id, or A-B: the agents A to B "
                    "in this one process")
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
    nd.add_argument("--record", help="recorder (or world with --hub): where to write the "
                    "record")
    nd.add_argument("--hub", action="store_true", help="world: also run the channel and "
                    "the recorder in this process (fleet/hub.py); start no channel or "
                    "recorder node then")
    nd.add_argument("--secure", metavar="DIR", help="secure mode: this node's certificate "
                    "and the fleet CA from DIR (auvhunt certs)")
    nd.add_argument("--host", default="127.0.0.1", help="viewer: the address its "
                    "Foxglove WebSocket server binds (default 127.0.0.1)")
    nd.add_argument("--port", type=int, default=8765, help="viewer: its port (default 8765)")
    nd.add_argument("--start-timeout", type=float, default=20.0)


def _study_commands(sub: Commands[_Parser]) -> None:
    m = sub.add_parser("montecarlo", help="many seeds per controller, in parallel")
    _scenario_args(m)
    _monte_carlo_args(m, None, "out/NAME/montecarlo",
                      "hap-iapf,apf,oapf and the scenario's own fleet.controller if "
                      "another (a plugin), or the one of --set fleet.controller")

    sw = sub.add_parser("sweep", help="a Monte Carlo at every point of a grid of "
                        "scenario values (robustness studies)")
    _scenario_args(sw)
    sw.add_argument("--vary", action="append", default=[], metavar="KEY=V1,V2,...",
                    help="an axis of the grid (repeatable; the grid is every "
                    "combination), e.g. --vary channel.loss_probability=0,0.1,0.3")
    _monte_carlo_args(sw, None, "out/NAME/sweep", "the scenario's own")

    cp = sub.add_parser("compare", help="a study's points against a base value of one axis, "
                        "run by run on the same seeds (paired)")
    cp.add_argument("study", help="the folder of a montecarlo or sweep")
    cp.add_argument("--axis", required=True, metavar="KEY", help="the axis to compare along, "
                    "e.g. controller.hap-iapf.comms_aware or fleet.controller")
    cp.add_argument("--base", required=True, metavar="VALUE", help="the value the others "
                    "are compared with, as --vary writes it, e.g. false or hap-iapf")
    cp.add_argument("--out", metavar="DIR", help="where compare.json, .md and .png go "
                    "(default: the study's folder, where a comparison along another axis "
                    "replaces them)")

    rp = sub.add_parser("reproduce", help="the paper's figures and tables")
    rp.add_argument("--runs", type=int, default=100, help="Monte Carlo runs per case")
    rp.add_argument("--jobs", type=int, default=0, help="worker processes (0: one per core)")
    rp.add_argument("--out", help="output folder (default out/reproduce)")
    rp.add_argument("--resume", action="store_true", help="complete the Monte Carlo studies "
                    "in --out (OUT/paper_static, OUT/paper_dynamic): run only what they lack")
    rp.add_argument("--force", action="store_true", help="start them again, deleting their "
                    "runs")
    _progress_arg(rp)


def _file_commands(sub: Commands[_Parser]) -> None:
    v = sub.add_parser("validate", help="check a scenario file")
    _scenario_args(v)

    k = sub.add_parser("keys", help="print every scenario key as a markdown table")
    k.add_argument("--write", metavar="FILE", help="replace the key table at the end of "
                   "FILE (docs/scenarios.md) instead of printing it")

    pl = sub.add_parser("plot", help="draw the figures of a run record, or of a sweep")
    pl.add_argument("record", help="record.msgpack of a run, or the folder of a study "
                    "(montecarlo or sweep; an unfinished one too)")
    pl.add_argument("--out", help="output folder (default: beside the record)")
    pl.add_argument("--force", action="store_true", help="replace the run's own "
                    "trajectory.png (one that plot drew is replaced unasked)")
    pl.add_argument("--animate", metavar="FILE", help="a replay of a record instead, one "
                    "frame per tick: FILE.gif (or .mp4, with ffmpeg)")

    ex = sub.add_parser("export", help="turn a run record into an MCAP file for Foxglove")
    ex.add_argument("record", help="record.msgpack of a run (in-process or launched)")
    ex.add_argument("--mcap", required=True, metavar="FILE", help="the MCAP file to write "
                    "(an earlier export there is replaced)")
    ex.add_argument("--force", action="store_true", help="replace a file at --mcap that is "
                    "not an export (a bus recording, say)")
