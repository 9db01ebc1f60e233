"""The brain of one AUV: estimator, controller and the force -> command map."""

from __future__ import annotations

import math

import numpy as np

from agents.controllers import Belief, make_controller
from agents.estimation import ESTIMATORS
from agents.messages import Command, Observation, Packet, make_packet
from scenarios.schema import Scenario


def safe_closing_speed(gap_m: float, a_max: float, dt_s: float) -> float:
    """Largest closing speed v with v dt + v^2 / (2 a_max) <= gap: one step at v,
    then braking at a_max, ends short of the gap."""
    if gap_m <= 0:
        return 0.0
    return a_max * (-dt_s + math.sqrt(dt_s * dt_s + 2 * gap_m / a_max))


def govern(v_des: np.ndarray, pos_m: np.ndarray, obstacles_m: np.ndarray,
           obstacle_vel_mps: np.ndarray, keep_m: float, a_max: float,
           dt_s: float) -> np.ndarray:
    """Cap the closing speed towards each obstacle and slide along it.

    The speed taken off the approach is given to the tangent on the side the
    AUV already leans to relative to the obstacle, so a head-on approach turns into a sidestep rather
    than a standstill (a local minimum the perturbation cannot leave when the
    force itself is not zero).
    """
    for o, vo in zip(obstacles_m, obstacle_vel_mps, strict=True):
        off = o - pos_m
        d = math.hypot(off[0], off[1])
        if d < 1e-9:
            continue
        n = off / d
        allowed = safe_closing_speed(d - keep_m, a_max, dt_s) + float(vo @ n)
        closing = float(v_des @ n)
        if closing > allowed:
            cut = closing - allowed
            t = np.array([-n[1], n[0]])
            # Decide the side in the obstacle's frame: pass behind a mover.
            side = 1.0 if float((v_des - vo) @ t) >= 0 else -1.0
            v_des = v_des - cut * n + side * cut * t
    return v_des


def velocity_command(v_des: np.ndarray, vel_mps: np.ndarray, v_max: float,
                     a_max: float, dt_s: float) -> np.ndarray:
    """Acceleration that tracks the desired velocity (saturated at V_max) within a_max.

    The paper gives no force -> acceleration map (open point 5): this is a
    proportional velocity loop that reaches the desired velocity in one step
    when a_max allows.
    """
    n = float(np.hypot(*v_des))
    if n > v_max:
        v_des = v_des * (v_max / n)
    a = (v_des - vel_mps) / dt_s
    na = float(np.hypot(*a))
    if na > a_max:
        a = a * (a_max / na)
    return a


class Brain:
    """One AUV's decision code. Never sees ground truth."""

    def __init__(self, agent_id: int, sc: Scenario, rng: np.random.Generator) -> None:
        self.agent_id = agent_id
        self.sc = sc
        self.estimator = ESTIMATORS[sc.fleet.estimator](agent_id, sc)
        self.controller = make_controller(sc, rng)
        self.seq = 0
        self.keep_m = sc.world.safety_distance_m + sc.fleet.safety_margin_m

    def step(self, obs: Observation, inbox: list[Packet]) -> tuple[Command, list[Packet]]:
        est = self.estimator
        est.update(obs, inbox)
        target_m, target_vel = est.target(obs.t_s)
        belief = Belief(obs.t_s, obs.pos_m, obs.vel_mps, target_m, target_vel,
                        est.neighbours_m(obs.t_s), obs.obstacles_m)
        v_des = self.controller.force(belief)
        f, dt = self.sc.fleet, self.sc.run.dt_s
        n = float(np.hypot(*v_des))
        if n > f.max_speed_mps:
            v_des = v_des * (f.max_speed_mps / n)
        if f.safety_governor and len(obs.obstacles_m):
            v_des = govern(v_des, obs.pos_m, obs.obstacles_m, obs.obstacle_vel_mps,
                           self.keep_m, f.max_accel_mps2, dt)
        accel = velocity_command(v_des, obs.vel_mps, f.max_speed_mps, f.max_accel_mps2, dt)
        packet = make_packet(self.agent_id, self.seq, obs.t_s, obs.pos_m, obs.vel_mps,
                             est.target_fix)
        self.seq += 1
        return Command(self.agent_id, obs.tick, (float(accel[0]), float(accel[1]))), [packet]
