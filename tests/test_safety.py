"""The safety layer (agents/safety.py) and the sonar contacts it reads:
hand-made encounters at 100 % packet loss, the programme against hand
values, and the invariant that hulls never touch."""

from __future__ import annotations

import math
import os

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import auvhunt as ah
from auvhunt.agents.safety import Barrier, project, safe_closing_speed
from auvhunt.messages import Contacts
from auvhunt.scenarios.schema import Scenario, from_dict, load
from auvhunt.world.world import World
from tests.conftest import STATIC


def encounter(barrier: bool, starts: list[list[float]], target: list[float],
              controller: str = "apf", obstacles: list[dict] | None = None,
              **fleet: object) -> Scenario:
    """AUVs heading for a still target at 100 % packet loss: they never hear
    each other, so only their own sonar can keep them apart."""
    return from_dict({
        "run": {"steps": 60, "seed": 1},
        "fleet": {"count": len(starts), "controller": controller, "start_positions_m": starts,
                  "start_jitter_m": 0.0, "safety_barrier": barrier, **fleet},
        "target": {"start_m": target, "cruise_velocity_mps": [0.0, 0.0],
                   "escape_speed_mps": 0.0},
        "task": {"hunt_radius_m": 0.5},
        "obstacles": obstacles or [],
        "channel": {"loss_probability": 1.0}})


def closest_hulls_m(run: ah.Episode) -> float:
    pos = run.record.positions
    d = np.linalg.norm(pos[:, :, None] - pos[:, None, :], axis=3)
    n = pos.shape[1]
    d[:, np.arange(n), np.arange(n)] = np.inf
    return float(d.min())


@pytest.mark.parametrize("controller", ["apf", "hap-iapf"])
def test_head_on_at_total_loss_touches_without_the_layer_and_not_with_it(
        controller: str) -> None:
    starts = [[-30.0, 0.0], [30.0, 0.0]]  # both aim at the target between them
    off = ah.run(encounter(False, starts, [0.0, 0.0], controller))
    on = ah.run(encounter(True, starts, [0.0, 0.0], controller))
    assert off.metrics["safety"]["hull_contacts"] >= 1
    assert closest_hulls_m(off) < 1.0                   # two hulls of 0.5 m
    assert on.metrics["safety"]["hull_contacts"] == 0
    assert on.metrics["safety"]["collisions"] == 0
    assert closest_hulls_m(on) >= 1.5 - 1e-6           # hulls plus the 0.5 m margin
    assert on.metrics["channel"]["delivered"] == 0     # no packet helped


def test_head_on_pair_passes_each_other_to_starboard() -> None:
    """Heading for points beyond each other on one line, the pair does not
    stop nose to nose: both keep to their right, pass, and go on."""
    # the target is far out of sight; each AUV believes it at its own goal,
    # AUV 0 at +40 and AUV 1 at -40, as no packet tells them otherwise
    sc = encounter(True, [[-30.0, 0.0], [30.0, 0.0]], [0.0, 1000.0])
    goals = {0: (40.0, 0.0), 1: (-40.0, 0.0)}
    from auvhunt.agents.brain import Brain
    from auvhunt.scenarios.seeding import ROLE_AGENT, ROLE_WORLD, stream

    w = World(sc, stream(1, ROLE_WORLD))
    agents = [Brain(i, sc, stream(1, ROLE_AGENT, i)) for i in range(2)]
    for i, b in enumerate(agents):
        b.estimator.prior_m = np.array(goals[i])
    track = []
    for _ in range(50):
        obs = w.observe_all()
        accel = np.array([agents[i].step(obs[i], [])[0].accel_mps2 for i in range(2)])
        w.step(accel)
        track.append(w.state.pos_m.copy())
    p = np.array(track)
    gap = np.linalg.norm(p[:, 0] - p[:, 1], axis=1)
    assert gap.min() >= 1.5 - 1e-6
    # where they meet, AUV 0 (heading +x) is below AUV 1 (heading -x): each
    # went to its right, and neither stopped (they met at speed)
    k = int(gap.argmin())
    assert p[k, 0, 1] < p[k, 1, 1] - 1.0
    assert gap.min() < 8.0
    # and they passed: each ends on the far side of the other's start line
    assert p[-1, 0, 0] > 10.0 and p[-1, 1, 0] < -10.0


