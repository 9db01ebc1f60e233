"""Episode metrics, computed from the record alone (so every runtime agrees),
as the types of ``studies.results``; the measures they are made of live in
``studies.measures`` (importable from here too)."""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from itertools import chain
from typing import TYPE_CHECKING, cast

import numpy as np

from auvhunt.channel.base import DELIVERED, OUTCOMES
from auvhunt.engine import EngineRun, run_episode
from auvhunt.engine.record import Footer, Record
from auvhunt.messages import Event, JsonMap, Row, TelemetrySummary, Value
from auvhunt.scenarios.schema import Scenario
from auvhunt.studies.measures import (
    algebraic_connectivity,
    centroid_step,
    closest_obstacle_distance,
    deliveries,
    first_detection_tick,
    heading_deflections,
    path_lengths,
    stragglers,
    target_fix_ages,
)
from auvhunt.studies.results import (
    ChannelMetrics,
    EpisodeMetrics,
    EstimationMetrics,
    FleetMetrics,
    HostMetrics,
    NetworkMetrics,
    RefusedCounts,
    SafetyMetrics,
    SecurityMetrics,
    WeakCommMetrics,
    no_packets,
)
from auvhunt.world.task import formation

if TYPE_CHECKING:
    from auvhunt.fleet.zenoh_log import ZenohRefusals


def channel_metrics(rec: Record) -> ChannelMetrics:
    """Packets on the air, and the fate of each (packet, receiver) pair."""
    counts = no_packets()
    counts["sent"] = sum(len(t.sent) for t in rec.ticks)
    counts["mac_dropped"] = sum(len(t.mac_dropped) for t in rec.ticks)
    latency = []
    for t in rec.ticks:
        counts["lost_range"] += t.fates.lost_range()  # runs, not expanded
        for f in t.fates.in_reach():
            counts[OUTCOMES[f.outcome]] += 1
            if f.outcome == DELIVERED and f.arrival_s is not None:
                latency.append(f.arrival_s - f.created_s)
    return {**counts, "latency_s": {"mean": float(np.mean(latency)) if latency else None,
                                    "max": float(np.max(latency)) if latency else None}}


def _rms(sq: np.ndarray) -> float | None:
    return float(np.sqrt(sq.mean())) if sq.size else None


def estimation_metrics(rec: Record, first_detection: int = 0) -> EstimationMetrics:
    """RMS error of what the controllers used against the truth at the same
    tick; the target's also before and after ``first_detection`` (a tick)."""
    rows: list[list[float]] = []   # [neighbour id, x, y], tick by tick
    row_ticks: list[int] = []      # the tick index of each belief, and its row count
    row_counts: list[int] = []
    own: list[list[float]] = []    # believed target [x, y]
    own_ticks: list[int] = []
    for k, t in enumerate(rec.ticks):
        for neighbours, target in t.beliefs:
            rows.extend(neighbours)
            row_ticks.append(k)
            row_counts.append(len(neighbours))
            if len(target) == 2:  # a lost agent believes nothing
                own.append(target)
                own_ticks.append(k)
    out: EstimationMetrics = {"neighbour_rmse_m": None, "target_rmse_m": None,
                              "target_rmse_before_detection_m": None,
                              "target_rmse_after_detection_m": None}
    if rows:
        a = np.fromiter(chain.from_iterable(rows), float, 3 * len(rows)).reshape(-1, 3)
        at = np.repeat(row_ticks, row_counts)
        d = a[:, 1:] - rec.positions[at, a[:, 0].astype(int)]
        out["neighbour_rmse_m"] = _rms((d * d).sum(axis=1))
    if own:
        a = np.fromiter(chain.from_iterable(own), float, 2 * len(own)).reshape(-1, 2)
        d = a - rec.targets[own_ticks]
        sq = (d * d).sum(axis=1)
        out["target_rmse_m"] = _rms(sq)
        # before and after the fleet's first detection: the a-priori start is
        # all an AUV has until then, whatever the channel
        after = np.asarray(own_ticks) >= first_detection
        out["target_rmse_before_detection_m"] = _rms(sq[~after])
        out["target_rmse_after_detection_m"] = _rms(sq[after])
    return out


