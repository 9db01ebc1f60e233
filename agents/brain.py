"""The brain of one AUV: estimator, controller and the force -> command map."""

from __future__ import annotations

import dataclasses
import math
from numbers import Real

import numpy as np

from auvhunt.agents.comms_aware import Rejoin, Relay, Search, Sweep
from auvhunt.agents.controllers import Belief, make_controller, ring_radius
from auvhunt.agents.estimation import estimator_class
from auvhunt.agents.safety import Barrier, is_hull, safe_closing_speed
from auvhunt.messages import Command, Observation, Packet, TargetFix, make_packet
from auvhunt.scenarios.layout import start_positions
from auvhunt.scenarios.registry import REGISTRY
from auvhunt.scenarios.schema import Scenario


def govern(vx: float, vy: float, px: float, py: float, obstacles_m: np.ndarray,
           obstacle_vel_mps: np.ndarray, keep_m: float, a_max: float,
           dt_s: float) -> tuple[float, float, tuple[float, float] | None]:
    """Cap the closing speed towards each obstacle and slide along it.

    The speed taken off the approach is given to the tangent on the side the
    AUV already leans to relative to the obstacle, so a head-on approach turns
    into a sidestep rather than a standstill (a local minimum the perturbation
    cannot leave when the force itself is not zero). Also returns the unit
    normal of the most binding obstacle (None if none binds): the velocity loop
    spends its acceleration budget on braking along it first.
    """
    worst, brake = 0.0, None
    obs = list(zip(obstacles_m.tolist(), obstacle_vel_mps.tolist(), strict=True))
    # Pass 1 caps and slides; pass 2 only caps, so a slide round one obstacle
    # cannot speed the AUV towards another.
    for slide in (True, False):
        for (ox, oy), (wx, wy) in obs:
            dx, dy = ox - px, oy - py
            d = math.hypot(dx, dy)
            if d < 1e-9:
                continue
            nx, ny = dx / d, dy / d
            allowed = safe_closing_speed(d - keep_m, a_max, dt_s) + wx * nx + wy * ny
            closing = vx * nx + vy * ny
            if closing > allowed:
                cut = closing - allowed
                if cut > worst:
                    worst, brake = cut, (nx, ny)
                vx, vy = vx - cut * nx, vy - cut * ny
                if slide:
                    # Decide the side in the obstacle's frame: pass behind a mover.
                    side = 1.0 if (vx - wx) * -ny + (vy - wy) * nx >= 0 else -1.0
                    vx, vy = vx - side * cut * ny, vy + side * cut * nx
    return vx, vy, brake


def velocity_command(vx: float, vy: float, wx: float, wy: float, v_max: float,
                     a_max: float, dt_s: float,
                     brake: tuple[float, float] | None = None) -> tuple[float, float]:
    """Acceleration that tracks the desired velocity (vx, vy), saturated at
    V_max, from the current velocity (wx, wy), within a_max.

    The paper gives no force -> acceleration map (open point 5): this is a
    proportional velocity loop that reaches the desired velocity in one step
    when a_max allows. Beyond a_max the command is scaled down, except that
    with a ``brake`` direction (unit, towards an obstacle) the braking part
    along it is kept first and the rest of the budget goes to the other part.
    """
    n = math.hypot(vx, vy)
    if n > v_max:
        vx, vy = vx * v_max / n, vy * v_max / n
    ax, ay = (vx - wx) / dt_s, (vy - wy) / dt_s
    na = math.hypot(ax, ay)
    if na <= a_max:
        return ax, ay
    if brake is not None:
        bx, by = brake
        an = ax * bx + ay * by
        if an < 0:  # braking away from the obstacle: that part first
            tx, ty = ax - an * bx, ay - an * by
            if -an >= a_max:
                return -a_max * bx, -a_max * by
            rest = math.sqrt(a_max * a_max - an * an)
            nt = math.hypot(tx, ty)
            k = min(1.0, rest / nt) if nt > 0 else 0.0
            return an * bx + k * tx, an * by + k * ty
    return ax * a_max / na, ay * a_max / na


def literal_command(fx: float, fy: float, a_max: float) -> tuple[float, float]:
    """The force read as the acceleration command itself, clipped at a_max:
    the literal reading of open point 5, kept as an ablation."""
    n = math.hypot(fx, fy)
    k = min(1.0, a_max / n) if n > 0 else 0.0
    return fx * k, fy * k


class ControllerError(ValueError):
    """A controller that raised, or whose output the brain cannot use (not
    two finite numbers); the message names the controller, the seed, the AUV
    and the tick."""


def _read_only(b: Belief) -> Belief:
    """``b`` with read-only views of its arrays (theirs stay writable): a
    plugin that changed one in place would change what its AUV steers and
    reports by, and in-process the target fix every AUV that sees the
    target shares; now it raises, and the brain names it."""
    def view(a: np.ndarray) -> np.ndarray:
        v = np.asarray(a).view()
        v.flags.writeable = False
        return v
    return dataclasses.replace(b, pos_m=view(b.pos_m), vel_mps=view(b.vel_mps),
                               target_m=view(b.target_m),
                               target_vel_mps=view(b.target_vel_mps),
                               obstacles_m=view(b.obstacles_m))


