"""Typed scenario schema: TOML file -> validated, frozen dataclasses.

Every key is declared once with its type, unit, default and limits; the
loader rejects unknown keys by name (with the nearest valid key), wrong
types and out-of-range values, always naming file, key and value.

This is the public module; the code lives by concern in ``fields`` (``spec``,
``ScenarioError``), ``config``, ``controller_config`` and ``channel_config``
(the dataclasses), ``checks`` (validation), ``overrides``, ``loader``
(``load``, ``from_dict``), ``serialise`` (``to_dict``, ``digest``) and
``docs`` (the key table).
"""

from __future__ import annotations

from auvhunt.scenarios.channel_config import (
    CHANNEL_PRESETS,
    F_MAX_KHZ,
    F_MIN_KHZ,
    ChannelConfig,
    frame_airtime_s,
)
from auvhunt.scenarios.config import (
    FAULT_KINDS,
    EstimationConfig,
    FaultConfig,
    FleetConfig,
    GenerateConfig,
    MetricsConfig,
    ObstacleConfig,
    RunConfig,
    Scenario,
    TargetConfig,
    TaskConfig,
    WorldConfig,
)
from auvhunt.scenarios.controller_config import (
    CONTROLLERS,
    ApfConfig,
    ControllerConfig,
    HapIapfConfig,
    OapfConfig,
)
from auvhunt.scenarios.docs import describe, keys_markdown
from auvhunt.scenarios.fields import ScenarioError, spec
from auvhunt.scenarios.loader import COMMS_AWARE, COMMS_AWARE_FLEET, from_dict, load
from auvhunt.scenarios.overrides import Overrides, parse_override
from auvhunt.scenarios.serialise import digest, to_dict

__all__ = [
    "CHANNEL_PRESETS",
    "COMMS_AWARE",
    "COMMS_AWARE_FLEET",
    "CONTROLLERS",
    "FAULT_KINDS",
    "F_MAX_KHZ",
    "F_MIN_KHZ",
    "ApfConfig",
    "ChannelConfig",
    "ControllerConfig",
    "EstimationConfig",
    "FaultConfig",
    "FleetConfig",
    "GenerateConfig",
    "HapIapfConfig",
    "MetricsConfig",
    "OapfConfig",
    "ObstacleConfig",
    "Overrides",
    "RunConfig",
    "Scenario",
    "ScenarioError",
    "TargetConfig",
    "TaskConfig",
    "WorldConfig",
    "describe",
    "digest",
    "frame_airtime_s",
    "from_dict",
    "keys_markdown",
    "load",
    "parse_override",
    "spec",
    "to_dict",
]
