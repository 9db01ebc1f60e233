"""The acoustic medium between AUVs."""

from __future__ import annotations

import numpy as np

from channel.base import Channel
from channel.ideal import IdealChannel
from scenarios.schema import Scenario

MODELS = {"ideal": IdealChannel}


def make_channel(sc: Scenario, rng: np.random.Generator) -> Channel:
    return MODELS[sc.channel.model](sc.fleet.count, sc.comm_range_m, rng)
