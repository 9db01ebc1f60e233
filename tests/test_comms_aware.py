"""The communication-aware extensions of HAP-IAPF, each on a hand-made case."""

from __future__ import annotations

import math

import numpy as np
import pytest

import auvhunt as ah
from auvhunt.agents.brain import Brain
from auvhunt.agents.comms_aware import Rejoin
from auvhunt.agents.controllers import Belief, keep_critical_links, ring_spacing
from auvhunt.messages import Observation, Packet, TargetFix, make_packet
from auvhunt.scenarios.schema import Scenario, load
from tests.conftest import STATIC

NO_OBSTACLES = np.zeros((0, 2))


def obs(agent: int, tick: int, pos: tuple[float, float],
        target: TargetFix | None = None) -> Observation:
    return Observation(agent, tick, float(tick), np.array(pos, float), np.zeros(2),
                       NO_OBSTACLES, NO_OBSTACLES, target)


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


def packet(sender: int, t_s: float, pos: tuple[float, float],
           vel: tuple[float, float]) -> Packet:
    return make_packet(sender, int(t_s), t_s, np.array(pos, float), np.array(vel, float), None)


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


def lossy(seed: int, **hap: object) -> Scenario:
    return load(STATIC, {"run.seed": seed, "channel.loss_probability": 0.5,
                         "fleet.estimator": "kalman",
                         **{f"controller.hap-iapf.{k}": v for k, v in hap.items()}})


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
    from auvhunt.agents.controllers import Belief, HapIapf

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


def test_the_sweep_lanes_against_hand_values() -> None:
    """The paper's 4 x 2 grid round the origin (4 m), the a-priori point at
    (100, 0): the line runs along +x; the first row (y = -2) takes the four
    lanes below it, in id order, the second the four above. At 5 m apart,
    AUV 0's lane is y = -17.5 and AUV 7's y = +17.5. Each steers for the
    point 4 m ahead of the line: at 2 m/s the line is at least 20 m on at
    t = 10 s, or where the slowest of the AUV and its believed neighbours
    is when that is farther; the sweep ends, for good, with a fix or once
    the line is 30 m past the point."""
    from auvhunt.agents.comms_aware import Sweep

    grid = [[x, y] for y in (-2.0, 2.0) for x in (-6.0, -2.0, 2.0, 6.0)]
    lanes = [Sweep(j, grid, (100.0, 0.0), 5.0, 2.0, 30.0) for j in range(8)]
    assert [s.point(10.0, False, [(5.0, 0.0)]) for s in lanes] == [
        pytest.approx((24.0, -17.5 + 5.0 * j)) for j in range(8)]
    s0 = lanes[0]
    # ahead of the schedule: it waits for its slowest neighbour ...
    assert s0.point(10.0, False, [(40.0, -17.0), (30.0, -12.0), (35.0, 0.0)]) == (
        pytest.approx((34.0, -17.5)))
    # ... and, hearing nobody, goes on from where it is
    assert s0.point(10.0, False, [(40.0, -17.0)]) == pytest.approx((44.0, -17.5))
    assert s0.point(64.9, False, [(0.0, 0.0)]) == pytest.approx((133.8, -17.5))
    assert s0.point(65.0, False, [(0.0, 0.0)]) is None  # the line 30 m past the point
    assert s0.point(1.0, False, [(0.0, 0.0)]) is None   # and for good
    s7 = lanes[7]
    assert s7.point(10.0, True, [(0.0, 0.0)]) is None    # a fix: hunt
    assert s7.point(11.0, False, [(0.0, 0.0)]) is None   # for good
    # turned: the point at (0, 100) puts the line along +y, the lanes across x
    # (ranked by -x: AUV 3, at x = 6 in the first row, takes the first lane)
    turned = Sweep(3, grid, (0.0, 100.0), 5.0, 2.0, 30.0)
    assert turned.point(10.0, False, [(17.5, 20.0)]) == pytest.approx((17.5, 24.0))


