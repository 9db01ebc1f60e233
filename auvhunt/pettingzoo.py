"""A PettingZoo ``ParallelEnv`` over the world, channel and tick of ``ah.run``.

::

    from auvhunt.pettingzoo import parallel_env
    env = parallel_env("scenarios/paper_static.toml")
    obs, infos = env.reset(seed=0)
    while env.agents:
        actions = {a: policy(obs[a]) for a in env.agents}
        obs, rewards, terminations, truncations, infos = env.step(actions)
    env.record  # the run record, as ah.run writes it

One step is one tick of ``auvhunt.engine.tick.Ticks`` (``start``/``step``):
the world observes, the channel delivers, each AUV's ``Reporter`` (its
scenario estimator and its position report, agents/brain.py) takes in its
observation and inbox, the actions become the AUVs' commands, the reports go
on the air through the scenario's channel, the tick resolves the commands,
records the tick and integrates. Only the command comes from outside: weak
communication stays part of the environment. Driven by one ``Brain`` per
AUV (``Brain.step(infos[a]["observation"], infos[a]["inbox"])``), the
record is the one ``ah.run`` writes, bit for bit (tests/test_pettingzoo.py).

The layout of an observation, the rewards and the ends of an episode are in
``parallel_env``'s docstring and docs/rl.md. This module is the only one
that imports pettingzoo and gymnasium (the ``rl`` extra); ``import auvhunt``
does not import it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from numbers import Real
from pathlib import Path
from typing import TypedDict

import numpy as np
from gymnasium import spaces
from numpy.typing import ArrayLike
from pettingzoo import ParallelEnv

from auvhunt.agents.brain import Reporter
from auvhunt.channel import make_channel
from auvhunt.engine.record import Record, record_header
from auvhunt.engine.tick import Exchanged, Lockstep, Ticks
from auvhunt.messages import Command, Event, Fates, Observation, Packet
from auvhunt.scenarios.generate import realise
from auvhunt.scenarios.schema import Scenario, load
from auvhunt.scenarios.seeding import ROLE_CHANNEL, ROLE_WORLD, stream
from auvhunt.world.world import World

OWN, TARGET_SENSED, TARGET_BELIEVED = slice(0, 4), slice(4, 9), slice(9, 14)
OBSTACLE_WIDTH, NEIGHBOUR_WIDTH = 5, 3  # floats a slot: mask, x, y[, vx, vy]
CONTACTS = ("collision", "safety_breach")



class AgentInfo(TypedDict):
    """An agent's ``infos`` entry: what a ``Brain`` would be fed this tick."""

    observation: Observation
    inbox: list[Packet]

@dataclass(frozen=True)
class Rewards:
    """The weights of the reward (per AUV, per step).

    ``ring_per_m``: taken per metre of the AUV's ring error | |p_i - p_T| -
    R_T | after the step (true positions, ``task.hunt_radius_m``).
    ``completion``: given to every live AUV on the step the paper's
    completion test (world/task.py) first holds. ``contact``: taken per
    collision or safety breach that begins on the step and names the AUV
    (the step's events, ``world.safety.SafetyWatch``).
    """

    ring_per_m: float = 0.1
    completion: float = 10.0
    contact: float = 1.0

    def __post_init__(self) -> None:
        for name in ("ring_per_m", "completion", "contact"):
            value = getattr(self, name)
            if isinstance(value, (bool, np.bool_)) or not isinstance(value, Real) \
                    or not math.isfinite(value):
                raise ValueError(f"Rewards.{name}: expected a finite number, got {value!r}")


@dataclass(frozen=True)
class Layout:
    """Where each part of an observation vector lies (slices into it)."""

    own: slice             # x, y (m), vx, vy (m/s): the AUV's navigation fix
    target_sensed: slice   # mask, x, y (m), vx, vy (m/s): its own sonar's fix
    target_believed: slice  # has a fix, x, y (m), vx, vy (m/s): its estimator's
    obstacles: slice       # per slot, nearest first: mask, x, y (m), vx, vy (m/s)
    neighbours: slice      # per other AUV, in id order: mask, x, y (m)
    size: int


def layout(count: int, obstacle_slots: int) -> Layout:
    """The observation layout of a fleet of ``count`` with ``obstacle_slots``."""
    o = TARGET_BELIEVED.stop + OBSTACLE_WIDTH * obstacle_slots
    size = o + NEIGHBOUR_WIDTH * (count - 1)
    return Layout(OWN, TARGET_SENSED, TARGET_BELIEVED, slice(TARGET_BELIEVED.stop, o),
                  slice(o, size), size)


