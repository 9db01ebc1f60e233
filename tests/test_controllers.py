"""Controllers against hand-checked values of the paper's equations."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import auvhunt as ah
from auvhunt.agents.brain import govern
from auvhunt.agents.controllers import Apf, Belief, HapIapf, Oapf, mu
from auvhunt.agents.safety import safe_closing_speed
from auvhunt.scenarios.schema import Scenario, load
from tests.conftest import STATIC


def belief(pos, target, neighbours=(), obstacles=()) -> Belief:
    return Belief(0.0, np.asarray(pos, float), np.zeros(2), np.asarray(target, float),
                  np.zeros(2), [(x, y) for x, y in np.asarray(neighbours, float).reshape(-1, 2)
                                .tolist()],
                  np.asarray(obstacles, float).reshape(-1, 2))


def bare(sc: Scenario, **hap) -> Scenario:
    """HAP-IAPF with unit gains, so the forces are the paper's equations."""
    unit = dict(target_gain=1.0, target_force_max=1e9, neighbour_gain=1.0,
                neighbour_force_max=1e9, obstacle_gain=1.0, perturbation=0.0,
                target_feedforward=False)
    cfg = dataclasses.replace(sc.controller.hap_iapf, **{**unit, **hap})
    return dataclasses.replace(sc, controller=dataclasses.replace(sc.controller, hap_iapf=cfg))


def test_mu_eq15() -> None:
    assert mu(0.0) == pytest.approx(1.0)
    assert mu(0.5) == pytest.approx(0.5)
    assert mu(1.0) == pytest.approx(0.0, abs=1e-12)
    assert mu(0.25) == pytest.approx(0.5 * (1 - math.tan(-math.pi / 8)))


def test_target_term_eq10_signs(static: Scenario) -> None:
    c = HapIapf(bare(static), np.random.default_rng(0))
    # far away (30 m, k_a = 2): pull of 2 * (30 - 10) towards the target
    assert np.allclose(c.force(belief([0, 0], [30, 0])), [40.0, 0.0])
    # inside R_T: pushed outward
    assert c.force(belief([0, 0], [4, 0]))[0] < 0
    # on the ring: no force
    assert np.allclose(c.force(belief([0, 0], [10, 0])), [0.0, 0.0])


def test_neighbour_term_eq11_balance(static: Scenario) -> None:
    c = HapIapf(bare(static), np.random.default_rng(0))
    # The balance lies at L / (2 sin(pi/8)) = 13.07 m, beyond L = 10 m (open
    # point 2): every neighbour in range repels, whatever its distance.
    for d in (0.5, 2.0, 5.0, 7.65, 9.99):
        fy = c.force(belief([0, 0], [10, 0], neighbours=[[0, d]]))[1]
        assert fy < 0, d
    f = c.force(belief([0, 0], [10, 0], neighbours=[[0, 5]]))
    # (1/5 - 2 sin(pi/8)/10) / 5^2 * 5 = 0.02469 away from the neighbour, times h_0 = 1
    assert np.allclose(f, [0.0, -(1 / 5 - 2 * math.sin(math.pi / 8) / 10) / 5])
    # beyond L: nothing
    assert np.allclose(c.force(belief([0, 0], [10, 0], neighbours=[[0, 10.5]])), 0)
    chord = HapIapf(bare(static, neighbour_balance="chord"), np.random.default_rng(0))
    ring_chord = 2 * 10 * math.sin(math.pi / 8)
    assert np.allclose(chord.force(belief([0, 0], [10, 0], neighbours=[[0, ring_chord]])), 0)


def test_neighbour_term_saturates(static: Scenario) -> None:
    # The preset's gains: 61 x eq. (11). On the ring (7.65 m, the chord of 8 on
    # R_T = 10 m) one neighbour asks for 61 (1/7.65 - 0.0765) / 7.65 = 0.431 m/s,
    # under the cap; two at 2 m would ask for 2 x 61 (1/2 - 0.0765) / 2 = 25.8 m/s,
    # and the term is held at neighbour_force_max = 1 m/s, direction kept.
    c = HapIapf(static, np.random.default_rng(0))
    assert static.controller.hap_iapf.neighbour_force_max == 1.0
    assert static.controller.hap_iapf.neighbour_gain == 61.0
    cn = 2 * math.sin(math.pi / 8) / 10
    chord = 2 * 10 * math.sin(math.pi / 8)
    on_ring = c.force(belief([0, 0], [10, 0], neighbours=[[0, chord]]))
    assert np.allclose(on_ring, [0.0, -61 * (1 / chord - cn) / chord])
    assert math.hypot(*on_ring) == pytest.approx(0.431, abs=1e-3)
    near = c.force(belief([0, 0], [10, 0], neighbours=[[0, 2.0], [0, 2.0]]))
    assert np.allclose(near, [0.0, -1.0])
    uncapped = HapIapf(bare(static, neighbour_gain=61.0), np.random.default_rng(0))
    asked = uncapped.force(belief([0, 0], [10, 0], neighbours=[[0, 2.0], [0, 2.0]]))
    assert math.hypot(*asked) == pytest.approx(25.8, abs=0.1)  # what the cap holds back