def test_a_sweeping_auv_steers_down_its_lane_until_a_fix_comes() -> None:
    """With the sweep on, AUV 0 of the paper's static world (no fix yet)
    pulls towards its lane, not the a-priori point; a relayed fix makes it
    steer for the target at once."""
    sc = load(STATIC, {"controller.hap-iapf.sweep_spacing_m": 5.0})
    b = Brain(0, sc, np.random.default_rng(0))
    assert b.sweep is not None
    lane = b.sweep.point(0.0, False, [(0.0, 0.0)])
    cmd, _ = b.step(obs(0, 0, (0.0, 0.0)), [])
    assert lane is not None and cmd.belief[1] == [100.0, 110.0]  # the record keeps the belief
    ax, ay = cmd.accel_mps2
    lx, ly = lane
    assert ax * lx + ay * ly > 0.99 * math.hypot(ax, ay) * math.hypot(lx, ly)
    # Across the line to (100, 110), the grid's AUV 0 (-6, -2) is seventh of
    # eight (3.1 m to the left; AUVs 3, 7, 2, 6, 1, 5 lie to its right), so
    # its lane is (6 - 3.5) x 5 = 12.5 m to the left of the line.
    ux, uy = 100 / math.hypot(100, 110), 110 / math.hypot(100, 110)
    assert -lx * uy + ly * ux == pytest.approx(12.5)
    assert lx * ux + ly * uy == pytest.approx(4.0)  # 4 m ahead of the line at t = 0
    fix = TargetFix(np.array([0.0, -30.0]), np.zeros(2), 1.0, 0.1)
    heard = make_packet(1, 0, 1.0, np.array([0.0, -5.0]), np.zeros(2), fix)
    cmd, _ = b.step(obs(0, 1, (0.0, 0.0)), [heard])
    assert b.sweep.done and cmd.belief[1] == pytest.approx([0.0, -30.0])
    assert cmd.accel_mps2[1] < 0  # towards the target, away from the lane ahead


def test_a_sweeping_auv_waits_for_the_slowest_neighbour_it_believes_in() -> None:
    """At t = 1 s (schedule 2.4 m) AUV 0 is already 30 m along the line; it
    hears AUV 1 only 10 m along, so its line is there and its lane point 4 m
    ahead of that, behind itself: it brakes. Alone, it would go on."""
    sc = load(STATIC, {"controller.hap-iapf.sweep_spacing_m": 4.0})
    ux, uy = 100 / math.hypot(100, 110), 110 / math.hypot(100, 110)
    for heard, ahead in (([packet(1, 1.0, (10 * ux, 10 * uy), (0.0, 0.0))], False),
                         ([], True)):
        b = Brain(0, sc, np.random.default_rng(0))
        assert b.sweep is not None
        me = (b.sweep.ox + 30 * ux, b.sweep.oy + 30 * uy)  # on its lane, at rest
        o = Observation(0, 1, 1.0, np.array(me), np.zeros(2), NO_OBSTACLES, NO_OBSTACLES, None)
        cmd, _ = b.step(o, heard)
        ax, ay = cmd.accel_mps2
        assert (ax * ux + ay * uy > 0) is ahead


def test_no_sweep_when_the_a_priori_point_is_the_grids_centre() -> None:
    from auvhunt.agents.comms_aware import Sweep

    assert Sweep(0, [[0.0, 0.0], [4.0, 0.0]], (2.0, 0.0), 4.0, 2.0, 30.0).point(
        0.0, False, [(0.0, 0.0)]) is None


def test_comms_aware_sweeps_and_the_paper_method_does_not() -> None:
    """comms_aware puts the sweep on (4 m lanes, the regroup, a 4 s relay
    hold); the paper presets keep them off."""
    off = load(STATIC).controller.hap_iapf
    assert (off.sweep_spacing_m, off.sweep_regroup, off.sweep_relay_s) == (0.0, False, 0.0)
    on = load(STATIC, {"controller.hap-iapf.comms_aware": True}).controller.hap_iapf
    assert (on.sweep_spacing_m, on.sweep_regroup, on.sweep_relay_s) == (4.0, True, 4.0)
    b = Brain(0, load(STATIC), np.random.default_rng(0))
    assert b.sweep is None and b.relay is None
    # the hold keeps a lane: without the sweep there is none to keep
    alone = load(STATIC, {"controller.hap-iapf.sweep_relay_s": 4.0})
    assert Brain(0, alone, np.random.default_rng(0)).relay is None


