"""The tick (lockstep clock of DESIGN), written once for every runtime.

Per tick k: the world's safety watch notes contacts that begin (collision,
safety breach); the world observes; ``exchange`` hands the observations to the
agents and brings back their commands (in-process: it steps the channel and
the brains; in the world node: it publishes over Zenoh and waits); the
commands that did not come in are resolved (hold the last one, or brake); the
tick's record entry is emitted; the world integrates to t_{k+1}. ``Ticks.run``
drives the ticks with an exchange; ``Ticks.start`` and ``Ticks.step`` are the
same tick for a caller that drives it one step at a time (the PettingZoo
environment, ``auvhunt/pettingzoo.py``), and ``run`` is written with them.

The clocks differ only in how they wait, as SimPy's real-time environment
differs from the simulated one only in ``step()``: ``Lockstep`` never waits
and gives a tick no deadline, ``Realtime`` starts tick k at k dt / factor of
wall time and ends it when the next one starts.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from auvhunt.engine.record import tick_entry
from auvhunt.messages import (
    BeliefRow,
    Command,
    Event,
    Fate,
    Fates,
    MacDrop,
    Observation,
    TickEntry,
    TxRecord,
)
from auvhunt.scenarios.schema import Scenario
from auvhunt.world.safety import SafetyWatch
from auvhunt.world.task import is_complete
from auvhunt.world.world import World, WorldState


class Stopper:
    """Decides when the episode ends: run.steps, or settle_steps after completion."""

    def __init__(self, sc: Scenario) -> None:
        self.sc = sc
        self.completion_step: int | None = None
        self.end_tick = sc.run.steps

    def check(self, tick: int, hunters_m: np.ndarray, target_m: np.ndarray) -> bool:
        """Update with the state at ``tick``; True when the run should stop there."""
        if self.completion_step is None and is_complete(hunters_m, target_m, self.sc.task):
            self.completion_step = tick
            self.end_tick = min(self.end_tick, tick + self.sc.run.settle_steps)
        return tick >= self.end_tick


# the real-time clock's start-up: ticks 0 .. STARTUP_TICKS - 1 wait for every agent
STARTUP_TICKS = 2


class Lockstep:
    """Every tick waits for every live agent, however long it takes."""

    def start(self) -> None:
        """Called once, just before tick 0."""

    def wait_for(self, tick: int) -> None:
        """Block until ``tick`` may start (never, here)."""

    def deadline(self, tick: int) -> float | None:
        """``time.monotonic()`` by which ``tick``'s commands must be in (None: none)."""
        return None


class Realtime(Lockstep):
    """Ticks paced by the wall clock: tick k starts at t0 + k period and its
    commands are due when the next tick starts. A world behind its own
    schedule still gives the agents half a period, so a hiccup of its own
    does not make the whole fleet late.

    The first STARTUP_TICKS ticks are paced but wait for every agent, as in
    lockstep: the fleet has only just started, and the first message on
    each route takes longer than the ones after it (tick 0: the first
    observations and commands; tick 1: the first inboxes with packets, each
    agent's first neighbour reports). Start-up ticks that took longer than
    their periods move the schedule of the ticks after them back by as
    much."""

    def __init__(self, period_s: float) -> None:
        self.period_s = period_s
        self.t0 = time.monotonic()
        # how the world waits until a time.monotonic() instant: a node with
        # other work meanwhile (fleet/hub.py) serves its bus instead
        self.pause: Callable[[float], None] = _sleep_until

    def start(self) -> None:
        self.t0 = time.monotonic()

    def wait_for(self, tick: int) -> None:
        if tick <= STARTUP_TICKS:  # on schedule, or now if that is past
            self.t0 = max(self.t0, time.monotonic() - tick * self.period_s)
        self.pause(self.t0 + tick * self.period_s)

    def deadline(self, tick: int) -> float | None:
        if tick < STARTUP_TICKS:
            return None
        return max(self.t0 + (tick + 1) * self.period_s, time.monotonic() + self.period_s / 2)


