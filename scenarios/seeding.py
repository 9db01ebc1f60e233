"""Random streams of a run, derived from the scenario seed (DESIGN: determinism).

Each role's stream is keyed by (role, index), so any process rebuilds its own
stream from the seed alone: the world node, the channel node and every agent
node draw exactly what the in-process runtime draws.
"""

from __future__ import annotations

import numpy as np

ROLE_WORLD, ROLE_CHANNEL, ROLE_AGENT = 0, 1, 2
# The world generator's draws (scenarios/generate.py), apart from the world's
# own stream so a scenario without a generator draws what it always did.
ROLE_GENERATE = 3


def stream(seed: int, role: int, index: int = 0) -> np.random.Generator:
    """The random stream of one role, rebuildable by any process from the seed."""
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(role, index)))
