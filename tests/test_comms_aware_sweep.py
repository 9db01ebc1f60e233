"""The communication-aware extensions of HAP-IAPF, each on a hand-made case:
the sweep lanes, the regroup, the relay hold, the horizon of an old fix and
ring spacing by sonar."""

from __future__ import annotations

import math

import numpy as np
import pytest

import auvhunt as ah
from auvhunt.agents.brain import Brain
from auvhunt.agents.controllers import Belief, ring_spacing
from auvhunt.messages import Observation, TargetFix, make_packet
from auvhunt.scenarios.schema import load
from tests.comms_cases import NO_OBSTACLES, fix_packet, lossy, obs, packet
from tests.conftest import STATIC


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
