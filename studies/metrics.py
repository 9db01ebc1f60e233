"""Episode metrics, computed from the record alone (so every runtime agrees)."""

from __future__ import annotations

from itertools import chain
from typing import Any

import numpy as np

from auvhunt.channel.base import DELIVERED, OUTCOMES
from auvhunt.engine import EngineRun, run_episode
from auvhunt.engine.record import Record
from auvhunt.scenarios.schema import Scenario
from auvhunt.world.task import formation


def heading_deflections(vel_mps: np.ndarray) -> np.ndarray:
    """Per AUV, the number of steps whose heading turns by more than 90 degrees.

    ``vel_mps`` is (K+1, n, 2); a turn above 90 degrees is a negative dot
    product of consecutive velocities.
    """
    dots = (vel_mps[1:] * vel_mps[:-1]).sum(axis=2)
    return (dots < 0).sum(axis=0)


def path_lengths(pos_m: np.ndarray, window: list[int]) -> np.ndarray:
    """Per AUV, the path travelled during steps window[0] to window[1] inclusive.

    Step k moves an AUV from its position at t_k to the one at t_k+1 (eq. 1),
    so steps 20-40 are 21 moves, positions 20 to 41. The paper counts so:
    its largest per-AUV values, 62.9 m (Table 2) and 123.0 m (Table 3), reach
    V_max x 21 = 63 m and V_max x 41 = 123 m (docs/paper-notes.md, point 12).
    A window past the end of the run stops at its last position.
    """
    first, last = window
    end = min(last + 1, len(pos_m) - 1)
    if end <= first:
        return np.zeros(pos_m.shape[1])
    seg = np.diff(pos_m[first:end + 1], axis=0)
    return np.sqrt((seg * seg).sum(axis=2)).sum(axis=0)


def obstacle_distances(pos_m: np.ndarray, obstacles_m: np.ndarray) -> np.ndarray:
    """(K+1, n, m) distances from each AUV to each obstacle centre."""
    d = pos_m[:, :, None, :] - obstacles_m[:, None, :, :]
    return np.sqrt((d * d).sum(axis=3))


def centroid_step(pos_m: np.ndarray, target_m: np.ndarray, tol_m: float) -> int | None:
    """First step at which the formation centre is within ``tol_m`` of the
    target: the paper's completion test alone (section 4.1)."""
    err = np.linalg.norm(pos_m.mean(axis=1) - target_m, axis=1)
    hits = np.flatnonzero(err <= tol_m)
    return int(hits[0]) if len(hits) else None


def channel_metrics(rec: Record) -> dict[str, Any]:
    """Packets on the air, and the fate of each (packet, receiver) pair."""
    counts = dict.fromkeys(OUTCOMES, 0)
    latency = []
    for t in rec.ticks:
        for f in t.fates:
            counts[OUTCOMES[f.outcome]] += 1
            if f.outcome == DELIVERED and f.arrival_s is not None:
                latency.append(f.arrival_s - f.created_s)
    return {"sent": sum(len(t.sent) for t in rec.ticks),
            "mac_dropped": sum(len(t.mac_dropped) for t in rec.ticks),
            **counts,
            "latency_s": {"mean": float(np.mean(latency)) if latency else None,
                          "max": float(np.max(latency)) if latency else None}}


def first_detection_tick(rec: Record, sense_m: float) -> int:
    """The first tick at which any AUV senses the target (K+1 if none does)."""
    d = np.linalg.norm(rec.positions - rec.targets[:, None, :], axis=2)
    hits = np.flatnonzero((d <= sense_m).any(axis=1))
    return int(hits[0]) if len(hits) else len(rec.ticks)


def estimation_metrics(rec: Record, first_detection: int = 0) -> dict[str, Any]:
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
    out: dict[str, Any] = {"neighbour_rmse_m": None, "target_rmse_m": None,
                           "target_rmse_before_detection_m": None,
                           "target_rmse_after_detection_m": None}
    if rows:
        a = np.fromiter(chain.from_iterable(rows), float, 3 * len(rows)).reshape(-1, 3)
        at = np.repeat(row_ticks, row_counts)
        d = a[:, 1:] - rec.positions[at, a[:, 0].astype(int)]
        out["neighbour_rmse_m"] = float(np.sqrt((d * d).sum(axis=1).mean()))
    if own:
        a = np.fromiter(chain.from_iterable(own), float, 2 * len(own)).reshape(-1, 2)
        d = a - rec.targets[own_ticks]
        sq = (d * d).sum(axis=1)
        out["target_rmse_m"] = float(np.sqrt(sq.mean()))
        # before and after the fleet's first detection: the a-priori start is
        # all an AUV has until then, whatever the channel
        after = np.asarray(own_ticks) >= first_detection
        for name, part in (("before", ~after), ("after", after)):
            out[f"target_rmse_{name}_detection_m"] = (float(np.sqrt(sq[part].mean()))
                                                      if part.any() else None)
    return out


