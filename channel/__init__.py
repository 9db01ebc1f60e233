"""The acoustic medium between AUVs."""

from __future__ import annotations

from typing import TYPE_CHECKING, cast

if TYPE_CHECKING:
    import numpy as np

    from auvhunt.channel.base import Channel
    from auvhunt.scenarios.schema import Scenario


def make_channel(sc: Scenario, rng: np.random.Generator) -> Channel:
    """The scenario's channel model, built in or a plugin (a subclass of
    ``Channel``; imported here, so channel.physics stays light)."""
    from auvhunt.scenarios.registry import REGISTRY

    cls = cast("type[Channel]", REGISTRY.get("channel", sc.channel.model).load())
    return cls(sc.fleet.count, sc.channel, sc.comm_range_m, rng, sc.run.dt_s)