def weak_comm_metrics(sc: Scenario, rec: Record) -> WeakCommMetrics:
    """Age of the target fix, the communication graph's connectivity, the
    stragglers at the end (docs/robustness.md defines each, with sources)."""
    d = deliveries(rec)
    ages = target_fix_ages(rec, sc.world.target_range_m or sc.fleet.sensing_range_m, d)
    seen = ages[~np.isnan(ages)]
    memory = sc.fleet.neighbour_timeout_s
    times = np.array([t.t for t in rec.ticks])
    # once the graph's memory has filled (before it, links are still forming)
    lam = algebraic_connectivity(rec, memory, d)[times >= min(memory, times[-1])]
    live = np.array(rec.ticks[-1].active, dtype=bool)
    return {
        "target_aoi_s": {"mean": float(seen.mean()) if seen.size else None,
                         "max": float(seen.max()) if seen.size else None,
                         "no_fix_share": float(np.isnan(ages).mean())},
        "connectivity": {"mean": float(lam.mean()), "min": float(lam.min()),
                         "connected_share": float((lam > 0).mean())},
        "stragglers": stragglers(rec.positions[-1][live], sc.fleet.sensing_range_m),
    }


def safety_metrics(rec: Record) -> SafetyMetrics:
    """How many contacts began (collisions, safety-distance breaches; see
    ``world.safety.SafetyWatch``) and the tick of the first of each kind; of the
    collisions, how many were between two hulls (``hull_contacts``) and how
    many a hull on an obstacle (``obstacle_contacts``)."""
    hits, breaches = ([e["tick"] for t in rec.ticks for e in t.events if e["event"] == kind]
                      for kind in ("collision", "safety_breach"))
    hulls = sum(e["event"] == "collision" and "other_agent" in e
                for t in rec.ticks for e in t.events)
    return {"collisions": len(hits), "first_collision_tick": min(hits, default=None),
            "breaches": len(breaches), "first_safety_breach_tick": min(breaches, default=None),
            "hull_contacts": hulls, "obstacle_contacts": len(hits) - hulls}


def episode_metrics(sc: Scenario, rec: Record, completion_step: int | None,
                    compute_time_s: float,
                    overrides: dict[str, str] | None = None) -> EpisodeMetrics:
    """An episode's metrics from its record; ``overrides`` (what the
    scenario changes from its file) kept with them when given."""
    pos, vel = rec.positions, rec.velocities
    active = np.array([t.active for t in rec.ticks], dtype=bool)
    live = active[-1]
    min_obs = None
    if rec.obstacles.shape[1]:  # the record's: a generated world has its own
        min_obs = closest_obstacle_distance(pos, rec.obstacles)
    form = formation(pos[-1][live], rec.targets[-1]) if live.any() else None
    safety = safety_metrics(rec)
    sense_m = sc.world.target_range_m or sc.fleet.sensing_range_m
    first_seen = first_detection_tick(rec, sense_m)
    m: EpisodeMetrics = {
        "scenario": sc.run.name,
        "controller": sc.fleet.controller,
        "estimator": sc.fleet.estimator,
        "seed": sc.run.seed,
        "steps": len(rec.ticks) - 1,
        "completed": completion_step is not None,
        # the headline: captured with no collision of any kind and no
        # safety-distance breach over the whole run
        "completed_safely": (completion_step is not None and safety["collisions"] == 0
                             and safety["breaches"] == 0),
        "completion_step": completion_step,
        "centroid_step": centroid_step(pos[:, live] if live.any() else pos, rec.targets,
                                       sc.task.centroid_tolerance_m),
        "min_obstacle_distance_m": min_obs,
        # None: the run ended before the window's last move (not the path of
        # part of the window under its name, nor 0 m)
        "path_length_m": None if len(pos) - 1 < sc.metrics.path_window[1] + 1 else float(
            path_lengths(pos, sc.metrics.path_window).mean()),
        # from the start to the position at completion: the moves of steps
        # 0 .. c - 1 (None: the run did not complete)
        "path_to_completion_m": None if completion_step is None else float(
            path_lengths(pos, [0, completion_step - 1]).mean()),
        "heading_deflections": float(heading_deflections(vel).mean()),
        "compute_time_s": compute_time_s,
        "formation": None if form is None else form.as_dict(),
        "live_auvs": int(live.sum()),
        # the first tick any AUV sensed the target itself (None: none ever did)
        "first_detection_tick": first_seen if first_seen < len(rec.ticks) else None,
        "safety": safety,
        "channel": channel_metrics(rec),
        "estimation": estimation_metrics(rec, first_seen),
        **weak_comm_metrics(sc, rec),
        "events": [e for t in rec.ticks for e in t.events],
    }
    if overrides is not None:
        m["overrides"] = overrides
    return m


