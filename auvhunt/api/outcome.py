"""How a launch ends: the folder made ready for it, and what it leaves
once its nodes have ended (its Fleet and metrics, the metrics so far of one
cut short, the run from before put back when it recorded no tick) or why it
did not run to the end."""

from __future__ import annotations

import contextlib
import json
import signal
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from auvhunt.api.base import FleetError, write_json
from auvhunt.api.episodes import clear_run, run_title, set_aside, shown_overrides, take_back
from auvhunt.engine.record import Record
from auvhunt.messages.values import Event, JsonMap
from auvhunt.scenarios.schema import Scenario

if TYPE_CHECKING:
    from auvhunt.fleet.launcher import Launched
    from auvhunt.studies.results import FleetMetrics, NetworkMetrics


@dataclass
class Fleet:
    """A launched fleet, or this machine's part of one: its nodes (name ->
    pid) and run id; with the recorder here also its record and metrics (a
    dict, as metrics.json holds them: ``studies.results.FleetMetrics``)."""

    scenario: Scenario
    out: Path
    run_id: str
    nodes: dict[str, int]
    record: Record | None
    metrics: FleetMetrics | None
    bus: JsonMap | None = None  # --record-bus: file, messages, topics, first_truth_tick
    # a part without the recorder: the TLS sessions Zenoh refused at its nodes
    # (the metrics, on the recorder's host, count that host's)
    refused_sessions: int = 0

    def __repr__(self) -> str:  # a line, not the record (megabytes in a notebook)
        sc, m = self.scenario, self.metrics
        run = (f"{len(self.record.ticks)} ticks, completed={m.get('completed')}, "
               f"safely={m.get('completed_safely')}" if self.record is not None
               and m is not None else "the record on another host")
        return (f"Fleet({sc.run.name!r}, run {self.run_id!r}, {len(self.nodes)} processes, "
                f"out {str(self.out)!r}: {run})")


def _failures(errors: Mapping[str, str]) -> str:
    """The last line of each failed node's log, nodes with the same reason
    named together: 'agent 4, agent 5: no world node ...'."""
    by_reason: dict[str, list[str]] = {}
    for name, log in errors.items():
        if log:
            line = log.splitlines()[-1]
            by_reason.setdefault(line.partition(": error: ")[2] or line, []).append(name)
    return "; ".join(f"{', '.join(names)}: {reason}" for reason, names in by_reason.items())


class IntegrityWarning(UserWarning):
    """A launched run's nodes refused messages that the fleet's own nodes
    never send, or Zenoh refused a TLS session (``metrics["security"]``):
    someone else may be on its network or keys."""


@contextlib.contextmanager
def _signals_held() -> Iterator[None]:
    """Ctrl-C, SIGTERM and SIGHUP ignored for the block (the metrics of a
    run cut short, a few seconds): the launch is ending already."""
    from auvhunt.fleet.launcher import STOP_SIGNALS

    old = {s: signal.signal(s, signal.SIG_IGN) for s in STOP_SIGNALS}
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)


def make_room(folder: Path, records: bool) -> None:
    """Another run's files (under force) or this run's from before (its node
    logs among them) out of ``folder``: what this launch leaves, cut short
    or not, is its own. Where it ``records``, the run from before is set
    aside until its record holds a tick, and put back if it ends before."""
    if records:
        set_aside(folder)
    else:
        clear_run(folder)


def _partial_metrics(sc: Scenario, folder: Path) -> None:
    """The metrics of a run cut short, from the record so far, marked
    ``partial``, and its trajectory.png (nothing when no tick was recorded
    here)."""
    from auvhunt.fleet.zenoh_log import refusals
    from auvhunt.studies.metrics import fleet_metrics
    from auvhunt.studies.plots import trajectory_figure

    try:
        rec = Record.read(folder / "record.msgpack")
    except (OSError, ValueError):
        return
    if not rec.ticks:
        return
    nodes = json.loads((folder / "nodes.json").read_text())["nodes"] if (
        folder / "nodes.json").exists() else {}
    m = fleet_metrics(sc, rec, nodes, zenoh=refusals(folder / "logs"),
                      overrides=shown_overrides(sc))
    # cut short: the run did not reach its end (a stop that came after the
    # recorder wrote the footer cut nothing)
    m["partial"] = rec.footer is None
    if m["partial"]:  # no footer, so no world's summary: the ticks' lines have it
        m["network"] = ticks_network(folder / "record.msgpack", sc)
    write_json(folder / "metrics.json", m)
    trajectory_figure(rec, folder / "trajectory.png", run_title(rec, m, launched=True))


def ticks_network(record: Path, sc: Scenario) -> NetworkMetrics:
    """The network metrics of a run without its footer, from the world's
    lines of the ``telemetry.jsonl`` beside ``record``: its ticks' wall
    time, the commands' arrivals and the stalls, as the world's own summary
    makes them (of the times as the lines round them); what only the footer
    holds (the nodes' hosts, liveliness) is left out."""
    from auvhunt.fleet.recording import read_telemetry
    from auvhunt.fleet.telemetry import Telemetry
    from auvhunt.studies.metrics import NO_FOOTER, network_metrics

    tel = Telemetry(realtime=sc.run.clock == "realtime")
    lines: list[Any] = read_telemetry(record)  # checked field by field below
    for line in lines:
        if line.get("from") != "world":
            continue
        try:
            tel.observe(int(line["tick"]), float(line["tick_ms"]) / 1000.0,
                        {int(a): float(t) for a, t in line["arrival_ms"].items()},
                        [int(a) for a in line["late"]])
        except (ValueError, KeyError, TypeError, AttributeError):
            continue  # not a tick's line as the world writes it
    return network_metrics({**NO_FOOTER, "telemetry": tel.summary()})