def _one_line(text: str, limit: int = 120) -> str:
    """``text`` on one line (its whitespace collapsed), cut at ``limit``."""
    text = " ".join(text.split())
    return text if len(text) <= limit else text[:limit - 3] + "..."


class Reporter:
    """What one AUV knows and tells, without deciding: its estimator (fed by
    the caller) and its position report, one packet a tick. A ``Brain`` is
    one; the PettingZoo environment keeps one per AUV, whose commands come
    from outside."""

    def __init__(self, agent_id: int, sc: Scenario) -> None:
        self.agent_id = agent_id
        self.sc = sc
        self.estimator = estimator_class(sc.fleet.estimator)(agent_id, sc)
        self.seq = 0
        self.own_fix: TargetFix | None = None  # the latest own sighting

    def report(self, obs: Observation) -> Packet:
        """This tick's state report, after the estimator took ``obs`` in."""
        if obs.target is not None:
            self.own_fix = obs.target
        fix = self.estimator.target_fix if self.sc.fleet.relay_target_fix else self.own_fix
        packet = make_packet(self.agent_id, self.seq, obs.t_s, obs.pos_m, obs.vel_mps, fix)
        self.seq += 1
        return packet


class Brain(Reporter):
    """One AUV's decision code. Never sees ground truth."""

    def __init__(self, agent_id: int, sc: Scenario, rng: np.random.Generator) -> None:
        super().__init__(agent_id, sc)
        # a plugin's controller gets read-only arrays (ours are known not to
        # write to them, and the views cost a few us an AUV-tick)
        self.guard = not REGISTRY.get("controller", sc.fleet.controller).builtin
        try:
            self.controller = make_controller(sc, rng)
        except ControllerError:
            raise
        except Exception as exc:  # a plugin's constructor: named, as force() is
            raise ControllerError(f"controller {sc.fleet.controller!r}, seed {sc.run.seed}: "
                                  f"AUV {agent_id}: making it raised {type(exc).__name__}: "
                                  f"{_one_line(str(exc))}") from exc
        hap = sc.controller.hap_iapf
        self.rejoin = (Rejoin(agent_id, hap.rejoin_silence_s, hap.rejoin_horizon_s,
                              0.5 * sc.fleet.sensing_range_m, hap.rejoin_keeps_fix)
                       if hap.rejoin_silence_s > 0 and sc.fleet.controller == "hap-iapf"
                       else None)
        quiet_s = hap.rejoin_silence_s or 5.0  # the silence the search and regroup count
        self.search = (Search(hap.search_speed_mps, hap.search_max_m, quiet_s)
                       if hap.search_speed_mps > 0 and sc.fleet.controller == "hap-iapf"
                       else None)
        self.sweep = (Sweep(agent_id, start_positions(sc.fleet, None).tolist(),
                            (float(sc.target.start_m[0]), float(sc.target.start_m[1])),
                            hap.sweep_spacing_m, hap.sweep_speed_mps, hap.sweep_beyond_m,
                            quiet_s if hap.sweep_regroup else None)
                      if hap.sweep_spacing_m > 0 and sc.fleet.controller == "hap-iapf"
                      else None)
        # no lanes (the a-priori point on the grid's centre): none to hold
        self.relay = (Relay(agent_id, hap.sweep_relay_s) if self.sweep is not None
                      and not self.sweep.done and hap.sweep_relay_s > 0 else None)
        # a fix is moved on along its velocity for at most this long (0: for ever)
        self.fix_horizon_s = (hap.fix_horizon_s if sc.fleet.controller == "hap-iapf"
                              else 0.0)
        self.ring_sonar = hap.ring_spacing_sonar and sc.fleet.controller == "hap-iapf"
        self.ring_m = ring_radius(sc, hap.ring_margin)
        # The gap to an obstacle is sensed from two noisy positions (own and
        # obstacle); keep clear of the safety distance by their error too.
        w = sc.world
        f = sc.fleet
        self.keep_m = (w.safety_distance_m + f.safety_margin_m + f.safety_noise_sigmas
                       * math.hypot(w.nav_position_std_m, w.obstacle_position_std_m))
        # The sonar measures offsets: only its own noise enters the gap.
        self.barrier = Barrier(f.body_radius_m, f.safety_margin_m, w.safety_distance_m,
                               f.safety_noise_sigmas * w.obstacle_position_std_m,
                               f.max_accel_mps2, sc.run.dt_s,
                               f.max_speed_mps) if f.safety_barrier else None

    def _force(self, belief: Belief, tick: int) -> tuple[float, float]:
        """The controller's desired velocity; ControllerError, naming the
        controller, the seed, the AUV and the tick, when it raises or gives
        anything but two finite numbers."""
        try:
            out = self.controller.force(belief)
        except ControllerError:
            raise
        except Exception as exc:
            raise ControllerError(f"{self._where(tick)}: force() raised {type(exc).__name__}: "
                                  f"{_one_line(str(exc))}") from exc
        try:
            vx, vy = out
            if not ((isinstance(vx, float) or isinstance(vx, Real))  # float: the fast path
                    and (isinstance(vy, float) or isinstance(vy, Real))
                    # and its speed capped, too (the cap multiplies first)
                    and math.isfinite(math.hypot(vx, vy) * self.sc.fleet.max_speed_mps)):
                raise ValueError
        except (TypeError, ValueError):
            raise ControllerError(f"{self._where(tick)}: force() gave {_one_line(repr(out))}, "
                                  "not a finite velocity (vx, vy) in m/s") from None
        return vx, vy

    def _where(self, tick: int) -> str:
        return (f"controller {self.sc.fleet.controller!r}, seed {self.sc.run.seed}: AUV "
                f"{self.agent_id} at tick {tick}")

    def sonar_hulls(self, obs: Observation) -> list[tuple[float, float]] | None:
        """The bodies of a hull's size the sonar senses, for the ring
        spacing (``ring_spacing_sonar``); None: it reads the believed
        neighbours (the option off, or no hull in sonar range)."""
        if not self.ring_sonar or obs.contacts is None:
            return None
        rb = self.sc.fleet.body_radius_m
        hulls = [(c[0], c[1]) for c in obs.contacts.rows if is_hull(c[4], rb)]
        return hulls or None

    def step(self, obs: Observation, inbox: list[Packet]) -> tuple[Command, list[Packet]]:
        est = self.estimator
        est.update(obs, inbox)
        fix = est.target_fix
        horizon = self.fix_horizon_s
        if horizon > 0 and fix is not None and obs.t_s - fix.t_s > horizon:
            target_m, target_vel = est.target(fix.t_s + horizon)  # no further than that
        else:
            target_m, target_vel = est.target(obs.t_s)
        rows = est.neighbours(obs.t_s)
        neighbours = [(x, y) for _, x, y in rows]
        own = (float(obs.pos_m[0]), float(obs.pos_m[1]))
        rejoin_m = None
        if self.rejoin is not None:
            self.rejoin.update(obs.t_s, inbox)
            rejoin_m = self.rejoin.point(obs.t_s, None if fix is None else fix.t_s, own)
        sweep, relay = self.sweep, self.relay
        if sweep is not None and relay is not None and relay.update(obs.t_s, inbox,
                                                                    fix is not None):
            if rejoin_m is None and relay.holds(obs.t_s, obs.target is not None, own, rows):
                rejoin_m = sweep.lane(obs.t_s, [own, *neighbours])
        if sweep is not None and not sweep.done:
            sweep.heard(obs.t_s, inbox)
            centre = sweep.regrouping(obs.t_s, fix is not None)
            if rejoin_m is None or centre:  # a lane's point, or the centre's
                lane = sweep.point(obs.t_s, fix is not None, [own, *neighbours], centre)
                rejoin_m = lane if lane is not None else rejoin_m
        search_m = 0.0
        if self.search is not None and rejoin_m is None:
            dist = math.dist(obs.pos_m.tolist(), target_m.tolist())
            search_m = self.search.widen(obs.t_s, dist, self.ring_m,
                                         None if fix is None else fix.t_s)
        belief = Belief(obs.t_s, obs.pos_m, obs.vel_mps, target_m, target_vel,
                        neighbours, obs.obstacles_m, rejoin_m, search_m,
                        self.sonar_hulls(obs))
        if self.guard:
            belief = _read_only(belief)
        # What the controller used, for the record: [[neighbour id, x, y], ...]
        # and [target x, y].
        belief_row = [rows, target_m.tolist()]
        vx, vy = self._force(belief, obs.tick)
        f, dt = self.sc.fleet, self.sc.run.dt_s
        n = math.hypot(vx, vy)
        if n > f.max_speed_mps:
            vx, vy = vx * f.max_speed_mps / n, vy * f.max_speed_mps / n
        px, py = obs.pos_m.tolist()
        brake = None
        if self.barrier is not None:  # it takes over the governor's job
            if obs.contacts is not None and len(obs.contacts):
                wx, wy = obs.vel_mps.tolist()
                vx, vy, brake = self.barrier.filter(vx, vy, px, py, wx, wy, obs.contacts)
        elif f.safety_governor and len(obs.obstacles_m):
            vx, vy, brake = govern(vx, vy, px, py, obs.obstacles_m, obs.obstacle_vel_mps,
                                   self.keep_m, f.max_accel_mps2, dt)
        wx, wy = obs.vel_mps.tolist()
        if f.command_map == "acceleration":
            accel = literal_command(vx, vy, f.max_accel_mps2)
        else:
            accel = velocity_command(vx, vy, wx, wy, f.max_speed_mps, f.max_accel_mps2,
                                     dt, brake)
        return Command(self.agent_id, obs.tick, accel, 0.0, belief_row), [self.report(obs)]