def outcome_text(m: EpisodeMetrics) -> str:
    """How an episode ended, in a few words, from its metrics: a capture with
    a collision or a safety breach is not called safe."""
    s = m.get("safety")
    if not m.get("completed"):
        verdict = f"not completed in {m['steps']} steps"
    elif m.get("completed_safely"):
        verdict = f"completed safely at step {m['completion_step']}"
    else:
        verdict = f"completed at step {m['completion_step']}, not safely"
    harm = [] if s is None else [
        f"{n} {one if n == 1 else many}" for n, one, many in (
            (s.get("hull_contacts"), "hull contact", "hull contacts"),
            (s.get("obstacle_contacts"), "obstacle contact", "obstacle contacts"),
            (s.get("breaches"), "safety breach", "safety breaches")) if n]
    return verdict + (f" ({', '.join(harm)})" if harm else "")


def run_metrics(sc: Scenario, run: EngineRun,
                overrides: dict[str, str] | None = None) -> EpisodeMetrics:
    """The metrics of an in-process episode."""
    return episode_metrics(sc, run.record, run.completion_step, run.compute_time_s,
                           overrides)


def episode(sc: Scenario) -> EpisodeMetrics:
    """Run one in-process episode and return its metrics."""
    return run_metrics(sc, run_episode(sc))


# A run cut short (Ctrl-C): no world's end, no node's counts.
NO_FOOTER: Footer = {"type": "none", "dropped": {}, "duplicates": {}, "foreign_ctl": {},
                     "host": {}, "node_events": {}}