def test_the_regroup_keeps_the_lines_centre_after_the_silence() -> None:
    """The grid and lanes of the hand-value test, the regroup after 5 s:
    heard at t = 2 s, AUV 0 keeps its lane (y = -17.5) at t = 6 s and
    steers for the point ahead of the line's centre (y = 0) from t = 7 s;
    with a fix, or with the regroup off, it never does."""
    from auvhunt.agents.comms_aware import Sweep

    grid = [[x, y] for y in (-2.0, 2.0) for x in (-6.0, -2.0, 2.0, 6.0)]
    s = Sweep(0, grid, (100.0, 0.0), 5.0, 2.0, 30.0, regroup_s=5.0)
    s.heard(2.0, [packet(1, 2.0, (5.0, -12.5), (2.0, 0.0))])
    s.heard(3.0, [packet(0, 3.0, (6.0, -17.5), (2.0, 0.0))])  # its own: not a neighbour
    assert not s.regrouping(6.0, False)
    assert s.point(6.0, False, [(0.0, -17.5)], s.regrouping(6.0, False)) == (
        pytest.approx((16.0, -17.5)))
    assert s.regrouping(7.0, False) and not s.regrouping(7.0, True)
    assert s.point(7.0, False, [(0.0, -17.5)], True) == pytest.approx((18.0, 0.0))
    off = Sweep(0, grid, (100.0, 0.0), 5.0, 2.0, 30.0)
    off.heard(2.0, [packet(1, 2.0, (5.0, -12.5), (2.0, 0.0))])
    assert not off.regrouping(60.0, False)


def fix_packet(sender: int, t_s: float, pos: tuple[float, float], fixed: bool) -> Packet:
    fix = TargetFix(np.array([0.0, -30.0]), np.zeros(2), t_s, 0.1) if fixed else None
    return make_packet(sender, int(t_s), t_s, np.array(pos, float), np.zeros(2), fix)


def test_the_relay_hold_by_hand() -> None:
    """AUV 0 at (5, 0) heard AUV 1 at (10, 0) without a fix (sent at t = 1 s)
    and got its own fix, relayed, at t = 2 s. It holds while it is AUV 1's
    nearest believed neighbour (AUV 2 at (20, 0) is 10 m from AUV 1; at
    (12, 0), 2 m, AUV 2 is the nearer and AUV 0 goes), while that packet is
    at most 3 s old, for at most 4 s after its fix came, and never when it
    senses the target itself; a packet of AUV 1 with a fix ends it."""
    from auvhunt.agents.comms_aware import Relay

    r = Relay(0, 4.0)
    rows = [(1, 10.0, 0.0), (2, 20.0, 0.0)]
    assert r.update(1.0, [fix_packet(1, 1.0, (10.0, 0.0), False)], False)
    assert not r.holds(1.0, False, (5.0, 0.0), rows)  # no fix of its own yet
    r.update(2.0, [], True)
    assert r.fix_since_s == 2.0
    assert r.holds(2.0, False, (5.0, 0.0), rows)
    assert not r.holds(2.0, False, (5.0, 0.0), [(1, 10.0, 0.0), (2, 12.0, 0.0)])
    assert not r.holds(2.0, True, (5.0, 0.0), rows)  # it senses the target: hunt
    assert r.holds(4.0, False, (5.0, 0.0), rows)
    assert not r.holds(4.5, False, (5.0, 0.0), rows)  # sent 3.5 s ago
    r.update(5.0, [fix_packet(1, 5.0, (10.0, 0.0), False)], True)
    assert r.holds(5.0, False, (5.0, 0.0), rows)
    assert not r.update(6.0, [], True) and not r.holds(6.0, False, (5.0, 0.0), rows)
    fresh = Relay(0, 4.0)
    fresh.update(1.0, [fix_packet(1, 1.0, (10.0, 0.0), False)], True)
    fresh.update(2.0, [fix_packet(1, 2.0, (10.0, 0.0), True)], True)  # it has one now
    assert not fresh.holds(2.0, False, (5.0, 0.0), rows)
    old = Relay(0, 4.0)  # packets out of order: the newest sent one counts
    old.update(1.0, [fix_packet(1, 2.0, (10.0, 0.0), True)], True)
    old.update(2.0, [fix_packet(1, 1.0, (10.0, 0.0), False)], True)
    assert not old.holds(2.0, False, (5.0, 0.0), rows)


