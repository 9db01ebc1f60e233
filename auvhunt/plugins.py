"""What a plugin author imports: the interfaces a controller, an estimator or a
channel model meets, the types they see, and ``spec`` to declare their keys
(docs/plugins.md). Light on purpose: every node of a launched fleet imports
its plugins.

::

    from dataclasses import dataclass
    from auvhunt.plugins import Belief, spec

    @dataclass(frozen=True)
    class PursuitConfig:
        gain: float = spec(0.5, "Gain on the offset to the target.", "1/s", lo=0.0)

    class Pursuit:
        config = PursuitConfig
        def __init__(self, sc, rng):
            self.cfg = sc.controller.table("pursuit")
        def force(self, b: Belief) -> tuple[float, float]:
            ...
"""

from auvhunt.agents.controllers import Belief, Controller
from auvhunt.agents.estimation import Estimator, LastValue
from auvhunt.channel.base import (
    DELIVERED,
    LOST_IMPAIRMENT,
    LOST_RANGE,
    LOST_SNR,
    Channel,
    Transmission,
)
from auvhunt.messages import Observation, Packet, TargetFix
from auvhunt.scenarios.fields import spec
from auvhunt.scenarios.schema import Scenario

__all__ = ["DELIVERED", "LOST_IMPAIRMENT", "LOST_RANGE", "LOST_SNR", "Belief", "Channel",
           "Controller", "Estimator", "LastValue", "Observation", "Packet", "Scenario",
           "TargetFix", "Transmission", "spec"]