def test_an_auv_keeps_clear_of_a_moving_obstacle_its_controller_ignores() -> None:
    """APF with no obstacle term steers straight through an obstacle coming
    the other way; the layer alone keeps the hull off it and outside the
    safety distance. With the governor off too, the hull hits it."""
    obstacle = [{"center_m": [40.0, 0.0], "radius_m": 2.0, "velocity_mps": [-1.0, 0.0]}]
    blind = ["controller.apf.obstacle_gain=0"]
    off = ah.run(encounter(False, [[0.0, 0.0]], [80.0, 0.0], obstacles=obstacle,
                           safety_governor=False).replace(blind))
    on = ah.run(encounter(True, [[0.0, 0.0]], [80.0, 0.0], obstacles=obstacle,
                          safety_governor=False).replace(blind))
    assert off.metrics["safety"]["obstacle_contacts"] == 1
    assert on.metrics["safety"]["collisions"] == 0
    assert on.metrics["safety"]["breaches"] == 0
    assert on.metrics["min_obstacle_distance_m"] >= 3.0
    # and it got past: it ends beyond the obstacle, near its target
    assert on.record.positions[-1, 0, 0] > on.record.obstacles[-1, 0, 0] + 5.0


def test_project_against_hand_values() -> None:
    # one half-plane x <= 1 from (3, 0): (1, 0)
    assert project(3.0, 0.0, [(1.0, 0.0, 1.0, True)]) == pytest.approx((1.0, 0.0))
    # x <= 1 and y <= 1 from (3, 3): the corner (1, 1)
    assert project(3.0, 3.0, [(1.0, 0.0, 1.0, True), (0.0, 1.0, 1.0, True)]) == \
        pytest.approx((1.0, 1.0))
    # a feasible point is kept as it is
    assert project(0.5, 0.2, [(1.0, 0.0, 1.0, True)]) == (0.5, 0.2)
    # (x + y) / sqrt 2 <= 0 from (1, 1): the origin
    r = 1 / math.sqrt(2)
    assert project(1.0, 1.0, [(r, r, 0.0, True)]) == pytest.approx((0.0, 0.0), abs=1e-12)
    # x <= -1 (hard) against -x <= -1 (soft, x >= 1): the hard one wins
    x, _ = project(0.0, 0.0, [(1.0, 0.0, -1.0, True), (-1.0, 0.0, -1.0, False)])
    assert x == pytest.approx(-1.0)


def barrier(**kw: float) -> Barrier:
    base = dict(body_radius_m=0.5, margin_m=0.5, safety_distance_m=3.0, noise_m=0.0,
                a_max=1.5, dt_s=1.0, v_max=3.0)
    return Barrier(**{**base, **kw})


def contacts(*rows: tuple[float, float, float, float, float]) -> Contacts:
    return Contacts([tuple(map(float, r)) for r in rows])


def test_barrier_bounds_against_hand_values() -> None:
    b = barrier()
    # a still obstacle 8 m ahead (radius 2): keep 3 + 0.5 m, gap 4.5 m
    ((nx, ny, bound, peer, _, _),) = b.constraints(0.0, 0.0, 3.0, 0.0,
                                                   contacts((8.0, 0.0, 0.0, 0.0, 2.0)))
    assert (nx, ny, peer) == (1.0, 0.0, False)
    assert bound == pytest.approx(safe_closing_speed(4.5, 1.5, 1.0))
    # a peer 6 m ahead, both still: keep 1.5 m, gap 4.5 m, half of the slack
    ((_, _, bound, peer, _, _),) = b.constraints(0.0, 0.0, 0.0, 0.0,
                                                 contacts((6.0, 0.0, 0.0, 0.0, 0.5)))
    assert peer and bound == pytest.approx(0.5 * safe_closing_speed(4.5, 1.5, 1.0))
    # a peer closing faster than the bound: the excess is all this AUV's
    ((_, _, bound, _, _, _),) = b.constraints(0.0, 0.0, 2.0, 0.0,
                                              contacts((3.0, 0.0, -2.0, 0.0, 0.5)))
    slack = safe_closing_speed(1.5, 1.5, 1.0) - 4.0
    assert slack < 0 and bound == pytest.approx(2.0 + slack)
    # a peer 6 m ahead moving away at 2 m/s, as fast as this AUV: it may brake
    # for something ahead of it, so the bound keeps behind where it would stop
    ((_, _, bound, _, _, _),) = b.constraints(0.0, 0.0, 2.0, 0.0,
                                              contacts((6.0, 0.0, 2.0, 0.0, 0.5)))
    assert bound == pytest.approx(safe_closing_speed(4.5 + 2.0 ** 2 / 3.0, 1.5, 1.0))
    # far bodies cannot bind within V_max and are left out
    assert b.constraints(0.0, 0.0, 3.0, 0.0, contacts((40.0, 0.0, 0.0, 0.0, 0.5))) == []


