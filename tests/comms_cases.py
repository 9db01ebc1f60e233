"""Hand-made cases for the tests of the communication-aware extensions of
HAP-IAPF (tests/test_comms_aware*.py): observations, packets with and
without a target fix, and the paper's world at 50 % loss."""

from __future__ import annotations

import numpy as np

from auvhunt.messages import Observation, Packet, TargetFix, make_packet
from auvhunt.scenarios.schema import Scenario, load
from tests.conftest import STATIC

NO_OBSTACLES = np.zeros((0, 2))


def obs(agent: int, tick: int, pos: tuple[float, float],
        target: TargetFix | None = None) -> Observation:
    return Observation(agent, tick, float(tick), np.array(pos, float), np.zeros(2),
                       NO_OBSTACLES, NO_OBSTACLES, target)


def packet(sender: int, t_s: float, pos: tuple[float, float],
           vel: tuple[float, float]) -> Packet:
    return make_packet(sender, int(t_s), t_s, np.array(pos, float), np.array(vel, float), None)


def lossy(seed: int, **hap: object) -> Scenario:
    return load(STATIC, {"run.seed": seed, "channel.loss_probability": 0.5,
                         "fleet.estimator": "kalman",
                         **{f"controller.hap-iapf.{k}": v for k, v in hap.items()}})


def fix_packet(sender: int, t_s: float, pos: tuple[float, float], fixed: bool) -> Packet:
    fix = TargetFix(np.array([0.0, -30.0]), np.zeros(2), t_s, 0.1) if fixed else None
    return make_packet(sender, int(t_s), t_s, np.array(pos, float), np.zeros(2), fix)

