"""Task completion and the shape of the encircling formation."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TypedDict

import numpy as np

from auvhunt.scenarios.schema import TaskConfig


class FormationValues(TypedDict):
    """A ``Formation`` as an episode's metrics hold it."""

    centroid_error_m: float
    radius_mean_m: float
    radius_std_m: float
    max_gap_deg: float


@dataclass(frozen=True)
class Formation:
    centroid_error_m: float
    radius_mean_m: float
    radius_std_m: float
    max_gap_deg: float

    def as_dict(self) -> FormationValues:
        return {"centroid_error_m": self.centroid_error_m, "radius_mean_m": self.radius_mean_m,
                "radius_std_m": self.radius_std_m, "max_gap_deg": self.max_gap_deg}


def max_angular_gap_deg(hunters_m: np.ndarray, target_m: np.ndarray) -> float:
    """Largest gap between consecutive bearings of the hunters seen from the target.

    A gap under 180 degrees means the target lies strictly inside the hunters'
    convex hull; an even ring of n has gaps of 360/n.
    """
    if len(hunters_m) == 0:
        return 360.0
    rel = hunters_m - target_m
    ang = np.sort(np.arctan2(rel[:, 1], rel[:, 0]))
    gaps = np.diff(np.concatenate([ang, ang[:1] + 2 * np.pi]))
    return float(np.degrees(gaps.max()))


def formation(hunters_m: np.ndarray, target_m: np.ndarray) -> Formation:
    r = np.linalg.norm(hunters_m - target_m, axis=1)
    return Formation(
        centroid_error_m=float(np.linalg.norm(hunters_m.mean(axis=0) - target_m)),
        radius_mean_m=float(r.mean()), radius_std_m=float(r.std()),
        max_gap_deg=max_angular_gap_deg(hunters_m, target_m))


MIN_HUNTERS = 3  # fewer cannot hold the target inside their hull


def is_complete(hunters_m: np.ndarray, target_m: np.ndarray, task: TaskConfig) -> bool:
    """Paper's test (formation centre within 1 m) and a real encirclement.

    Every hunter within [1 - tol, 1 + tol] x R_T of the target, and the
    target inside the hunters' convex hull.
    """
    n = len(hunters_m)
    if n < MIN_HUNTERS:
        return False
    # Most ticks are far from done: a float pre-check (a third of the numpy
    # test's cost, every tick) settles those; the numpy test decides near the edge.
    xs, ys = hunters_m.T.tolist()
    tx, ty = target_m.tolist()
    if math.hypot(sum(xs) / n - tx, sum(ys) / n - ty) > task.centroid_tolerance_m + 1e-6:
        return False
    if np.linalg.norm(hunters_m.mean(axis=0) - target_m) > task.centroid_tolerance_m:
        return False
    r = np.linalg.norm(hunters_m - target_m, axis=1)
    lo = (1 - task.ring_tolerance) * task.hunt_radius_m
    hi = (1 + task.ring_tolerance) * task.hunt_radius_m
    if np.any(r < lo) or np.any(r > hi):
        return False
    return max_angular_gap_deg(hunters_m, target_m) < 180.0