def test_a_relayed_fix_holds_the_lane_for_a_neighbour_without_one() -> None:
    """AUV 0 of the paper's static world sweeps (4 m lanes); at t = 0 s it
    hears AUV 4, 3 m away, without a fix, at t = 1 s AUV 1 relays a fix of
    the target at (0, -30). With the hold on, AUV 0 keeps pulling along its
    lane, towards the a-priori side; without it, it turns for the target."""
    ux, uy = 100 / math.hypot(100, 110), 110 / math.hypot(100, 110)
    for hold_s, along_lane in ((4.0, True), (0.0, False)):
        sc = load(STATIC, {"controller.hap-iapf.sweep_spacing_m": 4.0,
                           "controller.hap-iapf.sweep_relay_s": hold_s})
        b = Brain(0, sc, np.random.default_rng(0))
        b.step(obs(0, 0, (0.0, 0.0)), [fix_packet(4, 0.0, (-3.0, 0.0), False)])
        cmd, _ = b.step(obs(0, 1, (0.0, 0.0)), [fix_packet(1, 1.0, (0.0, -5.0), True)])
        assert cmd.belief[1] == pytest.approx([0.0, -30.0])  # it believes the fix either way
        ax, ay = cmd.accel_mps2
        assert (ax * ux + ay * uy > 0) is along_lane
        assert (ay < 0) is not along_lane


@pytest.mark.parametrize("estimator", ["dead-reckoning", "kalman"])
def test_an_old_fix_is_moved_on_no_further_than_the_horizon(estimator: str) -> None:
    """A fix of the target at (60, 50) moving at (-0.3, -0.5) m/s, sensed at
    t = 0 s: 20 s later, with no newer fix, a 10 s horizon believes it where
    the fix put it at t = 10 s (dead reckoning: (57, 45), not (54, 40)); a
    fix younger than the horizon is moved on to now as before."""
    fix = TargetFix(np.array([60.0, 50.0]), np.array([-0.3, -0.5]), 0.0, 0.1)

    def belief(horizon_s: float, t: int) -> list[float]:
        sc = load(STATIC, {"fleet.estimator": estimator,
                           "controller.hap-iapf.fix_horizon_s": horizon_s})
        b = Brain(0, sc, np.random.default_rng(0))
        b.step(obs(0, 0, (0.0, 0.0), fix), [])
        cmd, _ = b.step(obs(0, t, (0.0, 0.0)), [])
        return cmd.belief[1]

    assert belief(10.0, 20) == pytest.approx(belief(0.0, 10))
    assert belief(10.0, 8) == pytest.approx(belief(0.0, 8))
    assert belief(10.0, 20) != pytest.approx(belief(0.0, 20))
    if estimator == "dead-reckoning":
        assert belief(10.0, 20) == pytest.approx([57.0, 45.0])
        assert belief(0.0, 20) == pytest.approx([54.0, 40.0])
    assert load(STATIC).controller.hap_iapf.fix_horizon_s == 0.0  # the paper's prediction
    on = load(STATIC, {"controller.hap-iapf.comms_aware": True})
    assert on.controller.hap_iapf.fix_horizon_s == 10.0


def test_comms_aware_spaces_the_ring_by_sonar_and_keeps_a_fix_over_the_rejoin() -> None:
    """Both are off in the paper presets and on under comms_aware; seed 0 of
    the paper's static world at 50 % loss is the case the fix rule is for:
    AUV 4, silent from t = 66 s with a fix of t = 63 s relayed by AUV 0,
    would chase AUV 0's last (north-east, sweeping) velocity 20 s on, some
    60 m from the target, and the run would end uncaptured."""
    off = load(STATIC).controller.hap_iapf
    assert (off.ring_spacing_sonar, off.rejoin_keeps_fix) == (False, False)
    on = load(STATIC, {"controller.hap-iapf.comms_aware": True}).controller.hap_iapf
    assert (on.ring_spacing_sonar, on.rejoin_keeps_fix) == (True, True)
    assert Brain(0, lossy(0, comms_aware=True), np.random.default_rng(0)).rejoin.keeps_fix
    assert ah.run(lossy(0, comms_aware=True)).metrics["completed"]
    ghost = ah.run(lossy(0, comms_aware=True, rejoin_keeps_fix=False))
    assert not ghost.metrics["completed"]