def fleet_metrics(sc: Scenario, rec: Record, nodes: dict[str, int],
                  faults: list[Event] | None = None,
                  zenoh: ZenohRefusals | None = None,
                  overrides: dict[str, str] | None = None) -> FleetMetrics:
    """The metrics of a launched fleet's record (its footer says how it ended),
    with what only a distributed run has: its nodes, the payloads they
    dropped as malformed, the clock, late and stale commands, what the
    nodes refused as repeats (a second command of a tick, a second message
    of a key and tick) or as not the world's (an 'end' or 'abort'), and
    the TLS sessions Zenoh refused (``zenoh``, from the node logs:
    fleet/zenoh_log.py); ``overrides`` kept as ``episode_metrics`` keeps them."""
    foot = rec.footer or NO_FOOTER
    m = episode_metrics(sc, rec, foot.get("completion_step"),
                        float(foot.get("compute_time_s", 0.0)), overrides)
    # what peers other than the fleet's own nodes may have sent (docs/distributed.md)
    refused: RefusedCounts = {
        "duplicate_commands": int(sum(foot.get("duplicate_commands", []))),
        "duplicates": foot.get("duplicates", {}), "malformed_dropped": foot.get("dropped", {}),
        "foreign_ctl": int(sum(foot.get("foreign_ctl", {}).values())),
        "impostor_commands": int(sum(foot.get("impostor_commands", []))),
        "impostors_by_agent": {f"agent {i}": int(c) for i, c in
                               enumerate(foot.get("impostor_commands", [])) if c},
        "duplicate_identities": list(foot.get("duplicate_identities", [])),
        "refused_sessions": zenoh["refused_sessions"] if zenoh else 0,
        "zenoh_refusal": zenoh["first"] if zenoh else ""}
    out: FleetMetrics = {
        **m, "runtime": "distributed", "nodes": nodes,
        "malformed_dropped": refused["malformed_dropped"], "clock": sc.run.clock,
        # real-time clock: commands not in by the end of their tick, and those
        # that came after it (always 0 in lockstep)
        "late_commands": sum(e["event"] == "command_late" for e in m["events"]),
        "stale_commands": int(foot.get("stale_commands", 0)),
        "auvs_lost": sum(e["event"] == "agent_lost" for e in m["events"]),
        "auvs_regained": sum(e["event"] == "agent_regained" for e in m["events"]),
        "duplicate_commands": refused["duplicate_commands"],
        "duplicates": refused["duplicates"], "foreign_ctl": refused["foreign_ctl"],
        "network": network_metrics(foot), "security": security_metrics(refused),
        # what the launcher did to its nodes and links (the scenario's faults),
        # among the world's events by tick
        "faults": list(faults or [])}
    out["events"] = sorted(m["events"] + out["faults"], key=lambda e: e["tick"])
    return out


def security_metrics(m: RefusedCounts) -> SecurityMetrics:
    """What the nodes refused that the fleet's own nodes never send: a second
    command of a tick, a second message of a key and tick, a payload that is
    not a message, a control message not signed by the world; and the TLS
    sessions Zenoh refused. Each is the
    trace of another process on the fleet's network or keys (or of a node run
    twice); ``events`` is their sum, 0 in a clean run."""
    counts = (int(m["duplicate_commands"]), int(sum(m["duplicates"].values())),
              int(sum(m["malformed_dropped"].values())), int(m["foreign_ctl"]),
              int(m["impostor_commands"]), int(m["refused_sessions"]))
    twice = list(m["duplicate_identities"])
    return {"duplicate_commands": counts[0], "duplicate_messages": counts[1],
            "malformed": counts[2], "foreign_ctl": counts[3], "impostor_commands": counts[4],
            "impostors_by_agent": dict(m["impostors_by_agent"]),
            "duplicate_identities": twice, "refused_sessions": counts[5],
            "zenoh_refusal": m["zenoh_refusal"],
            "events": sum(counts) + len(twice)}


def security_text(s: SecurityMetrics) -> str:
    """The security block in one line, for the end of a launch."""
    return (f"{s['events']} integrity event(s): {s['duplicate_commands']} second command(s) "
            f"of a tick, {s['duplicate_messages']} repeated message(s), {s['malformed']} "
            f"malformed payload(s), {s['foreign_ctl']} control message(s) not from the "
            f"world, {s['impostor_commands']} command(s) not signed by their agent"
            + (f" ({', '.join(f'{a}: {c}' for a, c in s['impostors_by_agent'].items())})"
               if s["impostors_by_agent"] else "")
            + (f"; a second peer of {', '.join(s['duplicate_identities'])}"
               if s["duplicate_identities"] else "")
            + (f"; Zenoh refused {s['refused_sessions']} TLS session(s) (earliest: "
               f"{s['zenoh_refusal']})" if s["refused_sessions"] else "")
            + "; another process may be on the fleet's network or keys (docs/distributed.md, "
            "secure mode)")


def _worst(held: float | None, seen: float | None) -> float | None:
    return held if seen is None else max(held or 0.0, seen)


