"""Estimators: what an AUV believes about its neighbours and the target.

The controller reads only an estimator's output. ``LastValue`` keeps the last
report of each neighbour and the freshest target fix, as received;
``DeadReckoning`` moves them on to now at their reported velocities; the
filterpy Kalman tracks are in agents/kalman.py. ``estimator_class`` picks one
by its ``fleet.estimator`` name.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol, cast

import numpy as np

from auvhunt.messages import NO_TARGET, Observation, Packet, TargetFix
from auvhunt.scenarios.registry import REGISTRY
from auvhunt.scenarios.schema import Scenario


def fix_of(p: Packet) -> TargetFix:
    """The target fix a packet reports (its target_ms must not be NO_TARGET)."""
    return TargetFix(np.array(p.target_cm, dtype=float) / 100.0,
                     np.array(p.target_vel_cmps, dtype=float) / 100.0,
                     p.target_ms / 1000.0, p.target_sigma_cm / 100.0)


class LastValue:
    """Last received value of each neighbour and the freshest target fix."""

    extrapolate = False

    def __init__(self, agent_id: int, sc: Scenario) -> None:
        self.agent_id = agent_id
        self.timeout_s = sc.fleet.neighbour_timeout_s
        self.prior_m = np.asarray(sc.target.start_m, dtype=float)
        self._heard: dict[int, Packet] = {}
        # per neighbour: x, y (m), vx, vy (m/s), sent (s), decoded once on arrival
        self._state: dict[int, tuple[float, float, float, float, float]] = {}
        self.target_fix: TargetFix | None = None

    def update(self, obs: Observation, inbox: list[Packet]) -> None:
        me, heard, state, fix = self.agent_id, self._heard, self._state, self.target_fix
        for p in inbox:  # every AUV takes in its neighbours' packets every tick: plain code
            sender, sent_ms = p.sender, p.sent_ms
            if sender == me:
                continue
            old = heard.get(sender)
            if old is None or sent_ms > old.sent_ms:
                heard[sender] = p
                (x, y), (vx, vy) = p.pos_cm, p.vel_cmps
                state[sender] = (x / 100.0, y / 100.0, vx / 100.0, vy / 100.0, sent_ms / 1000.0)
            if p.target_ms != NO_TARGET and (fix is None or p.target_ms / 1000.0 > fix.t_s):
                fix = fix_of(p)
        self.target_fix = fix if obs.target is None else obs.target
        # Forget neighbours not heard for timeout_s.
        horizon_ms = (obs.t_s - self.timeout_s) * 1000.0
        for j in [j for j, p in heard.items() if p.sent_ms < horizon_ms]:
            del heard[j]
            del state[j]

    def neighbours(self, t_s: float) -> list[list[float]]:
        """[id, x, y] of each believed neighbour at ``t_s``, in id order."""
        if self.extrapolate:
            return [[j, x + vx * (t_s - ts), y + vy * (t_s - ts)]
                    for j, (x, y, vx, vy, ts) in sorted(self._state.items())]
        return [[j, x, y] for j, (x, y, _, _, _) in sorted(self._state.items())]

    def target(self, t_s: float) -> tuple[np.ndarray, np.ndarray]:
        """Believed target position and velocity (the a-priori start without a fix)."""
        if self.target_fix is None:
            return self.prior_m, np.zeros(2)
        fix = self.target_fix
        if self.extrapolate:
            return fix.pos_m + fix.vel_mps * (t_s - fix.t_s), fix.vel_mps
        return fix.pos_m, fix.vel_mps


class DeadReckoning(LastValue):
    """Last values moved on to now at their reported velocities."""

    extrapolate = True


class Estimator(Protocol):
    """What one AUV believes about its neighbours and the target, built in or
    a plugin (docs/plugins.md); one is built per AUV as ``cls(agent_id, sc)``
    (its own keys are ``sc.estimation.table(NAME)``)."""

    # The freshest target fix it holds (own sensing or relayed); None: none yet.
    target_fix: TargetFix | None

    def update(self, obs: Observation, inbox: list[Packet]) -> None:
        """Take in one tick.

        Args:
            obs: this AUV's own observation of the tick.
            inbox: the neighbours' packets the channel delivered this tick.
        """
        ...

    def neighbours(self, t_s: float) -> list[list[float]]:
        """Returns: [id, x, y] (m) of each believed neighbour at ``t_s``, in id order."""
        ...

    def target(self, t_s: float) -> tuple[np.ndarray, np.ndarray]:
        """Returns: the believed target position (m) and velocity (m/s) at ``t_s``."""
        ...


def estimator_class(name: str) -> Callable[[int, Scenario], Estimator]:
    """The estimator class of a ``fleet.estimator`` name. The Kalman tracks
    are imported only when a run asks for them: filterpy imports scipy.stats,
    a slow start for every process (world, channel, each AUV of a launched
    fleet) that imports it (docs/benchmarks.md)."""
    return cast(Callable[[int, Scenario], Estimator], REGISTRY.get("estimator", name).load())
