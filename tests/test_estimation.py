"""Estimators against hand-made trajectories, and Kalman against 'last' on one run."""

from __future__ import annotations

import numpy as np
import pytest

from agents.estimation import Kalman, LastValue
from agents.messages import Observation, make_packet
from scenarios.runtime import run_episode
from scenarios.schema import load
from tests.conftest import STATIC


def _obs(t: float) -> Observation:
    return Observation(0, int(t), t, np.zeros(2), np.zeros(2), np.zeros((0, 2)),
                       np.zeros((0, 2)), None)


def _report(t: float, v=(2.0, 1.0), p0=(10.0, 20.0), seq: int = 0):
    pos = np.array(p0) + np.array(v) * t
    return make_packet(1, seq, t, pos, np.array(v, dtype=float), None)


def test_straight_neighbour_converges() -> None:
    est = Kalman(0, load(STATIC))
    for k in range(10):
        est.update(_obs(float(k)), [_report(float(k), seq=k)])
    truth = np.array([10.0, 20.0]) + np.array([2.0, 1.0]) * 9.5
    assert np.linalg.norm(est.neighbours_m(9.5)[0] - truth) < 0.02


def test_late_packet_is_compensated() -> None:
    sc = load(STATIC, ["fleet.neighbour_timeout_s=10"])
    k, last = Kalman(0, sc), LastValue(0, sc)
    for e in (k, last):
        e.update(_obs(0.0), [_report(0.0)])
        e.update(_obs(8.0), [_report(5.0, seq=1)])  # sent at 5, heard at 8
    truth = np.array([10.0, 20.0]) + np.array([2.0, 1.0]) * 8.0
    assert np.linalg.norm(k.neighbours_m(8.0)[0] - truth) < 0.05
    assert np.linalg.norm(last.neighbours_m(8.0)[0] - truth) == pytest.approx(
        np.hypot(6.0, 3.0), abs=0.02)  # as received: 3 s behind


def test_old_packet_after_new_does_not_drag_back() -> None:
    est = Kalman(0, load(STATIC, ["fleet.neighbour_timeout_s=10"]))
    est.update(_obs(10.0), [_report(10.0, seq=10)])
    before = est.neighbours_m(10.0)[0].copy()
    est.update(_obs(10.0), [_report(7.0, seq=7, p0=(-50.0, -50.0))])  # old and wrong
    assert np.allclose(est.neighbours_m(10.0)[0], before)
    assert est.refused == 1


def test_stale_track_is_dropped() -> None:
    est = Kalman(0, load(STATIC))  # timeout 2 s
    est.update(_obs(0.0), [_report(0.0)])
    est.update(_obs(1.5), [])
    assert est.neighbour_ids() == [1]
    est.update(_obs(3.0), [])
    assert est.neighbour_ids() == []


def test_target_track_starts_at_prior_and_fuses_fixes() -> None:
    from agents.messages import TargetFix
    sc = load(STATIC)
    est = Kalman(0, sc)
    assert np.allclose(est.target(0.0)[0], sc.target.start_m)
    fix = TargetFix(np.array([90.0, 95.0]), np.array([1.0, 0.0]), 4.0, 0.05)
    p = make_packet(1, 0, 5.0, np.zeros(2), np.zeros(2), fix)
    est.update(_obs(5.0), [p])
    assert np.linalg.norm(est.target(5.0)[0] - [91.0, 95.0]) < 0.2
    est.update(_obs(6.0), [make_packet(2, 0, 6.0, np.zeros(2), np.zeros(2), fix)])
    assert est.target_fix is not None and est.target_fix.t_s == 4.0  # fused once


def test_kalman_beats_last_on_the_same_packets() -> None:
    sc = load(STATIC, ["fleet.estimator=kalman", "channel.loss_probability=0.3",
                       "channel.mac=every_tick"])
    m = run_episode(sc, shadows=("last",)).metrics
    k = m["estimation"]["neighbour_rmse_m"]
    last = m["estimation_shadow"]["last"]["neighbour_rmse_m"]
    assert m["channel"]["lost_impairment"] > 0
    assert k <= 0.7 * last, (k, last)
