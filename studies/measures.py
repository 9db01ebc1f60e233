"""Measures of a run, from its record's arrays: path lengths, heading
deflections, distances to the obstacles, when the target was first sensed,
the age of each AUV's target fix, the communication graph's connectivity;
``metrics`` builds an episode's metrics from them."""

from __future__ import annotations

import numpy as np

from auvhunt.channel.base import DELIVERED
from auvhunt.engine.record import Record
from auvhunt.world.safety import closest_in_step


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


def closest_obstacle_distance(pos_m: np.ndarray, obstacles_m: np.ndarray) -> float:
    """The smallest distance from any AUV to any obstacle centre over the
    run, the motion within each step included (``world.safety``: bodies move
    in straight lines between ticks), not only at the ticks."""
    r = pos_m[:, :, None, :] - obstacles_m[:, None, :, :]
    d2 = r[0, ..., 0] * r[0, ..., 0] + r[0, ..., 1] * r[0, ..., 1]
    if len(r) > 1:
        d2 = np.minimum(d2.min(), closest_in_step(r[:-1], r[1:]).min())
    return float(np.sqrt(d2.min()))


def centroid_step(pos_m: np.ndarray, target_m: np.ndarray, tol_m: float) -> int | None:
    """First step at which the formation centre is within ``tol_m`` of the
    target: the paper's completion test alone (section 4.1)."""
    err = np.linalg.norm(pos_m.mean(axis=1) - target_m, axis=1)
    hits = np.flatnonzero(err <= tol_m)
    return int(hits[0]) if len(hits) else None


def first_detection_tick(rec: Record, sense_m: float) -> int:
    """The first tick at which any AUV senses the target (K+1 if none does)."""
    d = np.linalg.norm(rec.positions - rec.targets[:, None, :], axis=2)
    hits = np.flatnonzero((d <= sense_m).any(axis=1))
    return int(hits[0]) if len(hits) else len(rec.ticks)


def deliveries(rec: Record) -> np.ndarray:
    """(m, 5) every delivered (packet, receiver): tick of arrival, sender,
    receiver, creation time s, arrival time s; in tick order."""
    rows = [(k, f.sender, f.receiver, f.created_s, f.arrival_s) for k, t in enumerate(rec.ticks)
            for f in t.fates.in_reach() if f.outcome == DELIVERED]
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
