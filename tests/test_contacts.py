"""Contacts: collisions and safety-distance breaches (world/safety.py),
at the ticks and between them."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from auvhunt.scenarios.schema import Scenario, from_dict
from auvhunt.world.safety import SafetyWatch, closest_in_step
from auvhunt.world.world import World


def _drive(sc: Scenario, velocity_mps: dict[int, tuple[float, float]]):
    """Run ``sc``'s world with every AUV held at a fixed velocity (the command
    that reaches it in one step); the record entries."""
    from auvhunt.engine.record import Record, TickEntry, record_header
    from auvhunt.engine.tick import Exchanged, Lockstep, Ticks
    from auvhunt.messages import Command

    ticks = Ticks(sc, World(sc, np.random.default_rng(0)), Lockstep())
    entries: list[TickEntry] = []

    def exchange(t, s, _obs):
        return Exchanged({i: Command(i, s.tick, tuple(
            (np.asarray(v) - s.vel_mps[i]) / sc.run.dt_s)) for i, v in velocity_mps.items()})
    ticks.run(exchange, entries.append)
    return Record(record_header(sc), entries)


def test_safety_events_on_a_hand_made_crossing(static: Scenario) -> None:
    """AUV 0 crosses an obstacle (radius 2 m, hull 0.5 m, safety distance
    3 m) at 0.75 m/s from x = -10.2: x_k = -10.2 + 0.75 k, so it breaches the
    safety distance at k = 10 (2.7 m) and touches the obstacle at k = 11
    (1.95 m < 2.5 m). AUVs 1 and 2 meet head on from x = -/+10.2: their gap
    20.4 - 1.5 k is below two hull radii (1 m) first at k = 13 (0.9 m). Each
    contact is one event, at the tick it begins."""
    from auvhunt.scenarios.schema import to_dict
    from auvhunt.studies.metrics import safety_metrics

    raw = to_dict(static)
    raw["fleet"].update(count=3, start_positions_m=[[-10.2, 0.0], [-10.2, 30.0],
                                                    [10.2, 30.0]], body_radius_m=0.5)
    raw["target"]["start_m"] = [100.0, -100.0]
    raw["obstacles"] = [{"center_m": [0.0, 0.0], "radius_m": 2.0, "velocity_mps": [0.0, 0.0]}]
    raw["run"].update(steps=25)
    sc = from_dict(raw)
    rec = _drive(sc, {0: (0.75, 0.0), 1: (0.75, 0.0), 2: (-0.75, 0.0)})
    got = [(e["tick"], e["event"], e["agent"], e.get("obstacle", e.get("other_agent")),
            round(e["distance_m"], 6)) for t in rec.ticks for e in t.events]
    assert got == [(10, "safety_breach", 0, 0, 2.7), (11, "collision", 0, 0, 1.95),
                   (13, "collision", 1, 2, 0.9)]
    assert safety_metrics(rec) == {"collisions": 2, "first_collision_tick": 11,
                                   "breaches": 1, "first_safety_breach_tick": 10,
                                   "hull_contacts": 1, "obstacle_contacts": 1}


def test_no_contact_on_the_paper_presets(static: Scenario, dynamic: Scenario) -> None:
    import auvhunt as ah

    for sc in (static, dynamic):
        m = ah.run(sc).metrics
        assert m["safety"] == {"collisions": 0, "first_collision_tick": None,
                               "breaches": 0, "first_safety_breach_tick": None,
                               "hull_contacts": 0, "obstacle_contacts": 0}
        assert m["completed_safely"]


@settings(max_examples=60, deadline=None)
@given(st.integers(2, 60), st.integers(0, 5), st.integers(0, 2**32 - 1))
def test_the_safety_watch_finds_the_same_contacts_looped_and_with_numpy(n: int, m: int,
                                                                        seed: int) -> None:
    """Both ways of checking every pair give the same contacts and distances,
    bit for bit, in a crowd where hulls and obstacles touch, at a tick and
    over a step."""
    from pathlib import Path

    from auvhunt.scenarios import load
    sc = load(Path(__file__).resolve().parents[1] / "scenarios" / "paper_static.toml")
    rng = np.random.default_rng(seed)
    radii = rng.uniform(0.5, 3.0, m)
    watch = SafetyWatch(sc, radii)
    pos = rng.uniform(0, 12, (n, 2))
    pos[1] = pos[0] + 0.3  # one hull contact at least
    obstacles = rng.uniform(0, 12, (m, 2))
    looped = watch._near_looped(pos, obstacles)
    assert looped == watch._near_numpy(pos, obstacles)
    assert ("auv", 0, 1) in looped
    # over a step from other positions (moves of up to 4 m, obstacles moving too)
    before = (pos + rng.uniform(-4, 4, (n, 2)), obstacles + rng.uniform(-1, 1, (m, 2)))
    looped = watch._near_looped(pos, obstacles, before)
    assert looped == watch._near_numpy(pos, obstacles, before)
    assert ("auv", 0, 1) in looped


def _events(watch: SafetyWatch, steps: list[tuple[list, list]]) -> list[tuple]:
    """(tick, event, agent, other, distance) of every event over ``steps``
    (positions and obstacle centres per tick)."""
    out = []
    for k, (pos, obs) in enumerate(steps):
        for e in watch.check(k, np.array(pos, dtype=float).reshape(-1, 2),
                             np.array(obs, dtype=float).reshape(-1, 2)):
            out.append((e["tick"], e["event"], e["agent"],
                        e.get("obstacle", e.get("other_agent")), round(e["distance_m"], 9)))
    return out


def test_contacts_between_two_ticks_are_found(static: Scenario) -> None:
    """Hulls 0.5 m in radius, an obstacle of 2 m at (0, 10), safety distance
    3 m. AUVs 0 and 1 meet head on at 3 m/s, 0.3 m apart sideways: 1.24 m
    between centres at tick 0, 4.81 m at tick 1, 0.3 m at s = 0.2 of the
    step (relative motion (-1.2, -0.3) -> (4.8, -0.3)). AUV 2 passes the
    obstacle 2.8 m from its centre at mid-step, 3.18 m from it at both
    ticks. Neither is seen at the ticks alone; over the step both are, at
    tick 1 with the step's closest distance. Tick 2 holds still (the
    contacts end); at tick 3 AUV 2 passes back: a new breach."""
    obstacle = [[0.0, 10.0]]
    t0 = [[-0.6, 0.0], [0.6, 0.3], [-1.5, 7.2]]
    t1 = [[2.4, 0.0], [-2.4, 0.3], [1.5, 7.2]]
    t3 = [[2.4, 0.0], [-2.4, 0.3], [-1.5, 7.2]]
    steps = [(t0, obstacle), (t1, obstacle), (t1, obstacle), (t3, obstacle)]
    got = _events(SafetyWatch(static, np.array([2.0])), steps)
    assert got == [(1, "collision", 0, 1, 0.3), (1, "safety_breach", 2, 0, 2.8),
                   (3, "safety_breach", 2, 0, 2.8)]
    # the same ticks checked one by one, each as a first tick: nothing
    assert all(SafetyWatch(static, np.array([2.0])).check(0, np.array(p), np.array(o)) == []
               for p, o in steps)


def test_a_contact_within_each_step_counts_each_time(static: Scenario) -> None:
    """AUV 0 passes the obstacle back and forth, 3.18 m from its centre at
    every tick and 2.8 m at every mid-step: a breach in each step, each one
    counted (a contact that ends within its step is not going on at the
    next); AUV 1 comes inside the safety distance in step 1 and stays:
    one breach."""
    obstacle = [[0.0, 10.0]]
    stays = [[-10.0, 14.0], [-2.0, 12.0], [-2.0, 12.0], [-2.0, 12.0]]
    xs = [-1.5, 1.5, -1.5, 1.5]
    steps = [([[x, 7.2], stays[k]], obstacle) for k, x in enumerate(xs)]
    got = _events(SafetyWatch(static, np.array([2.0])), steps)
    near = round(math.hypot(2, 2), 9)
    assert got == [(1, "safety_breach", 0, 0, 2.8), (1, "safety_breach", 1, 0, near),
                   (2, "safety_breach", 0, 0, 2.8), (3, "safety_breach", 0, 0, 2.8)]


def test_a_moving_obstacle_that_sweeps_over_a_hull_between_ticks(static: Scenario) -> None:
    """An obstacle of 1 m radius crosses a still AUV 1.2 m off its track
    (hit: 1.5 m between centres), from 2.9 m before it to 2.9 m past it in
    one step: 1.2 m at mid-step, 3.14 m (beyond the safety distance) at the
    ticks."""
    pos = [[0.0, 0.0]]
    steps = [(pos, [[-2.9, 1.2]]), (pos, [[2.9, 1.2]])]
    got = _events(SafetyWatch(static, np.array([1.0])), steps)
    assert got == [(1, "collision", 0, 0, 1.2), (1, "safety_breach", 0, 0, 1.2)]


def test_closest_in_step_by_hand() -> None:
    """The closest squared distance of a straight relative motion: inside
    the step when the closest point falls there, else its end; a motion of
    none is its end."""
    r0 = np.array([[-1.2, -0.3], [1.0, 1.0], [3.0, 0.0], [2.0, 0.0]])
    r1 = np.array([[4.8, -0.3], [2.0, 2.0], [-1.0, 0.0], [2.0, 0.0]])
    got = closest_in_step(r0, r1)
    # through the origin at s = 0.75: 0; moving away: the end, 8; still: 4
    assert np.allclose(got, [0.09, 8.0, 0.0, 4.0], atol=1e-12, rtol=0)
    assert got[1] == 8.0 and got[3] == 4.0  # the ends, bit for bit


def test_the_min_obstacle_distance_counts_the_motion_between_ticks() -> None:
    from auvhunt.studies.measures import closest_obstacle_distance

    pos = np.array([[[-1.5, 7.2]], [[1.5, 7.2]]])  # (ticks, AUVs, 2)
    obs = np.array([[[0.0, 10.0]], [[0.0, 10.0]]])
    assert math.isclose(closest_obstacle_distance(pos, obs), 2.8, abs_tol=1e-12)
    assert math.isclose(closest_obstacle_distance(pos[:1], obs[:1]), math.hypot(1.5, 2.8))


def _sampled_min(a0: np.ndarray, a1: np.ndarray, b0: np.ndarray, b1: np.ndarray) -> float:
    """The least distance between two bodies over a step, by 2,001 points
    along their straight moves (an oracle apart from ``closest_in_step``)."""
    s = np.linspace(0.0, 1.0, 2001)[1:, None]
    rel = (a0 + s * (a1 - a0)) - (b0 + s * (b1 - b0))
    return float(np.sqrt((rel * rel).sum(axis=1)).min())


def test_every_hull_contact_of_a_weak_link_run_is_one_over_its_step() -> None:
    """acoustic_static (Kalman tracks over a lossy acoustic link) has hull
    contacts: each event's distance is the step's least distance (sampled
    along the moves, to 1e-3 m), below two hull radii; of seeds 0-2 at
    least one contact is one that the ticks alone do not show."""
    import auvhunt as ah
    from auvhunt.scenarios import load
    from tests.conftest import ROOT

    between = 0
    for seed in (0, 1, 2):
        sc = load(ROOT / "scenarios" / "acoustic_static.toml", [f"run.seed={seed}"])
        rec = ah.run(sc).record
        pos, hull = rec.positions, 2 * sc.fleet.body_radius_m
        hulls = [e for t in rec.ticks for e in t.events
                 if e["event"] == "collision" and "other_agent" in e]
        assert hulls, seed
        for e in hulls:
            k, i, j = e["tick"], e["agent"], e["other_agent"]
            at_tick = float(np.linalg.norm(pos[k, i] - pos[k, j]))
            least = at_tick if k == 0 else _sampled_min(pos[k - 1, i], pos[k, i],
                                                        pos[k - 1, j], pos[k, j])
            assert e["distance_m"] < hull and abs(e["distance_m"] - least) < 1e-3, (seed, e)
            between += at_tick >= hull
    assert between >= 1
