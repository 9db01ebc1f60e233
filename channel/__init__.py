"""The acoustic medium between AUVs."""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import numpy as np

    from auvhunt.channel.base import Channel
    from auvhunt.scenarios.schema import Scenario


def make_channel(sc: Scenario, rng: np.random.Generator) -> Channel:
    """The scenario's channel model (imported here: channel.physics stays light)."""
    from auvhunt.channel.acoustic import AcousticChannel
    from auvhunt.channel.ideal import IdealChannel

    models: dict[str, type[Channel]] = {"ideal": IdealChannel, "acoustic": AcousticChannel}
    return models[sc.channel.model](sc.fleet.count, sc.channel, sc.comm_range_m, rng,
                                    sc.run.dt_s)