def network_metrics(foot: Footer) -> NetworkMetrics:
    """The world's telemetry (fleet/telemetry.py) from a record's footer, with
    a summary per host (the address each node reached the world from): its
    agents, when their commands reached the world (the worst mean and the
    worst max, ms after the tick's start), and the stalls that waited for one
    of its nodes (as the channel saw them when it saw them first)."""
    tel: TelemetrySummary = foot.get("telemetry") or {}
    arrival = tel.get("command_arrival_ms", {})
    events = tel.get("events", [])
    stalls = [e for e in events if e.get("event") == "stall"]
    by_host: dict[str, HostMetrics] = {}
    for node, host in sorted((foot.get("host") or {}).items()):
        role, _, index = node.partition("/")
        part = by_host.setdefault(host or "?", {"nodes": [], "arrival_mean_ms": None,
                                                "arrival_max_ms": None, "stalls": 0,
                                                "stalled_s": 0.0})
        part["nodes"].append(f"agent {index}" if role == "agent" else role)
        a = arrival.get(index) if role == "agent" else None
        if a:
            part["arrival_mean_ms"] = _worst(part["arrival_mean_ms"], a.get("mean"))
            part["arrival_max_ms"] = _worst(part["arrival_max_ms"], a.get("max"))
    # A stall the channel saw begin first (it waited for some agents' packets,
    # so every inbox came late) names its cause better than the world's view.
    chan = (foot.get("node_events") or {}).get("channel/0", [])
    for e in stalls:
        cause = [c for c in chan if c.get("event") == "stall"
                 and c["tick"] <= e["until_tick"] and c["until_tick"] >= e["tick"] - 1]
        waited = sorted({a for c in cause for a in c["waited_for"]})
        if waited:
            e["channel_waited_for"] = waited
    for part in by_host.values():
        mine = [e for e in stalls if set(e.get("channel_waited_for") or
                                         e.get("waited_for", [])) & set(part["nodes"])]
        part["stalls"] = len(mine)
        part["stalled_s"] = round(sum(e["wall_s"] for e in mine), 3)
    return {"stalls": stalls, "liveliness": [e for e in events if e not in stalls],
            "tick_ms": tel.get("tick_ms"), "command_arrival_ms": arrival,
            "by_host": by_host}


FORMATION_KEYS = ("centroid_error_m", "radius_mean_m", "radius_std_m", "max_gap_deg")


def _value(v: object) -> Value:
    if v is None or isinstance(v, (bool, int, float, str, list)):
        return v
    raise TypeError(f"a metric that is not a table value: {v!r}")


def flat_metrics(m: EpisodeMetrics) -> Row:
    """An episode's metrics as one row: nested maps as dotted keys
    (``channel.delivered``), the same columns for every run (a run without a
    final formation has its four columns empty); the seed is the study's
    column, not repeated."""
    out: Row = {}

    def walk(d: Mapping[str, object], prefix: str) -> None:
        for key, value in d.items():
            if key == "formation" and not prefix and value is None:
                value = dict.fromkeys(FORMATION_KEYS)
            if isinstance(value, dict):
                walk(value, f"{prefix}{key}.")
            elif key != "seed" or prefix:
                out[f"{prefix}{key}"] = _value(value)

    walk(m, "")
    return out


def nested_metrics(row: Row, columns: Iterable[str]) -> EpisodeMetrics:
    """The inverse of ``flat_metrics`` for the metric ``columns`` of a row:
    the metrics of a run as its table holds them (a table written by an
    older version may lack keys, which ``montecarlo.summarise`` reads with
    ``get``)."""
    out: JsonMap = {}
    for col in columns:
        node = out
        *parents, leaf = col.split(".")
        for p in parents:
            child = node.setdefault(p, {})
            if not isinstance(child, dict):
                raise ValueError(f"column {col!r}: {p!r} is a value, not a table of them")
            node = child
        node[leaf] = row[col]
    form = out.get("formation")
    if isinstance(form, dict) and all(v is None for v in form.values()):
        out["formation"] = None
    return cast("EpisodeMetrics", out)  # the table's columns are the metrics' keys