def test_obstacle_term_eq13_and_weights_eq16(static: Scenario) -> None:
    c = HapIapf(bare(static), np.random.default_rng(0))
    # AUV on its ring (F_T = 0), obstacle 3 m away: F_O = (1/3 - 1/8) / 3^2 * 3
    f = c.force(belief([0, 0], [10, 0], obstacles=[[0, 3]]))
    k_a, k_b, k_c = c.weights(3 / 8)
    assert k_c == pytest.approx(mu(3 / 8))
    assert np.allclose(f, [0.0, -k_c * (1 / 3 - 1 / 8) / 3])
    # open point 4: unweighted, F_O at the 3 m safety distance is only 0.0694
    assert math.hypot(*f) / k_c == pytest.approx(0.0694, abs=1e-4)
    # complement reading: full attraction far from obstacles, none at the centre
    assert c.weights(1.0) == pytest.approx((2.0, 1.0, 0.0))
    assert c.weights(0.0)[0] == pytest.approx(0.0)


def test_adaptive_weight_slows_an_auv_near_an_obstacle(static: Scenario) -> None:
    """Open point 12: with the shipped saturation (1.95 m/s) the attraction
    k_a F_T asks for V_max and more in free water, but less within 6.5 m of
    an obstacle centre, so an AUV slows there as in the paper's Table 2."""
    c = HapIapf(static, np.random.default_rng(0))
    cfg = static.controller.hap_iapf
    assert (cfg.target_force_max, cfg.obstacle_gain) == (1.95, 48.0)
    free = c.force(belief([0, 0], [100, 0]))
    assert np.allclose(free, [2 * 1.95, 0.0])  # k_a = 2: 3.9 m/s, the loop clips it at V_max
    # Obstacle 5 m off the target line: c_In = 5/8, mu(5/8) = 0.4006,
    # k_a = 2 (1 - 0.4006) = 1.199, so k_a F_T = 2.338 m/s < V_max; the
    # repulsion is 0.4006 x 48 x (1/5 - 1/8) / 5^2 x 5 = 0.288 m/s away from it.
    near = c.force(belief([0, 0], [100, 0], obstacles=[[0, 5]]))
    m = mu(5 / 8)
    assert m == pytest.approx(0.4006, abs=1e-4)
    assert np.allclose(near, [2 * (1 - m) * 1.95, -m * 48 * (1 / 5 - 1 / 8) / 5])
    assert near[0] == pytest.approx(2.338, abs=1e-3) and near[0] < static.fleet.max_speed_mps
    # The edge of that zone: k_a 1.95 = V_max at c_In = 0.815, 6.5 m.
    k_a_edge = c.weights(6.52 / 8)[0]
    assert k_a_edge * 1.95 == pytest.approx(3.0, abs=0.01)


def test_literal_eq16_has_no_attraction_and_cannot_hunt(static: Scenario) -> None:
    lit = HapIapf(bare(static, weights="literal"), np.random.default_rng(0))
    assert lit.weights(1.0)[0] == pytest.approx(0.0, abs=1e-12)
    assert np.allclose(lit.force(belief([0, 0], [100, 0])), 0)
    sc = load(STATIC, ["controller.hap-iapf.weights=literal"])
    ep = ah.run(sc)
    assert not ep.metrics["completed"]
    centre = ep.record.positions.mean(axis=1)
    assert np.linalg.norm(centre[-1] - centre[0]) < 5.0  # the fleet never sets off
    assert ah.run(load(STATIC)).metrics["completed"]


def test_perturbation_when_forces_cancel(static: Scenario) -> None:
    sc = bare(static)
    sc = dataclasses.replace(sc, controller=dataclasses.replace(
        sc.controller, hap_iapf=dataclasses.replace(sc.controller.hap_iapf, perturbation=0.1)))
    c = HapIapf(sc, np.random.default_rng(0))
    f = c.force(belief([0, 0], [10, 0]))  # on the ring, nothing else: F = 0
    assert np.linalg.norm(f) == pytest.approx(0.1)
    assert abs(f[0]) < 1e-12  # perpendicular to the target line