def observation_vector(obs: Observation, rows: list[list[float]], target_m: np.ndarray,
                       target_vel_mps: np.ndarray, has_fix: bool, count: int,
                       obstacle_slots: int) -> np.ndarray:
    """One AUV's observation vector (``layout``) from its own ``Observation``
    and its estimator's belief: ``rows`` [[id, x, y], ...] of its neighbours,
    the believed target. Obstacles beyond the slots are left out, the
    farthest first; an empty slot is zeros."""
    lay = layout(count, obstacle_slots)
    v = np.zeros(lay.size)
    v[OWN] = [*obs.pos_m.tolist(), *obs.vel_mps.tolist()]
    if obs.target is not None:
        v[TARGET_SENSED] = [1.0, *obs.target.pos_m.tolist(), *obs.target.vel_mps.tolist()]
    v[TARGET_BELIEVED] = [float(has_fix), *target_m.tolist(), *target_vel_mps.tolist()]
    if len(obs.obstacles_m):
        d = np.linalg.norm(obs.obstacles_m - obs.pos_m, axis=1)
        nearest = np.argsort(d, kind="stable")[:obstacle_slots]
        k = len(nearest)
        block = np.column_stack([np.ones(k), obs.obstacles_m[nearest],
                                 obs.obstacle_vel_mps[nearest]])
        v[lay.obstacles.start:lay.obstacles.start + OBSTACLE_WIDTH * k] = block.ravel()
    for j, x, y in rows:
        slot = int(j) - (int(j) > obs.agent)  # the others, in id order
        at = lay.neighbours.start + NEIGHBOUR_WIDTH * slot
        v[at:at + NEIGHBOUR_WIDTH] = [1.0, x, y]
    return v


def parallel_env(scenario: Scenario | str | Path, obstacle_slots: int = 4,
                 rewards: Rewards | None = None, render_mode: str | None = None) -> HuntEnv:
    """The hunt of ``scenario`` (a Scenario or a scenario file) as a
    PettingZoo ``ParallelEnv``.

    Agents ``auv_0`` ... ``auv_{n-1}`` (``possible_agents``); an AUV lost
    (a scripted kill, ``[[faults]] kind = "kill"``) is terminated and leaves
    ``agents``; it still moves, on the command ``fleet.on_agent_loss`` says.

    Action: the commanded acceleration (ax, ay) in m/s^2, a
    ``Box(-a_max, a_max, (2,), float64)`` with a_max ``fleet.max_accel_mps2``.
    The world applies it as it applies a brain's command (eq. 1,
    world/world.py ``integrate``): the vector is scaled down to norm a_max
    (its direction kept; a corner of the box is beyond it), the disturbance
    added and the speed clamped to [V_min, V_max]. The record keeps the
    action as commanded. A live agent given no action is late: the tick
    holds its last command, or brakes once ``fleet.command_timeout_s`` runs
    out, as for a late agent process.

    Observation: a float64 vector of ``14 + 5 obstacle_slots + 3 (n - 1)``
    (``env.layout``): [0:4] own x, y (m), vx, vy (m/s) (its navigation fix);
    [4:9] the target as its own sonar sees it this tick: mask, x, y, vx, vy;
    [9:14] the target its estimator (``fleet.estimator``) believes: has a
    fix, x, y, vx, vy (the a-priori ``target.start_m`` without one); then
    ``obstacle_slots`` obstacles in range, nearest first: mask, x, y, vx, vy;
    then one slot per other AUV in id order, the estimator's belief from
    decoded packets: mask (believed), x, y. World frame, metres and m/s; an
    empty slot is zeros. Never the truth of others. ``infos[a]`` holds the
    raw ``Observation`` (``"observation"``) and the decoded packets
    delivered this tick (``"inbox"``), so a policy can be a ``Brain``.

    Reward (``Rewards``): ``-ring_per_m`` per metre of ring error, plus
    ``completion`` on the step the completion test first holds, minus
    ``contact`` per collision or safety breach of the AUV beginning there.

    Ends: the episode ends where ``ah.run`` ends it (``Ticks``'s stopper):
    ``run.settle_steps`` after the completion test first holds (then every
    agent is terminated; ``run.settle_steps = 0`` ends on completion), or at
    ``run.steps`` (every agent is truncated; terminated, if the completion
    test held before and ``run.steps`` cut the settling short). The last observation is the
    sensors' at the final state with an empty inbox.

    Seeds: ``reset(seed=s)`` runs the episode ``ah.run(sc, seed=s)`` runs
    (``run.seed = s``: the streams of scenarios/seeding.py, a drawn world
    drawn again); ``reset()`` runs the next seed, starting from ``run.seed``.
    ``options`` is accepted and unused. Only ``render_mode=None``.
    """
    if render_mode is not None:
        raise ValueError(f"render_mode {render_mode!r}: only None (no rendering)")
    if isinstance(obstacle_slots, bool) or not isinstance(obstacle_slots, int) \
            or obstacle_slots < 0:
        raise ValueError(f"obstacle_slots: expected an integer of at least 0, "
                         f"got {obstacle_slots!r}")
    if rewards is not None and not isinstance(rewards, Rewards):
        raise ValueError(f"rewards: expected a Rewards (auvhunt.pettingzoo.Rewards(ring_per_m="
                         f"..., completion=..., contact=...)), got {rewards!r}")
    sc = scenario if isinstance(scenario, Scenario) else load(scenario)
    return HuntEnv(sc, obstacle_slots, rewards or Rewards())


