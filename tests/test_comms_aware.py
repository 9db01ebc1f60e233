"""The communication-aware extensions of HAP-IAPF, each on a hand-made case:
relayed fixes, the rejoin, ring spacing and critical links, the search
ring. The sweep, the regroup and the relay hold: tests/test_comms_aware_sweep.py."""

from __future__ import annotations

import math

import numpy as np
import pytest

import auvhunt as ah
from auvhunt.agents.brain import Brain
from auvhunt.agents.comms_aware import Rejoin
from auvhunt.agents.controllers import Belief, keep_critical_links, ring_spacing
from auvhunt.messages import TargetFix
from auvhunt.scenarios.schema import load
from tests.comms_cases import lossy, obs, packet
from tests.conftest import STATIC


@pytest.mark.parametrize("estimator", ["dead-reckoning", "kalman"])
def test_a_fix_relayed_over_two_hops_arrives_with_its_age(estimator: str) -> None:
    """AUV 0 senses the target at t = 0 s; only AUV 1 hears AUV 0 and only
    AUV 2 hears AUV 1. AUV 2 gets the fix at t = 2 s, two hops on, still
    stamped t = 0 s (age 2 s), and steers for it. Without relay it never gets it."""
    for relay, expect in ((True, 0.0), (False, None)):
        sc = load(STATIC, {"fleet.estimator": estimator, "fleet.relay_target_fix": relay})
        b0, b1, b2 = (Brain(i, sc, np.random.default_rng(i)) for i in range(3))
        fix = TargetFix(np.array([60.0, 50.0]), np.array([-0.3, -0.5]), 0.0, 0.1)
        _, [p0] = b0.step(obs(0, 0, (50, 50), fix), [])
        _, [p1] = b1.step(obs(1, 1, (45, 50)), [p0])
        if relay:
            assert (p1.target_ms, p1.target_cm) == (0, (6000, 5000))
        cmd, [p2] = b2.step(obs(2, 2, (40, 50)), [p1])
        held = b2.estimator.target_fix
        assert (None if held is None else held.t_s) == expect
        if relay:
            assert 2.0 - held.t_s == 2.0  # its age at AUV 2
            assert p2.target_ms == 0  # and AUV 2 passes it on unchanged
            tx, ty = cmd.belief[1]
            # moved on to now (t = 2 s) at the fix's velocity
            assert math.hypot(tx - 59.4, ty - 49.0) < 0.05
        else:
            assert not p1.has_target and cmd.belief[1] == [100.0, 110.0]  # the a-priori point


def test_a_silent_auv_rejoins_only_after_the_silence() -> None:
    """Heard at t = 0..3 s, then nothing: no rejoin point until t = 3 + 5 s;
    then the centre of the last reports moved on at their velocities (at most
    for the horizon); a fresh fix defers it, an old one does not."""
    rj = Rejoin(agent_id=0, silence_s=5.0, horizon_s=20.0, reached_m=5.0)
    far = (-50.0, 0.0)  # where this AUV is: far from the point
    for t in range(4):
        rj.update(float(t), [packet(1, t, (10.0 + t, 0.0), (1.0, 0.0)),
                             packet(2, t, (10.0 + t, 4.0), (1.0, 0.0))])
    for t in range(4, 8):
        rj.update(float(t), [])
        assert rj.point(float(t), None, far) is None, t
    rj.update(8.0, [])
    # reports of t = 3 s: (13, 0) and (13, 4) at 1 m/s east, 5 s on
    assert rj.point(8.0, None, far) == pytest.approx((18.0, 2.0))
    assert rj.point(8.0, 4.0, far) is None        # a 4 s old fix: hunt on
    assert rj.point(8.0, 3.0, far) == pytest.approx((18.0, 2.0))  # 5 s old: not trusted
    assert rj.point(60.0, None, far) == pytest.approx((33.0, 2.0))  # the 20 s horizon
    rj.update(61.0, [packet(2, 61.0, (40.0, 4.0), (0.0, 0.0))])
    assert rj.point(61.0, None, far) is None      # heard again
    # its own echo is not a neighbour
    lone = Rejoin(agent_id=3, silence_s=5.0, horizon_s=20.0, reached_m=5.0)
    lone.update(0.0, [packet(1, 0.0, (0.0, 0.0), (0.0, 0.0))])
    lone.update(9.0, [packet(3, 9.0, (5.0, 5.0), (0.0, 0.0))])
    assert lone.point(9.0, None, far) == pytest.approx((0.0, 0.0))