def test_apf_eq7_eq9(static: Scenario) -> None:
    c = Apf(static, np.random.default_rng(0))
    k1, k2 = static.controller.apf.attraction_gain, static.controller.apf.obstacle_gain
    assert np.allclose(c.force(belief([0, 0], [20, 0])), [k1 * 20, 0])
    f = c.force(belief([0, 0], [0, 0], obstacles=[[4, 0]]))
    # k2 (1/4 - 1/8) (1/16) * d(rho^2)/dX = k2 * 0.125 / 16 * 2 * (-4)
    assert np.allclose(f, [-k2 * 0.125 / 16 * 8, 0])


def test_oapf_global_minimum_at_target_and_step_choice(static: Scenario) -> None:
    c = Oapf(static, np.random.default_rng(0))
    b = belief([0, 0], [1.0, 0], obstacles=[[0.5, 3.0]])
    # repulsion vanishes at the target: the potential there is zero and lowest
    xs = np.array([[1.0, 0.0], [0.0, 0.0], [2.0, 0.0], [1.0, 1.0]])
    u = c.potential(xs, b)
    assert u[0] == pytest.approx(0.0) and np.all(u[1:] > 0)
    # the step-length unit stops short rather than overshooting a target 1 m away
    v = c.force(b)
    assert np.linalg.norm(v) == pytest.approx(0.75)  # 0.25 * V_max


@settings(max_examples=200, deadline=None)
@given(pts=st.lists(st.tuples(st.floats(-20, 20), st.floats(-20, 20)), min_size=1,
                    max_size=8),
       dup=st.booleans(), on_obstacle=st.booleans())
def test_forces_finite_for_any_configuration(pts, dup: bool, on_obstacle: bool) -> None:
    sc = load(STATIC)
    pos = np.array(pts[0], float)
    neigh = np.array(pts[1:] + ([pts[0]] if dup else []), float).reshape(-1, 2)
    obst = np.array([pts[0]] if on_obstacle else [[5.0, 5.0]], float)
    for cls in (HapIapf, Apf, Oapf):
        for target in (pos, pos + 1e-12, np.array([30.0, 30.0])):
            f = cls(sc, np.random.default_rng(0)).force(belief(pos, target, neigh, obst))
            assert np.all(np.isfinite(f))


def test_safe_closing_speed_hand_value() -> None:
    # v dt + v^2 / (2 a) = gap: a = 1.5, dt = 1, gap = 4.5 -> v = 1.5 (-1 + sqrt(7))
    v = safe_closing_speed(4.5, 1.5, 1.0)
    assert v == pytest.approx(1.5 * (-1 + math.sqrt(7)))
    assert v * 1.0 + v * v / 3.0 == pytest.approx(4.5)
    assert safe_closing_speed(-1.0, 1.5, 1.0) == 0.0


def test_governor_keeps_clear_of_sensing_noise(static: Scenario) -> None:
    from auvhunt.agents.brain import Brain

    rng = np.random.default_rng(0)
    assert Brain(0, static, rng).keep_m == 3.0 + 0.5  # noise-free presets
    noisy = load(STATIC, ["world.nav_position_std_m=0.3", "world.obstacle_position_std_m=0.4"])
    assert Brain(0, noisy, rng).keep_m == pytest.approx(3.0 + 0.5 + 3 * 0.5)  # 3 x hypot


def test_governor_turns_head_on_approach_into_slide() -> None:
    vx, vy, brake = govern(3.0, 0.0, 0.0, 0.0, np.array([[5.0, 0.0]]), np.zeros((1, 2)),
                           keep_m=3.5, a_max=1.5, dt_s=1.0)
    assert vx == pytest.approx(safe_closing_speed(1.5, 1.5, 1.0))
    assert abs(vy) > 1.0  # the speed taken off goes sideways
    assert brake == (1.0, 0.0)


def test_velocity_loop_brakes_first() -> None:
    from auvhunt.agents.brain import velocity_command
    # moving at (2, 0) towards an obstacle on +x; desired (0, 3): braking comes first
    ax, ay = velocity_command(0.0, 3.0, 2.0, 0.0, 3.0, 1.5, 1.0, brake=(1.0, 0.0))
    assert ax == pytest.approx(-1.5) and ay == pytest.approx(0.0)
    ax, ay = velocity_command(0.0, 3.0, 1.0, 0.0, 3.0, 1.5, 1.0, brake=(1.0, 0.0))
    assert ax == pytest.approx(-1.0) and math.hypot(ax, ay) == pytest.approx(1.5)


