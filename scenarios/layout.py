"""Start positions of the fleet (the paper says only "near the origin")."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from auvhunt.scenarios.schema import FleetConfig

GRID_COLUMNS = 4


def start_positions(fleet: FleetConfig, rng: np.random.Generator | None) -> np.ndarray:
    """(n, 2) start positions: explicit ones, or a 4-column grid round the centre.

    With ``rng`` each position gets a uniform offset of at most
    ``start_jitter_m`` per axis; without it, the nominal grid is returned.
    """
    if fleet.start_positions_m:
        return np.array(fleet.start_positions_m, dtype=float)
    n = fleet.count
    idx = np.arange(n)
    rows = (n + GRID_COLUMNS - 1) // GRID_COLUMNS
    cols = min(n, GRID_COLUMNS)
    grid = np.stack([idx % GRID_COLUMNS - (cols - 1) / 2,
                     idx // GRID_COLUMNS - (rows - 1) / 2], axis=1)
    pos = np.asarray(fleet.start_center_m, dtype=float) + fleet.start_spacing_m * grid
    if rng is not None and fleet.start_jitter_m > 0:
        pos = pos + rng.uniform(-fleet.start_jitter_m, fleet.start_jitter_m, size=pos.shape)
    return pos