def _warn_integrity(m: FleetMetrics) -> None:
    """The IntegrityWarning of a run whose nodes refused what the fleet's
    own never send (``metrics["security"]``)."""
    import warnings

    from auvhunt.studies.metrics import security_text

    warnings.warn(IntegrityWarning(security_text(m["security"])), stacklevel=4)  # launch's caller


def _refused_here(folder: Path) -> int:
    """The TLS sessions Zenoh refused at the nodes of a part without the
    recorder (its logs), warned of as an IntegrityWarning when any: where
    the world listens, outsiders knock."""
    import warnings

    from auvhunt.fleet.zenoh_log import refusals

    refused = refusals(folder / "logs")
    if n := refused["refused_sessions"]:
        warnings.warn(IntegrityWarning(
            f"Zenoh refused {n} TLS session(s) at this host's nodes (a certificate of another "
            f"CA?), the earliest: {refused['first']}; the run's metrics, on the recorder's "
            "host, count that host's only"), stacklevel=4)
    return n


def faults_elsewhere(sc: Scenario, nodes: dict[str, int]) -> list[str]:
    """The scenario's kills, pauses and cuts that fall to another part's
    launcher than this one (which ran ``nodes``): a kill or pause of a node
    it did not start, a cut where the world is not here."""
    return [f"{f.kind} of {f.node or f.netns + ' ' + f.device} at tick {f.at_tick}: by the "
            "launcher of the part that runs " + ("the world" if f.kind == "cut" else f.node)
            + ", in its faults.json"
            for f in sc.faults if (f.kind == "cut" and "world" not in nodes)
            or (f.kind in ("kill", "pause") and f.node not in nodes)]


def _record_and_metrics(sc: Scenario, record: Path, nodes: dict[str, int],
                        faults: list[Event], folder: Path) -> tuple[Record, FleetMetrics]:
    """The launched run's record, and its metrics.json and trajectory.png
    written in ``folder``; FleetError when the record holds no tick."""
    from auvhunt.fleet.zenoh_log import refusals
    from auvhunt.studies.metrics import fleet_metrics
    from auvhunt.studies.plots import trajectory_figure

    rec = Record.read(record)
    if not rec.ticks:  # every node ended well, yet nothing reached the record
        raise FleetError(f"the recorder wrote no tick of the run to {record}: it heard "
                         f"nothing from the world after the start; node logs in "
                         f"{folder}/logs")
    m = fleet_metrics(sc, rec, nodes, faults, refusals(folder / "logs"),
                      shown_overrides(sc))
    if elsewhere := faults_elsewhere(sc, nodes):
        m["faults_elsewhere"] = elsewhere
    write_json(folder / "metrics.json", m)
    trajectory_figure(rec, folder / "trajectory.png", run_title(rec, m, launched=True))
    return rec, m


def kept_clause(folder: Path, before: bool) -> str:
    """What a launch that ended badly leaves in ``folder``, as a clause that
    ends in ', ': the run from before (``before``: this one recorded no
    tick), the record so far, or nothing of a record ('' where none is
    made)."""
    from auvhunt.engine.record import holds_a_tick

    record = folder / "record.msgpack"
    if before:
        return "the run from before kept there, "
    if holds_a_tick(record):
        return f"record so far in {record}, "
    return "no tick recorded, " if record.is_file() else ""


def _not_to_the_end(res: Launched, folder: Path, before: bool) -> FleetError:
    """Why a launch's fleet did not run to the end: the nodes that failed
    and why, the TLS sessions Zenoh refused on this machine (a certificate
    of another CA), and what is kept where (``before``: the run from before,
    this one having recorded no tick)."""
    from auvhunt.fleet.zenoh_log import refusals

    detail = _failures(res.errors) or f"world exited with {res.world_rc}"
    kept = kept_clause(folder, before)
    refused = refusals(folder / "logs")
    why = (f"; Zenoh refused {refused['refused_sessions']} TLS session(s) here (a "
           f"certificate of another CA?), the first: {refused['first']}"
           if refused["refused_sessions"] else "")
    return FleetError(f"the fleet did not run to the end: {detail}{why}; {kept}node logs "
                      f"in {folder}/logs")


def ended(sc: Scenario, res: Launched, folder: Path, before: bool) -> Fleet:
    """A launch whose nodes have ended: its Fleet, with its metrics where
    the record is; FleetError if it did not run to the end (``before``:
    it recorded no tick, and the run from before was put back)."""
    if res.world_rc not in (0, None) or res.errors:
        raise _not_to_the_end(res, folder, before)
    if before:  # every node ended well, yet no tick came to the record
        raise FleetError(f"the recorder wrote no tick of the run; "
                         f"{kept_clause(folder, before)}node logs in {folder}/logs")
    bus = res.bus.summary() if res.bus is not None else None
    if "recorder" not in res.nodes:  # the metrics are made where the record is
        return Fleet(sc, folder, res.run_id, res.nodes, None, None, bus, _refused_here(folder))
    rec, m = _record_and_metrics(sc, res.record, res.nodes, res.faults, folder)
    if m["security"]["events"]:
        _warn_integrity(m)
    if res.fault_errors:
        raise FleetError(f"a scripted fault could not be carried out: "
                         f"{'; '.join(res.fault_errors)}; metrics in {folder}/metrics.json")
    return Fleet(sc, folder, res.run_id, res.nodes, rec, m, bus)



def interrupted(sc: Scenario, folder: Path) -> None:
    """A launch stopped by Ctrl-C, SIGTERM or SIGHUP (every node stopped):
    the run from before put back if it recorded no tick, else the metrics
    so far."""
    with _signals_held():  # a second Ctrl-C would leave no metrics
        if not take_back(folder):
            _partial_metrics(sc, folder)