def test_literal_force_as_acceleration_breaks_the_safety_distance() -> None:
    """Open point 5: read literally, the controller's force is eq. (1)'s
    acceleration (clipped at a_max). A fleet driven so runs at V_max
    through the whole path window and cannot brake in time: every run
    comes closer than the 3 m safety distance, where the shipped velocity
    loop keeps clear on the same seeds."""
    from auvhunt.agents.brain import literal_command

    assert literal_command(3.0, 4.0, 1.5) == pytest.approx((0.9, 1.2))  # |F| 5 -> a_max
    assert literal_command(0.3, 0.4, 1.5) == pytest.approx((0.3, 0.4))  # within a_max
    assert literal_command(0.0, 0.0, 1.5) == (0.0, 0.0)
    for seed in range(4):
        lit = ah.run(load(STATIC, [f"run.seed={seed}", "fleet.command_map=acceleration"]))
        ours = ah.run(load(STATIC, [f"run.seed={seed}"]))
        assert lit.metrics["min_obstacle_distance_m"] < 3.0
        assert ours.metrics["min_obstacle_distance_m"] >= 3.0
        # about 21 moves at V_max = 63 m: nothing slows it near the obstacles
        assert lit.metrics["path_length_m"] > 62.8 > ours.metrics["path_length_m"] + 1.5


def test_a_ring_the_fleet_can_hold_keeps_ring_neighbours_within_range() -> None:
    """``ring_margin``: for n = 5, R_T = 10 m, L = 10 m the paper's ring has a
    chord of 2 R_T sin(36 deg) = 11.76 m > L. With a 10 % margin the radius is
    0.9 L / (2 sin(36 deg)) = 7.655 m (chord 9 m), inside the completion band
    [5, 15] m; a fleet large enough for R_T keeps it."""
    from auvhunt.agents.controllers import ring_radius

    five = load(STATIC, {"fleet.count": 5, "controller.hap-iapf.ring_margin": 0.1})
    r = ring_radius(five, 0.1)
    assert r == pytest.approx(9.0 / (2 * math.sin(math.pi / 5)))
    assert 2 * r * math.sin(math.pi / 5) == pytest.approx(9.0) and 5.0 < r < 10.0
    assert ring_radius(five, 0.0) == 10.0   # off: the paper's R_T
    four = load(STATIC, {"fleet.count": 4})
    assert 2 * ring_radius(four, 0.1) * math.sin(math.pi / 4) <= 9.0 + 1e-9
    assert ring_radius(four, 0.9) == pytest.approx(1.1 * 0.5 * 10.0)  # the band's floor
    # 8 AUVs: the chord 7.65 m fits already; the target in each AUV's own
    # sensing range asks for R <= 0.9 L = 9 m
    assert ring_radius(load(STATIC), 0.1) == pytest.approx(9.0)
    ctl = HapIapf(five, np.random.default_rng(0))
    assert ctl.R_T == pytest.approx(r)
    # the neighbour term changes sign at the ring's chord (farther than L / (2 sin))
    assert 1 / ctl.c_n == pytest.approx(9.0)


def test_the_paper_presets_are_the_paper_method_unless_asked() -> None:
    """Every communication-aware extension is off in the paper presets, and
    ``comms_aware`` fills in only the extension keys a scenario leaves out."""
    from auvhunt.scenarios.schema import COMMS_AWARE

    for path in (STATIC, STATIC.with_name("paper_dynamic.toml")):
        hap = load(path).controller.hap_iapf
        assert (hap.comms_aware, hap.ring_margin, hap.ring_spacing_gain,
                hap.rejoin_silence_s) == (False, 0.0, 0.0, 0.0)
        assert load(path).fleet.relay_target_fix is True
    on = load(STATIC, {"controller.hap-iapf.comms_aware": True}).controller.hap_iapf
    assert {k: getattr(on, k) for k in COMMS_AWARE} == COMMS_AWARE
    off_one = load(STATIC, {"controller.hap-iapf.comms_aware": True,
                            "controller.hap-iapf.rejoin_silence_s": 0}).controller.hap_iapf
    assert off_one.rejoin_silence_s == 0.0 and off_one.ring_margin == COMMS_AWARE["ring_margin"]


@pytest.mark.process
def test_small_fleets_hunt_with_a_ring_they_can_hold() -> None:
    """Five AUVs on the paper's static world (L = R_T = 10 m): the paper's
    ring cannot be held and no run of seeds 0-9 completes; with the ring
    margin nearly all do."""
    import auvhunt as ah

    def success(margin: float) -> float:
        sc = load(STATIC, {"fleet.count": 5, "controller.hap-iapf.ring_margin": margin})
        runs = ah.monte_carlo(sc, 10, ["hap-iapf"], jobs=2, progress=False).results["hap-iapf"]
        return sum(m["completed"] for m in runs) / len(runs)
    assert success(0.0) == 0.0
    assert success(0.1) >= 0.9