def test_a_fix_as_new_as_the_last_reports_keeps_the_auv_off_the_rejoin() -> None:
    """``rejoin_keeps_fix``: heard last at t = 3 s, silent since. At t = 10 s
    a fix taken at 3 s, or up to 5 s before (the silence), says the fleet
    heard last knew the target: no rejoin point; an older one, or none, still
    gives the predicted centre. Without the option the fix's age alone counts."""
    keep = Rejoin(agent_id=0, silence_s=5.0, horizon_s=20.0, reached_m=5.0, keeps_fix=True)
    plain = Rejoin(agent_id=0, silence_s=5.0, horizon_s=20.0, reached_m=5.0)
    far = (-50.0, 0.0)
    for t in range(4):
        for rj in (keep, plain):
            rj.update(float(t), [packet(1, t, (10.0 + t, 0.0), (1.0, 0.0))])
    centre = (20.0, 0.0)  # (13, 0) moved on 7 s at 1 m/s
    assert keep.point(10.0, 3.0, far) is None
    assert keep.point(10.0, -2.0, far) is None        # 5 s before the newest report
    assert keep.point(10.0, -2.5, far) == pytest.approx(centre)
    assert keep.point(10.0, None, far) == pytest.approx(centre)
    assert plain.point(10.0, 3.0, far) == pytest.approx(centre)  # 7 s old: not trusted
    assert keep.point(7.0, None, far) is None         # not yet silent for 5 s


def test_a_rejoin_point_reached_in_silence_is_given_up_until_someone_is_heard() -> None:
    """At the predicted centre and still alone, the prediction has run out: no
    more rejoin point (the AUV hunts its believed target) until a packet
    comes, and then the memory starts again."""
    rj = Rejoin(agent_id=0, silence_s=5.0, horizon_s=20.0, reached_m=5.0)
    rj.update(0.0, [packet(1, 0.0, (10.0, 0.0), (0.0, 0.0))])
    assert rj.point(6.0, None, (-20.0, 0.0)) == pytest.approx((10.0, 0.0))
    assert rj.point(7.0, None, (7.0, 1.0)) is None        # reached: given up
    assert rj.point(8.0, None, (-20.0, 0.0)) is None      # ... even when it drifts off
    rj.update(9.0, [packet(2, 9.0, (30.0, 0.0), (0.0, 0.0))])
    assert rj.point(15.0, None, (-20.0, 0.0)) == pytest.approx((30.0, 0.0))


def test_a_rejoining_auv_steers_for_the_rejoin_point_not_the_prior() -> None:
    sc = load(STATIC, {"controller.hap-iapf.rejoin_silence_s": 5})
    b = Brain(0, sc, np.random.default_rng(0))
    b.step(obs(0, 0, (0, 0)), [packet(1, 0.0, (0.0, -8.0), (0.0, 0.0))])
    for t in range(1, 5):
        cmd, _ = b.step(obs(0, t, (0, 0)), [])
        assert cmd.accel_mps2[1] > 0  # still for the a-priori point, north-east
    cmd, _ = b.step(obs(0, 5, (0, 0)), [])
    ax, ay = cmd.accel_mps2
    assert ay < 0 and abs(ax) < 1e-9  # due south, to where AUV 1 was last heard


def test_ring_spacing_evens_the_gaps_by_hand() -> None:
    """On a 10 m ring at bearing 0 with ring neighbours at +90 and -30 deg:
    gap ahead 90 deg, behind 30 deg, so 0.1 x (pi/2 - pi/6) / 2 x 10 =
    0.5236 m/s counter-clockwise; mirrored, the same clockwise; capped; zero
    off the ring or with the neighbours off the ring."""
    c30, s30 = math.cos(math.pi / 6), math.sin(math.pi / 6)
    on = [(0.0, 10.0), (10 * c30, -10 * s30)]
    assert ring_spacing(10.0, 0.0, on, 10.0, 0.1, 1.0) == pytest.approx(math.pi / 6)
    assert ring_spacing(10.0, 0.0, [(x, -y) for x, y in on], 10.0, 0.1, 1.0) == pytest.approx(
        -math.pi / 6)
    assert ring_spacing(10.0, 0.0, on, 10.0, 1.0, 1.0) == 1.0
    assert ring_spacing(20.0, 0.0, on, 10.0, 0.1, 1.0) == 0.0
    assert ring_spacing(10.0, 0.0, [(0.0, 30.0)], 10.0, 0.1, 1.0) == 0.0
    # a lone ring neighbour opposite: both gaps 180 deg, nothing to even
    assert ring_spacing(10.0, 0.0, [(-10.0, 0.0)], 10.0, 0.1, 1.0) == pytest.approx(0.0)