def test_the_regroup_takes_over_from_the_rejoin_while_the_line_sweeps() -> None:
    """AUV 0 of the paper's static world on its lane, 20 m along the line to
    (100, 110); it heard AUV 1 at t = 1 s, 10 m along and 12 m to the right,
    then nothing. At t = 7 s it has been silent for 6 s: the rejoin alone
    steers it back towards where AUV 1 was heard (behind it along the
    line); with the regroup it steers for the point ahead of the line's
    centre (ahead, and to the right, towards the centre)."""
    ux, uy = 100 / math.hypot(100, 110), 110 / math.hypot(100, 110)
    vx, vy = -uy, ux  # to the left of the line
    for regroup, ahead in ((True, True), (False, False)):
        sc = load(STATIC, {"controller.hap-iapf.sweep_spacing_m": 4.0,
                           "controller.hap-iapf.rejoin_silence_s": 5.0,
                           "controller.hap-iapf.sweep_regroup": regroup})
        b = Brain(0, sc, np.random.default_rng(0))
        assert b.sweep is not None
        lane = b.sweep.ox * vx + b.sweep.oy * vy  # AUV 0's lane, left of the line
        me = (lane * vx + 20 * ux, lane * vy + 20 * uy)
        heard = packet(1, 1.0, ((lane - 12) * vx + 10 * ux, (lane - 12) * vy + 10 * uy),
                       (0.0, 0.0))
        b.step(obs(0, 1, me), [heard])
        cmd, _ = b.step(obs(0, 7, me), [])
        ax, ay = cmd.accel_mps2
        assert (ax * ux + ay * uy > 0) is ahead
        assert ax * vx + ay * vy < 0  # to the right either way: the centre, or AUV 1


def test_no_relay_hold_without_a_line_to_hold() -> None:
    """With the a-priori point on the start grid's centre there are no lanes,
    so there is none to hold either."""
    centre = {"controller.hap-iapf.sweep_spacing_m": 4.0,
              "controller.hap-iapf.sweep_relay_s": 4.0, "target.start_m": [0.0, 0.0]}
    b = Brain(0, load(STATIC, centre), np.random.default_rng(0))
    assert b.sweep is not None and b.sweep.done and b.relay is None


def test_ring_spacing_by_sonar_reads_the_hulls_the_sonar_senses() -> None:
    """With ring_spacing_sonar, the ring spacing takes its ring neighbours
    from the sonar's hull-sized contacts (an obstacle's larger radius is
    left out), not from the believed neighbours; with no hull in range, or
    the option off, from the believed ones. The term it adds is the hand
    value of ring_spacing along the ring's tangent."""
    from auvhunt.agents.controllers import HapIapf
    from auvhunt.messages import Contacts

    keys = {"controller.hap-iapf.ring_spacing_gain": 0.1, "fleet.safety_barrier": True}
    sc = load(STATIC, {**keys, "controller.hap-iapf.ring_spacing_sonar": True})
    rb = sc.fleet.body_radius_m
    b = Brain(0, sc, np.random.default_rng(0))
    o = Observation(0, 5, 5.0, np.array([110.0, 110.0]), np.zeros(2), NO_OBSTACLES,
                    NO_OBSTACLES, None,
                    Contacts([(100.0, 120.0, 0.0, 0.0, rb), (105.0, 104.0, 0.0, 0.0, 2.0)]))
    assert b.sonar_hulls(o) == [(100.0, 120.0)]
    assert b.sonar_hulls(Observation(0, 5, 5.0, np.array([110.0, 110.0]), np.zeros(2),
                                     NO_OBSTACLES, NO_OBSTACLES, None, Contacts([]))) is None
    assert Brain(0, load(STATIC, keys), np.random.default_rng(0)).sonar_hulls(o) is None
    # the target at (100, 110), the AUV 1 m outside its ring at bearing 0
    # (pulled in, so no local-minimum step aside), one hull at +90 deg
    ctl = HapIapf(sc, np.random.default_rng(0))
    ring = ctl.R_T

    def force(peers: list[tuple[float, float]] | None) -> tuple[float, float]:
        return ctl.force(Belief(5.0, np.array([101.0 + ring, 110.0]), np.zeros(2),
                                np.array([100.0, 110.0]), np.zeros(2), [], NO_OBSTACLES,
                                ring_peers_m=peers))

    (fx, fy), (gx, gy) = force([(100.0, 110.0 + ring)]), force(None)
    vt = ring_spacing(ring + 1.0, 0.0, [(0.0, ring)], ring, 0.1,
                      sc.controller.hap_iapf.neighbour_force_max)
    assert vt < 0.0  # the gap behind (270 deg) is the wider: clockwise
    assert (fx - gx, fy - gy) == pytest.approx((0.0, vt))  # along the tangent, -y here
