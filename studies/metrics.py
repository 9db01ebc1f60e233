"""Episode metrics, computed from the record alone (so every runtime agrees)."""

from __future__ import annotations

from itertools import chain
from typing import Any

import numpy as np

from auvhunt.channel.base import OUTCOMES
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
        for f in t["fates"]:
            counts[OUTCOMES[f[3]]] += 1
            if f[3] == 0:  # delivered
                latency.append(f[5] - f[4])
    return {"sent": sum(len(t["sent"]) for t in rec.ticks),
            "mac_dropped": sum(len(t["mac_dropped"]) for t in rec.ticks),
            **counts,
            "latency_s": {"mean": float(np.mean(latency)) if latency else None,
                          "max": float(np.max(latency)) if latency else None}}


def estimation_metrics(rec: Record) -> dict[str, Any]:
    """RMS error of what the controllers used against the truth at the same tick."""
    rows: list[list[float]] = []   # [neighbour id, x, y], tick by tick
    row_ticks: list[int] = []      # the tick index of each belief, and its row count
    row_counts: list[int] = []
    own: list[list[float]] = []    # believed target [x, y]
    own_ticks: list[int] = []
    for k, t in enumerate(rec.ticks):
        for neighbours, target in t["beliefs"]:
            rows.extend(neighbours)
            row_ticks.append(k)
            row_counts.append(len(neighbours))
            if len(target) == 2:  # a lost agent believes nothing
                own.append(target)
                own_ticks.append(k)
    out: dict[str, Any] = {"neighbour_rmse_m": None, "target_rmse_m": None}
    if rows:
        a = np.fromiter(chain.from_iterable(rows), float, 3 * len(rows)).reshape(-1, 3)
        at = np.repeat(row_ticks, row_counts)
        d = a[:, 1:] - rec.positions[at, a[:, 0].astype(int)]
        out["neighbour_rmse_m"] = float(np.sqrt((d * d).sum(axis=1).mean()))
    if own:
        a = np.fromiter(chain.from_iterable(own), float, 2 * len(own)).reshape(-1, 2)
        d = a - rec.targets[own_ticks]
        out["target_rmse_m"] = float(np.sqrt((d * d).sum(axis=1).mean()))
    return out


def episode_metrics(sc: Scenario, rec: Record, completion_step: int | None,
                    compute_time_s: float) -> dict[str, Any]:
    pos, vel = rec.positions, rec.velocities
    active = np.array([t["active"] for t in rec.ticks], dtype=bool)
    live = active[-1]
    min_obs = None
    if sc.obstacles:
        min_obs = float(obstacle_distances(pos, rec.obstacles).min())
    form = formation(pos[-1][live], rec.targets[-1]) if live.any() else None
    return {
        "scenario": sc.run.name,
        "controller": sc.fleet.controller,
        "estimator": sc.fleet.estimator,
        "seed": sc.run.seed,
        "steps": len(rec.ticks) - 1,
        "completed": completion_step is not None,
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
        "channel": channel_metrics(rec),
        "estimation": estimation_metrics(rec),
        "events": [e for t in rec.ticks for e in t["events"]],
    }


def run_metrics(sc: Scenario, run: EngineRun) -> dict[str, Any]:
    """The metrics of an in-process episode."""
    return episode_metrics(sc, run.record, run.completion_step, run.compute_time_s)


def episode(sc: Scenario) -> dict[str, Any]:
    """Run one in-process episode and return its metrics."""
    return run_metrics(sc, run_episode(sc))


def fleet_metrics(sc: Scenario, rec: Record, nodes: dict[str, int]) -> dict[str, Any]:
    """The metrics of a launched fleet's record (its footer says how it ended),
    with what only a distributed run has: its nodes, the payloads they
    dropped as malformed, the clock, late and stale commands."""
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
    return m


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