def test_only_critical_links_are_kept_by_hand() -> None:
    """L = 10 m, onset 7 m, gain 0.5 m/s. A lone neighbour 9 m east is a
    critical link: pulled east at 0.5 x (9 - 7) / (10 - 7) = 0.333 m/s. A
    second neighbour within L of both can relay: nothing. Within the onset,
    or beyond L (not a link): nothing. The pull is capped at the gain."""
    assert keep_critical_links(0, 0, [(9.0, 0.0)], 10.0, 0.5) == pytest.approx((1 / 3, 0.0))
    assert keep_critical_links(0, 0, [(9.0, 0.0), (5.0, 3.0)], 10.0, 0.5) == (0.0, 0.0)
    assert keep_critical_links(0, 0, [(6.0, 0.0), (10.5, 0.0)], 10.0, 0.5) == (0.0, 0.0)
    two = keep_critical_links(0, 0, [(10.0, 0.0), (0.0, 10.0)], 10.0, 0.5)
    assert math.hypot(*two) == pytest.approx(0.5)  # each asks 0.5: capped
    assert two[0] == pytest.approx(two[1])


def test_the_straggler_of_seed_0_at_half_loss_rejoins_and_the_fleet_captures() -> None:
    """docs/robustness.md: at 50 % loss AUV 0 of seed 0 falls out of range
    among the obstacles before the fix reaches it and rings the empty
    a-priori point. With rejoin it comes back, hears the fix and the run
    completes; every packet of the run still fits the 64-byte frame."""
    plain = ah.run(lossy(0))
    assert not plain.metrics["completed"] and plain.metrics["stragglers"] >= 1
    back = ah.run(lossy(0, rejoin_silence_s=5))
    assert back.metrics["completed"] and back.metrics["stragglers"] == 0
    every = ah.run(lossy(0, comms_aware=True))
    sizes = [s.size_bytes for t in every.record.ticks for s in t.sent]
    assert sizes and max(sizes) <= 64


def test_the_search_ring_widens_only_on_the_ring_without_a_fresh_fix() -> None:
    from auvhunt.agents.comms_aware import Search

    s = Search(speed_mps=0.5, max_m=20.0, fresh_s=5.0)
    assert s.widen(10.0, 40.0, 9.0, None) == 0.0        # not on its ring yet
    assert s.widen(12.0, 10.5, 9.0, None) == 0.0        # arrives (within 2 m): starts
    assert s.widen(16.0, 12.0, 9.0, None) == pytest.approx(2.0)   # 4 s at 0.5 m/s
    assert s.widen(200.0, 12.0, 9.0, None) == 20.0      # at most max_m
    assert s.widen(201.0, 12.0, 9.0, 198.0) == 0.0      # a 3 s old fix: hunt again
    assert s.since_s is None
    assert s.widen(210.0, 9.0, 9.0, 198.0) == 0.0       # 12 s old: starts again
    assert s.widen(214.0, 9.0, 9.0, 198.0) == pytest.approx(2.0)


def test_a_searching_auv_spirals_round_the_point() -> None:
    """The widened ring pulls outward and the search orbits counter-clockwise:
    at (19, 0) from a point at the origin, on a ring widened to 20 m, the
    force is mostly +y (the tangent)."""
    from auvhunt.agents.controllers import HapIapf

    sc = load(STATIC, {"controller.hap-iapf.search_speed_mps": 0.5,
                       "controller.hap-iapf.target_feedforward": False})
    c = HapIapf(sc, np.random.default_rng(0))
    b = Belief(0.0, np.array([19.0, 0.0]), np.zeros(2), np.zeros(2), np.zeros(2), [],
               np.zeros((0, 2)), None, 10.0)
    fx, fy = c.force(b)
    assert fy == pytest.approx(sc.controller.hap_iapf.neighbour_force_max)
    assert fx > 0  # radius 20 > 19: the ring pulls it out
    plain = c.force(Belief(0.0, np.array([19.0, 0.0]), np.zeros(2), np.zeros(2),
                           np.zeros(2), [], np.zeros((0, 2))))
    assert plain[1] == pytest.approx(0.0) and plain[0] < 0  # the hunting ring pulls in