def test_contacts_are_every_body_in_sonar_range_nearest_first() -> None:
    sc = load(STATIC, {"fleet.safety_barrier": True, "fleet.count": 3,
                       "fleet.start_positions_m": [[0.0, 0.0], [6.0, 0.0], [30.0, 0.0]],
                       "obstacles": [{"center_m": [0.0, 4.0], "radius_m": 2.0}],
                       "world.contact_range_m": 8.0})
    w = World(sc, np.random.default_rng(0))
    w.state.vel_mps = np.array([[1.0, 0.0], [0.0, 2.0], [0.0, 0.0]])
    obs = w.observe_all()
    c = obs[0].contacts
    assert c is not None
    assert c.pos_m.tolist() == [[0.0, 4.0], [6.0, 0.0]]       # the obstacle is nearer
    assert c.radius_m.tolist() == [2.0, 0.5]
    assert c.vel_mps.tolist() == [[0.0, 0.0], [0.0, 2.0]]
    assert len(obs[2].contacts) == 0                          # 24 m from everyone
    # no barrier, no sonar: nothing is computed
    assert load(STATIC).fleet.safety_barrier is False
    assert World(load(STATIC), np.random.default_rng(0)).observe_all()[0].contacts is None


def test_sonar_noise_moves_the_offsets_only() -> None:
    sc = load(STATIC, {"fleet.safety_barrier": True, "world.obstacle_position_std_m": 0.3,
                       "world.nav_position_std_m": 1.0})
    w = World(sc, np.random.default_rng(0))
    obs = w.observe_all()
    truth = w.state.pos_m
    o = obs[0]
    assert o.contacts is not None and len(o.contacts)
    # the offsets to the true hulls differ from the truth by the sonar's error,
    # not by the navigation error of either AUV (1 m here)
    true_off = truth[1:] - truth[0]
    sensed_off = o.contacts.pos_m - o.pos_m
    err = np.min(np.linalg.norm(sensed_off[:, None] - true_off[None], axis=2), axis=1)
    assert err.max() < 5 * 0.3 * math.sqrt(2)
    assert err.max() > 0.0


@settings(max_examples=int(os.environ.get("AUVHUNT_HYPOTHESIS_EXAMPLES", "25")), deadline=None)
@given(st.lists(st.tuples(st.floats(-40, 40), st.floats(-40, 40)), min_size=2, max_size=3,
                unique=True),
       st.sampled_from(["apf", "hap-iapf", "oapf"]))
def test_hulls_never_touch_at_total_loss(starts: list[tuple[float, float]],
                                         controller: str) -> None:
    """Two or three AUVs from anywhere, all heading for one point and deaf to
    each other: with the layer on, no two hulls ever touch. (Five closing on
    one point from all sides can leave no velocity that keeps every bound;
    the layer then breaks the peers' bounds least, and hypothesis found a
    contact so: agents/safety.py, "Limits".)"""
    pts = np.array(starts)
    d = np.linalg.norm(pts[:, None] - pts[None], axis=2)
    np.fill_diagonal(d, np.inf)
    if d.min() < 3.0:  # a start already inside the margin is not an encounter
        return
    sc = encounter(True, pts.tolist(), [0.0, 0.0], controller).replace({"run.steps": 50})
    run = ah.run(sc)
    assert run.metrics["safety"]["hull_contacts"] == 0
    assert closest_hulls_m(run) >= 1.0