def deliveries(rec: Record) -> np.ndarray:
    """(m, 5) every delivered (packet, receiver): tick of arrival, sender,
    receiver, creation time s, arrival time s; in tick order."""
    rows = [(k, f.sender, f.receiver, f.created_s, f.arrival_s) for k, t in enumerate(rec.ticks)
            for f in t.fates if f.outcome == DELIVERED]
    return np.array(rows, dtype=float).reshape(-1, 5)


def target_fix_ages(rec: Record, sense_m: float,
                    delivered: np.ndarray | None = None) -> np.ndarray:
    """(K+1, n) age in s of the freshest target fix each AUV holds at each
    tick (its age of information, AoI), NaN before its first fix.

    Rebuilt from the record, whatever the estimator: an AUV's fix is fresh
    when it senses the target itself (within ``sense_m`` at that tick), and
    a delivered packet carries the fix its sender held when it made the
    packet; an AUV keeps the freshest it has (as agents/estimation.py does).
    """
    d = deliveries(rec) if delivered is None else delivered
    times = np.array([t.t for t in rec.ticks])
    dt = float(rec.header["dt_s"])
    sees = np.linalg.norm(rec.positions - rec.targets[:, None, :], axis=2) <= sense_m
    held = np.full(sees.shape, np.nan)  # time of the fix held, per tick and AUV
    fix = np.full(sees.shape[1], np.nan)
    bounds = np.searchsorted(d[:, 0], np.arange(len(times) + 1))
    senders, receivers = d[:, 1].astype(int), d[:, 2].astype(int)
    made = np.rint(d[:, 3] / dt).astype(int)
    for k in range(len(times)):
        a, b = bounds[k], bounds[k + 1]
        if b > a:  # fmax keeps the fresher of two and ignores a missing one
            np.fmax.at(fix, receivers[a:b], held[made[a:b], senders[a:b]])
        fix[sees[k]] = times[k]
        held[k] = fix
    return times[:, None] - held


def algebraic_connectivity(rec: Record, memory_s: float,
                           delivered: np.ndarray | None = None) -> np.ndarray:
    """(K+1,) algebraic connectivity (Fiedler's lambda_2 of the graph
    Laplacian) of the communication graph at each tick: AUVs i and j are
    linked while a packet of one reached the other within the last
    ``memory_s`` (the neighbour timeout). 0 means the fleet is split."""
    d = deliveries(rec) if delivered is None else delivered
    times = np.array([t.t for t in rec.ticks])
    n = len(rec.ticks[0].active)
    last = np.full((n, n), -np.inf)  # last delivery time between each pair
    adj = np.zeros((len(times), n, n))
    bounds = np.searchsorted(d[:, 0], np.arange(len(times) + 1))
    s_, r_ = d[:, 1].astype(int), d[:, 2].astype(int)
    for k in range(len(times)):
        a, b = bounds[k], bounds[k + 1]
        np.maximum.at(last, (s_[a:b], r_[a:b]), d[a:b, 4])
        np.maximum.at(last, (r_[a:b], s_[a:b]), d[a:b, 4])
        adj[k] = last >= times[k] - memory_s
    idx = np.arange(n)
    adj[:, idx, idx] = 0.0
    lap = -adj
    lap[:, idx, idx] = adj.sum(axis=2)
    lam = np.linalg.eigvalsh(lap)[:, 1] if n > 1 else np.zeros(len(times))
    return np.where(lam > 1e-9, lam, 0.0)


def stragglers(pos_m: np.ndarray, range_m: float) -> int:
    """AUVs more than ``range_m`` from every other one (at one instant)."""
    if len(pos_m) < 2:
        return 0
    d = np.linalg.norm(pos_m[:, None, :] - pos_m[None, :, :], axis=2)
    np.fill_diagonal(d, np.inf)
    return int((d.min(axis=1) > range_m).sum())


