"""World: eq. (1) kinematics, the target's strategy, sensing, completion."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from auvhunt.scenarios.schema import Scenario, from_dict
from auvhunt.world.task import formation, is_complete, max_angular_gap_deg
from auvhunt.world.world import World, integrate, target_velocity

finite = st.floats(-1e6, 1e6, allow_nan=False, allow_infinity=False)


def _fleet(static: Scenario):
    return static.fleet


def test_integrate_hand_values(static: Scenario) -> None:
    # v = (1, 0), a = (1, 0), dt = 1: v -> (2, 0), p -> (2, 0) (semi-implicit Euler).
    p, v = integrate(np.zeros((1, 2)), np.array([[1.0, 0.0]]), np.array([[1.0, 0.0]]),
                     1.0, static.fleet)
    assert np.allclose(v, [[2.0, 0.0]]) and np.allclose(p, [[2.0, 0.0]])
    # a command above a_max = 1.5 is clipped: (10, 0) acts as (1.5, 0).
    p, v = integrate(np.zeros((1, 2)), np.array([[1.0, 0.0]]), np.array([[10.0, 0.0]]),
                     1.0, static.fleet)
    assert np.allclose(v, [[2.5, 0.0]])
    # braking below V_min keeps the heading at V_min = 0.1 (0.5 - 0.45 = 0.05).
    p, v = integrate(np.zeros((1, 2)), np.array([[0.0, 0.5]]), np.array([[0.0, -0.45]]),
                     1.0, static.fleet)
    assert np.allclose(v, [[0.0, 0.1]])


@settings(max_examples=300, deadline=None)
@given(speed=st.floats(0.1, 3.0), heading=st.floats(-np.pi, np.pi), ax=finite, ay=finite,
       dt=st.floats(0.05, 2.0))
def test_kinematic_limits_hold_for_any_command(speed: float, heading: float, ax: float,
                                                ay: float, dt: float) -> None:
    from auvhunt.scenarios.schema import load
    from tests.conftest import STATIC
    fleet = load(STATIC).fleet
    vel = speed * np.array([[np.cos(heading), np.sin(heading)]])
    pos, new_v = integrate(np.zeros((1, 2)), vel, np.array([[ax, ay]]), dt, fleet)
    speed = float(np.linalg.norm(new_v))
    assert fleet.min_speed_mps - 1e-9 <= speed <= fleet.max_speed_mps + 1e-9
    assert np.linalg.norm(pos) <= fleet.max_speed_mps * dt + 1e-9
    # the speed change is at most a_max dt unless the speed clamp acted
    old = float(np.linalg.norm(vel))
    free = fleet.min_speed_mps + 1e-6 < speed < fleet.max_speed_mps - 1e-6
    if free and fleet.min_speed_mps < old:
        assert np.linalg.norm(new_v - vel) <= fleet.max_accel_mps2 * dt + 1e-9


def test_target_cruises_without_threat(static: Scenario) -> None:
    v = target_velocity(static.target, np.array([100.0, 110.0]), np.array([-0.3, -0.5]),
                        np.array([[0.0, 0.0]]), np.zeros((0, 2)))
    assert np.allclose(v, [-0.3, -0.5])


def test_target_flees_one_hunter_at_full_speed(static: Scenario) -> None:
    t = np.array([100.0, 100.0])
    v = target_velocity(static.target, t, np.zeros(2), np.array([[90.0, 100.0]]),
                        np.zeros((0, 2)))
    assert np.allclose(v, [1.697, 0.0])


def test_target_trapped_by_even_ring(static: Scenario) -> None:
    t = np.array([0.0, 0.0])
    ang = np.arange(8) * np.pi / 4
    ring = 10 * np.stack([np.cos(ang), np.sin(ang)], axis=1)
    v = target_velocity(static.target, t, np.zeros(2), ring, np.zeros((0, 2)))
    assert np.linalg.norm(v) < 1e-9
    # a half ring behind: speed = V_T2 * mean resultant length (about 0.64 for 5 of 8)
    half = ring[2:7]
    v = target_velocity(static.target, t, np.zeros(2), half, np.zeros((0, 2)))
    mean = np.linalg.norm((-half / 10).mean(axis=0))
    assert math.isclose(np.linalg.norm(v), 1.697 * mean, rel_tol=1e-9)


def test_sensing_is_limited_to_L(static: Scenario) -> None:
    sc = from_dict({"fleet": {"count": 1, "start_positions_m": [[0.0, 0.0]],
                              "start_jitter_m": 0.0},
                    "target": {"start_m": [9.9, 0.0]},
                    "obstacles": [{"center_m": [0.0, 10.0]}, {"center_m": [0.0, -10.5]}]})
    w = World(sc, np.random.default_rng(0))
    obs = w.observe_all()[0]
    assert obs.target is not None and np.allclose(obs.target.pos_m, [9.9, 0.0])
    assert np.allclose(obs.obstacles_m, [[0.0, 10.0]])
    sc2 = dataclasses.replace(sc, target=dataclasses.replace(sc.target, start_m=[10.1, 0.0]))
    assert World(sc2, np.random.default_rng(0)).observe_all()[0].target is None


def test_obstacles_move_uniformly(dynamic: Scenario) -> None:
    w = World(dynamic, np.random.default_rng(0))
    start = w.state.obstacles_m.copy()
    for _ in range(10):
        w.step(np.zeros((dynamic.fleet.count, 2)))
    vel = np.array([o.velocity_mps for o in dynamic.obstacles])
    assert np.allclose(w.state.obstacles_m, start + 10 * vel)


def test_ring_geometry_and_completion(static: Scenario) -> None:
    ang = np.arange(8) * np.pi / 4
    ring = 10 * np.stack([np.cos(ang), np.sin(ang)], axis=1)
    assert math.isclose(max_angular_gap_deg(ring, np.zeros(2)), 45.0)
    f = formation(ring, np.zeros(2))
    assert f.centroid_error_m < 1e-12 and math.isclose(f.radius_mean_m, 10.0)
    assert is_complete(ring, np.zeros(2), static.task)
    # a half ring has its centre off the target and leaves it outside the hull
    assert not is_complete(ring[:4], np.zeros(2), static.task)
    # a ring too tight fails the [0.5, 1.5] R_T band
    assert not is_complete(ring * 0.4, np.zeros(2), static.task)
    # the target just outside the hull: gap above 180 degrees
    assert max_angular_gap_deg(ring[:4], np.zeros(2)) > 180