def _sleep_until(at: float) -> None:
    time.sleep(max(0.0, at - time.monotonic()))


def clock_of(sc: Scenario) -> Lockstep:
    """The clock ``run.clock`` names (the in-process engine is always lockstep)."""
    if sc.run.clock == "realtime":
        return Realtime(sc.run.dt_s / sc.run.realtime_factor)
    return Lockstep()


@dataclass
class Exchanged:
    """What one tick's exchange brought back: each agent's command of this
    tick (missing: lost or late), the time its brains took (s), events, and
    the channel's activity of the tick when the runtime knows it (in-process;
    the recorder adds it in a distributed run)."""

    commands: dict[int, Command]
    compute_s: float = 0.0
    events: list[Event] = field(default_factory=list)
    fates: Fates | list[Fate] = field(default_factory=Fates)
    sent: list[TxRecord] = field(default_factory=list)
    mac_dropped: list[MacDrop] = field(default_factory=list)


def _nowhere(entry: TickEntry) -> None:
    raise RuntimeError("Ticks.step before Ticks.start")


# One tick's exchange with the agents: (the ticks, the state at t_k, each
# agent's observation) -> what came back.
Exchange = Callable[["Ticks", WorldState, list[Observation]], Exchanged]


class Ticks:
    """The ticks of one episode: the world's side of the fleet.

    ``active`` (agents still alive) and ``late`` (agents whose command of the
    tick before did not come in time) are read by the exchange; it reports a
    lost agent with ``lose``.
    """

    def __init__(self, sc: Scenario, world: World, clock: Lockstep,
                 scripted_kills: bool = False) -> None:
        n = sc.fleet.count
        self.sc, self.world, self.clock = sc, world, clock
        self.stopper = Stopper(sc)
        self.active = np.ones(n, dtype=bool)
        self._everyone = True  # no agent lost yet
        self.late: list[int] = []
        self.events: list[Event] = []
        self.compute_s = 0.0
        self.contacts: list[Event] = []  # events that begin in the step ending at this tick
        self._emit: Callable[[TickEntry], None] = _nowhere
        self._last_cmd = np.zeros((n, 2))
        self._fresh = [0] * n  # tick of each agent's latest command
        self.safety = SafetyWatch(sc, world.obstacle_radius_m)
        # The scenario's agent kills, carried out here (in-process); the
        # launcher kills the processes of a distributed run instead.
        self._kills: dict[int, list[int]] = {}
        if scripted_kills:
            for f in sc.faults:
                if f.kind == "kill" and f.agent() is not None:
                    self._kills.setdefault(f.at_tick, []).append(f.agent())  # type: ignore[arg-type]

    @property
    def completion_step(self) -> int | None:
        return self.stopper.completion_step

    def run(self, exchange: Exchange, emit: Callable[[TickEntry], None]) -> None:
        """Tick until the stopper says so; ``emit(entry)`` gets every record
        entry, the final state's last (``final``)."""
        observations = self.start(emit)
        while observations is not None:
            observations = self.step(exchange(self, self.world.state, observations))

    def start(self, emit: Callable[[TickEntry], None]) -> list[Observation] | None:
        """Start the clock and tick 0, for a caller that drives the ticks
        itself: ``step`` each tick with what its exchange brought back.

        Args:
            emit: gets every record entry, the final state's last (``final``).

        Returns:
            Each agent's observation of tick 0 (``world.state``), or None when
            the episode ends at once (its final entry emitted).
        """
        self._emit = emit
        self.clock.start()
        return self._begin()

    def step(self, got: Exchanged) -> list[Observation] | None:
        """End the tick begun: resolve the commands of ``got``, emit the
        tick's entry, integrate, and begin the next tick.

        Returns:
            The observations of the next tick, or None when the stopper ends
            the episode there (its final entry emitted).
        """
        s = self.world.state
        got.events[:0] = self.contacts
        accel, beliefs = self._resolve(s, got)
        self._emit(tick_entry(s.tick, s.t_s, s.pos_m, s.vel_mps, s.target_m, s.target_vel_mps,
                              s.obstacles_m, accel, got.fates, self.active, events=got.events,
                              sent=got.sent, mac_dropped=got.mac_dropped, beliefs=beliefs))
        self.world.step(accel)
        return self._begin()

    def _begin(self) -> list[Observation] | None:
        """Tick ``world.state.tick``: its contacts (``contacts``: the safety
        watch's events that begin there, and the scripted kills) and its
        observations; or, when the stopper ends the episode, the final entry."""
        world, active = self.world, self.active
        s = world.state
        hunters = s.pos_m if self._everyone else s.pos_m[active]
        if self.stopper.check(s.tick, hunters, s.target_m):
            self.contacts = self.safety.check(s.tick, s.pos_m, s.obstacles_m)
            self.events += self.contacts
            self._emit(tick_entry(s.tick, s.t_s, s.pos_m, s.vel_mps, s.target_m,
                                  s.target_vel_mps, s.obstacles_m, None, [], active,
                                  events=self.contacts, final=True))
            return None
        self.clock.wait_for(s.tick)
        self.contacts = self.safety.check(s.tick, s.pos_m, s.obstacles_m)
        self.contacts += [self.lose(i, s.tick, "scripted") for i in self._kills.get(s.tick, [])
                          if active[i]]
        return world.observe_all()

    def lose(self, agent: int, tick: int, why: str = "") -> Event:
        """Mark ``agent`` lost (its process vanished; ``why`` "scripted": a
        scenario fault in-process); the event to record."""
        self.active[agent] = False
        self._everyone = False
        event: Event = {"tick": tick, "event": "agent_lost", "agent": agent}
        if why:
            event["cause"] = why
        return event

    def regain(self, agent: int, tick: int) -> Event:
        """Mark ``agent`` active again from ``tick`` (the distributed runtime
        re-admitted its node); the event to record."""
        self.active[agent] = True
        self._everyone = bool(self.active.all())
        self._fresh[agent] = tick
        return {"tick": tick, "event": "agent_regained", "agent": agent}

    def _resolve(self, s: WorldState, got: Exchanged) -> tuple[np.ndarray, list[BeliefRow]]:
        """Every AUV's acceleration of this tick: its command, or, without
        one, its last (lost: 'hold'; late: held) or a brake (lost: 'stop';
        late: once the vehicle watchdog ``fleet.command_timeout_s`` runs out)."""
        sc, cmds = self.sc, got.commands
        n = sc.fleet.count
        self.compute_s += got.compute_s
        if len(cmds) == n:  # everyone is in: in-process always, lockstep as a rule
            self.late = []
            self.events += got.events
            rows = [cmds[i] for i in range(n)]
            self._fresh = [s.tick] * n
            accel = np.array([c.accel_mps2 for c in rows], dtype=float).reshape(n, 2)
            self._last_cmd = accel
            return accel, [c.belief for c in rows]
        active = self.active.tolist()
        self.late = [i for i in range(n) if active[i] and i not in cmds]
        got.events += [{"tick": s.tick, "event": "command_late", "agent": i}
                       for i in self.late]
        self.events += got.events
        accel = self._last_cmd.copy()
        beliefs: list[BeliefRow] = []
        timeout = sc.fleet.command_timeout_s
        for i in range(n):
            cmd = cmds.get(i)
            if cmd is not None:
                accel[i] = cmd.accel_mps2
                beliefs.append(cmd.belief)
                self._fresh[i] = s.tick
            else:
                stale_s = (s.tick - self._fresh[i]) * sc.run.dt_s
                if (not active[i] and sc.fleet.on_agent_loss == "stop") or (
                        active[i] and timeout and stale_s >= timeout):
                    accel[i] = -s.vel_mps[i] / sc.run.dt_s
                beliefs.append([[], []])
        self._last_cmd = accel
        return accel, beliefs