def weak_comm_metrics(sc: Scenario, rec: Record) -> dict[str, Any]:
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


def safety_metrics(rec: Record) -> dict[str, Any]:
    """How many contacts began (collisions, safety-distance breaches; see
    ``world.SafetyWatch``) and the tick of the first of each kind; of the
    collisions, how many were between two hulls (``hull_contacts``) and how
    many a hull on an obstacle (``obstacle_contacts``)."""
    out: dict[str, Any] = {}
    for kind, name in (("collision", "collisions"), ("safety_breach", "breaches")):
        ticks = [e["tick"] for t in rec.ticks for e in t.events if e["event"] == kind]
        out[name] = len(ticks)
        out[f"first_{kind}_tick"] = min(ticks) if ticks else None
    hulls = sum(e["event"] == "collision" and "other_agent" in e
                for t in rec.ticks for e in t.events)
    out["hull_contacts"] = hulls
    out["obstacle_contacts"] = out["collisions"] - hulls
    return out


def episode_metrics(sc: Scenario, rec: Record, completion_step: int | None,
                    compute_time_s: float) -> dict[str, Any]:
    pos, vel = rec.positions, rec.velocities
    active = np.array([t.active for t in rec.ticks], dtype=bool)
    live = active[-1]
    min_obs = None
    if rec.obstacles.shape[1]:  # the record's: a generated world has its own
        min_obs = float(obstacle_distances(pos, rec.obstacles).min())
    form = formation(pos[-1][live], rec.targets[-1]) if live.any() else None
    safety = safety_metrics(rec)
    sense_m = sc.world.target_range_m or sc.fleet.sensing_range_m
    first_seen = first_detection_tick(rec, sense_m)
    return {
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
        "path_length_m": float(path_lengths(pos, sc.metrics.path_window).mean()),
        # from the start to the position at completion: the moves of steps 0 .. c - 1
        "path_to_completion_m": float(path_lengths(
            pos, [0, (completion_step if completion_step is not None else len(pos) - 1) - 1]
        ).mean()),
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


def outcome_text(m: dict[str, Any]) -> str:
    """How an episode ended, in a few words, from its metrics: a capture with
    a collision or a safety breach is not called safe."""
    s = m.get("safety", {})
    if not m.get("completed"):
        verdict = f"not completed in {m['steps']} steps"
    elif m.get("completed_safely"):
        verdict = f"completed safely at step {m['completion_step']}"
    else:
        verdict = f"completed at step {m['completion_step']}, not safely"
    harm = [f"{s[k]} {name}" for k, name in (("hull_contacts", "hull contacts"),
                                             ("obstacle_contacts", "obstacle contacts"),
                                             ("breaches", "safety breaches")) if s.get(k)]
    return verdict + (f" ({', '.join(harm)})" if harm else "")


def run_metrics(sc: Scenario, run: EngineRun) -> dict[str, Any]:
    """The metrics of an in-process episode."""
    return episode_metrics(sc, run.record, run.completion_step, run.compute_time_s)


def episode(sc: Scenario) -> dict[str, Any]:
    """Run one in-process episode and return its metrics."""
    return run_metrics(sc, run_episode(sc))


def fleet_metrics(sc: Scenario, rec: Record, nodes: dict[str, int],
                  faults: list[dict[str, Any]] | None = None) -> dict[str, Any]:
    """The metrics of a launched fleet's record (its footer says how it ended),
    with what only a distributed run has: its nodes, the payloads they
    dropped as malformed, the clock, late and stale commands, and what the
    nodes refused as repeats (a second command of a tick, a second message
    of a key and tick) or as not the world's (an 'end' or 'abort')."""
    foot = rec.footer or {}
    m = episode_metrics(sc, rec, foot.get("completion_step"),
                        float(foot.get("compute_time_s", 0.0)))
    m["runtime"] = "distributed"
    m["nodes"] = nodes
    m["malformed_dropped"] = foot.get("dropped", {})
    m["clock"] = sc.run.clock
    # real-time clock: commands not in by the end of their tick, and those
    # that came after it (always 0 in lockstep)
    m["late_commands"] = sum(e["event"] == "command_late" for e in m["events"])
    m["stale_commands"] = int(foot.get("stale_commands", 0))
    # what peers other than the fleet's own nodes may have sent (docs/distributed.md)
    m["duplicate_commands"] = int(sum(foot.get("duplicate_commands", [])))
    m["duplicates"] = foot.get("duplicates", {})
    m["foreign_ctl"] = int(sum(foot.get("foreign_ctl", {}).values()))
    m["network"] = network_metrics(foot)
    m["security"] = security_metrics(m)
    # what the launcher did to its nodes and links (the scenario's faults),
    # among the world's events by tick
    m["faults"] = list(faults or [])
    m["events"] = sorted(m["events"] + m["faults"], key=lambda e: e["tick"])
    return m


def security_metrics(m: dict[str, Any]) -> dict[str, Any]:
    """What the nodes refused that the fleet's own nodes never send: a second
    command of a tick, a second message of a key and tick, a payload that is
    not a message, a control message not signed by the world. Each is the
    trace of another process putting on the fleet's keys (or of a node run
    twice); ``events`` is their sum, 0 in a clean run."""
    out = {"duplicate_commands": int(m["duplicate_commands"]),
           "duplicate_messages": int(sum(m["duplicates"].values())),
           "malformed": int(sum(m["malformed_dropped"].values())),
           "foreign_ctl": int(m["foreign_ctl"])}
    return {**out, "events": sum(out.values())}


def security_text(s: dict[str, Any]) -> str:
    """The security block in one line, for the end of a launch."""
    return (f"{s['events']} integrity event(s): {s['duplicate_commands']} second command(s) "
            f"of a tick, {s['duplicate_messages']} repeated message(s), {s['malformed']} "
            f"malformed payload(s), {s['foreign_ctl']} control message(s) not from the "
            "world; another process may be putting on the fleet's keys (docs/distributed.md, "
            "secure mode)")


def network_metrics(foot: dict[str, Any]) -> dict[str, Any]:
    """The world's telemetry (fleet/telemetry.py) from a record's footer, with
    a summary per host (the address each node reached the world from): its
    agents, when their commands reached the world (the worst mean and the
    worst max, ms after the tick's start), and the stalls that waited for one
    of its nodes (as the channel saw them when it saw them first)."""
    tel = foot.get("telemetry") or {}
    hosts = foot.get("host") or {}
    arrival = tel.get("command_arrival_ms", {})
    events = tel.get("events", [])
    stalls = [e for e in events if e.get("event") == "stall"]
    by_host: dict[str, dict[str, Any]] = {}
    for node, host in sorted(hosts.items()):
        role, _, index = node.partition("/")
        part = by_host.setdefault(host or "?", {"nodes": [], "arrival_mean_ms": None,
                                                "arrival_max_ms": None, "stalls": 0,
                                                "stalled_s": 0.0})
        name = f"agent {index}" if role == "agent" else role
        part["nodes"].append(name)
        a = arrival.get(index) if role == "agent" else None
        for key, field_ in (("arrival_mean_ms", "mean"), ("arrival_max_ms", "max")):
            if a and a.get(field_) is not None:
                part[key] = max(part[key] or 0.0, a[field_])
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


def flat_metrics(m: dict[str, Any]) -> dict[str, Any]:
    """An episode's metrics as one row: nested dicts as dotted keys
    (``channel.delivered``), the same columns for every run (a run without a
    final formation has its four columns empty); the seed is the study's
    column, not repeated."""
    out: dict[str, Any] = {}

    def walk(d: dict[str, Any], prefix: str) -> None:
        for key, value in d.items():
            if key == "formation" and not prefix and value is None:
                value = dict.fromkeys(FORMATION_KEYS)
            if isinstance(value, dict) and value:
                walk(value, f"{prefix}{key}.")
            else:
                out[f"{prefix}{key}"] = value

    walk({k: v for k, v in m.items() if k != "seed"}, "")
    return out


def nested_metrics(row: dict[str, Any], columns: Any) -> dict[str, Any]:
    """The inverse of ``flat_metrics`` for the metric ``columns`` of a row."""
    out: dict[str, Any] = {}
    for col in columns:
        node = out
        *parents, leaf = col.split(".")
        for p in parents:
            node = node.setdefault(p, {})
        node[leaf] = row[col]
    if isinstance(out.get("formation"), dict) and all(
            v is None for v in out["formation"].values()):
        out["formation"] = None
    return out