class HuntEnv(ParallelEnv):
    """The hunt as a ParallelEnv (built by ``parallel_env``, which documents it)."""

    metadata = {"name": "auvhunt_v0", "render_modes": []}
    render_mode = None

    def __init__(self, sc: Scenario, obstacle_slots: int, rewards: Rewards) -> None:
        n = sc.fleet.count
        self.scenario, self.obstacle_slots, self.rewards = sc, obstacle_slots, rewards
        self.layout = layout(n, obstacle_slots)
        self.possible_agents = [f"auv_{i}" for i in range(n)]
        self.agents: list[str] = []
        a_max = sc.fleet.max_accel_mps2
        low = np.full(self.layout.size, -np.inf)
        high = np.full(self.layout.size, np.inf)
        masks = [4, 9, *range(self.layout.obstacles.start, self.layout.obstacles.stop,
                              OBSTACLE_WIDTH),
                 *range(self.layout.neighbours.start, self.layout.size, NEIGHBOUR_WIDTH)]
        low[masks], high[masks] = 0.0, 1.0
        self.action_spaces = {a: spaces.Box(-a_max, a_max, (2,), np.float64)
                              for a in self.possible_agents}
        self.observation_spaces = {a: spaces.Box(low, high, dtype=np.float64)
                                   for a in self.possible_agents}
        self.record: Record | None = None  # the episode's record, as ah.run's
        self.episode: Scenario | None = None  # the scenario of the episode (its seed, world)
        self._next_seed = sc.run.seed
        self._ticks: Ticks | None = None
        self._fates = Fates()  # settled at the tick begun

    def observation_space(self, agent: str) -> spaces.Box:
        return self.observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.Box:
        return self.action_spaces[agent]

    @property
    def completion_step(self) -> int | None:
        """The tick the completion test first held (None: not yet, or never)."""
        return None if self._ticks is None else self._ticks.completion_step

    def reset(self, seed: int | None = None, options: dict[str, object] | None = None
              ) -> tuple[dict[str, np.ndarray], dict[str, AgentInfo]]:
        """Start an episode: seed ``seed``, or the one after the last.

        Returns:
            Each live agent's observation and info of tick 0.
        """
        if seed is not None:
            if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
                raise ValueError(f"seed: expected an integer of at least 0, got {seed!r}")
            self._next_seed = seed
        seed, self._next_seed = self._next_seed, self._next_seed + 1
        sc = self.episode = realise(self.scenario.replace({"run.seed": seed}))
        self._world = World(sc, stream(seed, ROLE_WORLD))
        self._channel = make_channel(sc, stream(seed, ROLE_CHANNEL))
        self._reporters = [Reporter(i, sc) for i in range(sc.fleet.count)]
        record = self.record = Record(record_header(sc))
        self._ticks = Ticks(sc, self._world, Lockstep(), scripted_kills=True)
        observations = self._ticks.start(record.ticks.append)
        if observations is None:  # over at once: nobody acts
            self.agents = []
            return {}, {}
        self.agents = [a for i, a in enumerate(self.possible_agents) if self._ticks.active[i]]
        return self._sense(observations, self.agents, deliver=True)

    def _sense(self, observations: list[Observation], agents: list[str], deliver: bool
               ) -> tuple[dict[str, np.ndarray], dict[str, AgentInfo]]:
        """Begin a tick for ``agents``: the channel's deliveries (``deliver``;
        else none) into each estimator, and what each agent then knows."""
        n = self.scenario.fleet.count
        if deliver:
            inboxes, self._fates = self._channel.deliver(self._world.state.t_s)
        else:
            inboxes, self._fates = [[] for _ in range(n)], Fates()
        self._observations, self._beliefs = observations, {}
        obs: dict[str, np.ndarray] = {}
        infos: dict[str, AgentInfo] = {}
        for a in agents:
            i = int(a[4:])
            o, est = observations[i], self._reporters[i].estimator
            est.update(o, inboxes[i])
            # Read as a Brain reads them (target, then neighbours): the
            # record's belief row is the one a Brain's command carries.
            target_m, target_vel = est.target(o.t_s)
            rows = est.neighbours(o.t_s)
            self._beliefs[i] = [rows, target_m.tolist()]
            obs[a] = observation_vector(o, rows, target_m, target_vel,
                                        est.target_fix is not None, n, self.obstacle_slots)
            infos[a] = {"observation": o, "inbox": inboxes[i]}
        return obs, infos

    def step(self, actions: dict[str, ArrayLike]) -> tuple[
            dict[str, np.ndarray], dict[str, float], dict[str, bool], dict[str, bool],
            dict[str, AgentInfo]]:
        """One tick: ``actions`` (agent -> acceleration) become the commands.

        Returns:
            observations, rewards, terminations, truncations and infos of
            every agent that was live before the step.
        """
        ticks = self._ticks
        if ticks is None or not self.agents:
            raise RuntimeError("step: no episode under way (call reset)")
        stray = sorted(repr(a) for a in set(actions) - set(self.agents))
        if stray:
            raise ValueError(f"actions for {', '.join(stray)}: not live agents "
                             f"({', '.join(self.agents)})")
        # every action checked before anything moves: a refused step changes nothing
        accels = {a: accel_of(a, action) for a, action in actions.items()}
        completed_before = ticks.completion_step is not None
        got = self._exchange(accels)
        observations = ticks.step(got)
        agents, done = self.agents, observations is None
        completed = ticks.completion_step is not None
        lost = {a for a in agents if not ticks.active[int(a[4:])]}
        if observations is None:
            observations = self._world.observe_all()
        obs, infos = self._sense(observations, agents, deliver=not done)
        rewards = self._rewards(agents, completed and not completed_before, ticks.contacts)
        terminations = {a: (done and completed) or a in lost for a in agents}
        truncations = {a: done and not completed and a not in lost for a in agents}
        self.agents = [a for a in agents if not (terminations[a] or truncations[a])]
        return obs, rewards, terminations, truncations, infos

    def _exchange(self, accels: dict[str, tuple[float, float]]) -> Exchanged:
        """The tick's exchange: the checked actions as commands, and every
        live AUV's report through the channel."""
        s, ticks = self._world.state, self._ticks
        assert ticks is not None
        commands: dict[int, Command] = {}
        packets: list[Packet] = []
        for a in self.agents:
            i = int(a[4:])
            packets.append(self._reporters[i].report(self._observations[i]))
            if a in accels:
                commands[i] = Command(i, s.tick, accels[a], 0.0, self._beliefs[i])
        self._channel.transmit(s.t_s, packets, s.pos_m, ticks.active)
        sent, dropped = self._channel.take_sent()
        return Exchanged(commands, 0.0, [], self._fates, sent, dropped)

    def _rewards(self, agents: list[str], completed_now: bool,
                 events: list[Event]) -> dict[str, float]:
        s, r = self._world.state, self.rewards
        radius = self.scenario.task.hunt_radius_m
        error = np.abs(np.linalg.norm(s.pos_m - s.target_m, axis=1) - radius)
        hits = np.zeros(len(error))
        for e in events:
            if e["event"] in CONTACTS:
                hits[e["agent"]] += 1
                if "other_agent" in e:
                    hits[e["other_agent"]] += 1
        bonus = r.completion if completed_now else 0.0
        return {a: float(-r.ring_per_m * error[i] + bonus - r.contact * hits[i])
                for a in agents for i in [int(a[4:])]}

    def render(self) -> None:
        """Nothing to render (``render_mode`` None only)."""

    def close(self) -> None:
        """Let the episode go (the record stays readable)."""
        self._ticks = None
        self.agents = []


def accel_of(agent: str, action: ArrayLike) -> tuple[float, float]:
    """An action as a command's acceleration (m/s^2): two finite numbers."""
    try:
        raw = np.asarray(action)
    except (TypeError, ValueError):  # ragged
        raw = np.full(1, np.nan)
    # numbers only (not strings that would convert, nor booleans), then two finite ones
    a = raw.astype(float) if raw.dtype.kind in "fiu" else np.full(1, np.nan)
    if a.shape != (2,) or not np.all(np.isfinite(a)):
        raise ValueError(f"action of {agent}: expected two finite numbers (ax, ay in m/s^2), "
                         f"got {action!r}")
    return float(a[0]), float(a[1])
