"""Worlds drawn per seed (scenarios/generate.py): the same world for the same
seed in every process, placements that keep their clearances, a record
that keeps the world, and bad settings refused by name."""

from __future__ import annotations

import math

import numpy as np
import pytest

import auvhunt as ah
from auvhunt.scenarios.generate import capacity, realise
from auvhunt.scenarios.layout import start_positions
from auvhunt.scenarios.schema import ScenarioError, from_dict, load, to_dict
from tests.conftest import ROOT, STATIC

FAMILIES = [ROOT / "scenarios" / f"worlds_{f}.toml" for f in ("open", "cluttered", "moving")]


def centres(sc: ah.Scenario) -> list[list[float]]:
    return [o.center_m for o in sc.obstacles]


@pytest.mark.parametrize("path", FAMILIES, ids=lambda p: p.stem)
def test_each_seed_draws_its_own_world_and_the_same_one_again(path) -> None:
    a = realise(load(path, {"run.seed": 1000}))
    b = realise(load(path, {"run.seed": 1000}))
    c = realise(load(path, {"run.seed": 1001}))
    g = load(path).world.generate
    assert len(a.obstacles) == g.obstacles + g.moving_obstacles
    assert centres(a) == centres(b) and a.target.start_m == b.target.start_m
    assert centres(a) != centres(c) and a.target.start_m != c.target.start_m
    assert not a.world.generate.active                 # concrete: nothing left to draw
    assert realise(a) is a
    # written out and read again (as a launched fleet's nodes do), the same world
    again = from_dict(to_dict(a), "again")
    assert centres(again) == centres(a) and again.target == a.target


@pytest.mark.parametrize("path", FAMILIES, ids=lambda p: p.stem)
def test_drawn_obstacles_keep_their_clearances(path) -> None:
    for seed in range(1000, 1020):
        sc = load(path, {"run.seed": seed})
        g = sc.world.generate
        w = realise(sc)
        starts = start_positions(sc.fleet, rng=None)
        tgt = np.array(w.target.start_m)
        obs = [(np.array(o.center_m), o.radius_m, o.velocity_mps) for o in w.obstacles]
        for i, (p, r, v) in enumerate(obs):
            assert g.radius_m[0] <= r <= g.radius_m[1]
            assert np.linalg.norm(starts - p, axis=1).min() >= r + g.clearance_m - 1e-9
            assert np.linalg.norm(tgt - p) >= r + g.clearance_m - 1e-9
            for q, rq, _ in obs[i + 1:]:
                assert np.linalg.norm(q - p) >= r + rq + g.min_gap_m - 1e-9
            speed = math.hypot(*v)
            if i < g.obstacles:
                assert speed == 0.0
            else:
                assert g.speed_mps[0] - 1e-9 <= speed <= g.speed_mps[1] + 1e-9
        # the target's start and cruise turn together round the start grid's
        # centre (by at most the bearing spread), and its start moves within
        # the distance spread
        centre = starts.mean(axis=0)
        nominal = np.array(sc.target.start_m) - centre
        turned = tgt - centre
        assert abs(np.linalg.norm(turned) - np.linalg.norm(nominal)) <= \
            g.target_distance_spread_m + 1e-9
        cv, wv = np.array(sc.target.cruise_velocity_mps), np.array(w.target.cruise_velocity_mps)
        turn = math.degrees(math.atan2(cv[0] * wv[1] - cv[1] * wv[0], cv @ wv))
        assert abs(turn) <= g.target_bearing_spread_deg + 1e-9


def test_no_generator_no_change_and_the_paper_stream_untouched() -> None:
    sc = load(STATIC)
    assert realise(sc) is sc
    # a generator draws from its own stream: the world's draws (start jitter)
    # are those of the scenario without it
    gen = realise(load(STATIC, {"world.generate.obstacles": 3}))
    a = ah.run(sc).record.positions[0]
    b = ah.run(gen).record.positions[0]
    assert np.array_equal(a, b)


def test_the_record_keeps_the_drawn_world_and_the_figure_says_so(tmp_path) -> None:
    sc = load(FAMILIES[1], {"run.seed": 1003, "run.steps": 5})
    ep = ah.run(sc)
    head = ep.record.header
    w = realise(sc)
    assert [o["center_m"] for o in head["scenario"]["obstacles"]] == centres(w)
    assert head["scenario"]["target"]["start_m"] == w.target.start_m
    assert head["world_drawn"]["obstacles_drawn"] == 12
    assert head["world_drawn"]["generate"]["obstacles"] == 12
    assert ep.record.obstacles.shape[1] == 12
    assert ep.metrics["min_obstacle_distance_m"] is not None
    from auvhunt.studies.plots import world_text
    assert world_text(ep.record) == "world drawn for seed 1003: 12 obstacles"
    paths = ep.save(tmp_path)
    assert all(p.stat().st_size > 0 for p in paths)


@pytest.mark.parametrize("changes, key", [
    ({"world.generate.obstacles": -1}, "world.generate.obstacles"),
    ({"world.generate.moving_obstacles": -3}, "world.generate.moving_obstacles"),
    ({"world.generate.obstacles": 60, "world.generate.radius_m": [2.0, 5.0]},
     "world.generate.obstacles"),
    ({"world.generate.obstacles": 3, "world.generate.clearance_m": 2.0},
     "world.generate.clearance_m"),
    ({"world.generate.obstacles": 3, "world.generate.radius_m": [0.0, 1.0]},
     "world.generate.radius_m"),
    ({"world.generate.obstacles": 3, "world.generate.speed_mps": [1.0]},
     "world.generate.speed_mps"),
    ({"world.generate.obstacles": 3, "world.generate.approach_share": 1.5},
     "world.generate.approach_share"),
    ({"world.generate.obstalces": 3}, "world.generate.obstalces"),
    ({"world.generate.obstacles": 3, "world.generate.radius_m": [0.4, 1.0],
      "fleet.safety_barrier": True}, "world.generate.radius_m"),
    ({"obstacles": [{"center_m": [50.0, 50.0], "radius_m": 0.5}],
      "fleet.safety_barrier": True}, "obstacles[0].radius_m"),
])
def test_bad_generator_values_name_the_key(changes, key) -> None:
    with pytest.raises(ScenarioError) as err:
        load(STATIC, changes)
    msg = str(err.value)
    assert key in msg and "\n" not in msg


def test_capacity_bounds_what_is_asked_for() -> None:
    sc = load(FAMILIES[1])
    for where, asked, most in capacity(sc):
        assert asked <= most, where
    with pytest.raises(ScenarioError, match="cannot fit in the approach corridor"):
        load(STATIC, {"world.generate.obstacles": 40, "world.generate.approach_share": 1.0})
