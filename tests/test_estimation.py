"""Estimators against hand-made trajectories, and Kalman against 'last' on one run."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from auvhunt.agents.estimation import LastValue, estimator_class
from auvhunt.agents.kalman import Kalman
from auvhunt.engine import run_episode
from auvhunt.messages import Observation, make_packet
from auvhunt.scenarios.schema import load
from auvhunt.studies.metrics import run_metrics
from tests.conftest import ROOT, STATIC


def _obs(t: float) -> Observation:
    return Observation(0, int(t), t, np.zeros(2), np.zeros(2), np.zeros((0, 2)),
                       np.zeros((0, 2)), None)


def _positions(est, t: float) -> np.ndarray:
    """(k, 2) believed neighbour positions at t, in id order."""
    return np.array([r[1:] for r in est.neighbours(t)]).reshape(-1, 2)


def _ids(est) -> list[int]:
    return [r[0] for r in est.neighbours(0.0)]


def _report(t: float, v=(2.0, 1.0), p0=(10.0, 20.0), seq: int = 0):
    pos = np.array(p0) + np.array(v) * t
    return make_packet(1, seq, t, pos, np.array(v, dtype=float), None)


def test_straight_neighbour_converges() -> None:
    est = Kalman(0, load(STATIC))
    for k in range(10):
        est.update(_obs(float(k)), [_report(float(k), seq=k)])
    truth = np.array([10.0, 20.0]) + np.array([2.0, 1.0]) * 9.5
    assert np.linalg.norm(_positions(est, 9.5)[0] - truth) < 0.02


def test_late_packet_is_compensated() -> None:
    sc = load(STATIC, ["fleet.neighbour_timeout_s=10"])
    k, last = Kalman(0, sc), LastValue(0, sc)
    for e in (k, last):
        e.update(_obs(0.0), [_report(0.0)])
        e.update(_obs(8.0), [_report(5.0, seq=1)])  # sent at 5, heard at 8
    truth = np.array([10.0, 20.0]) + np.array([2.0, 1.0]) * 8.0
    assert np.linalg.norm(_positions(k, 8.0)[0] - truth) < 0.05
    assert np.linalg.norm(_positions(last, 8.0)[0] - truth) == pytest.approx(
        np.hypot(6.0, 3.0), abs=0.02)  # as received: 3 s behind


def test_old_packet_after_new_does_not_drag_back() -> None:
    est = Kalman(0, load(STATIC, ["fleet.neighbour_timeout_s=10"]))
    est.update(_obs(10.0), [_report(10.0, seq=10)])
    before = _positions(est, 10.0)[0].copy()
    est.update(_obs(10.0), [_report(7.0, seq=7, p0=(-50.0, -50.0))])  # old and wrong
    assert np.allclose(_positions(est, 10.0)[0], before)
    assert est.refused == 1


def test_stale_track_is_dropped() -> None:
    est = Kalman(0, load(STATIC))  # timeout 2 s
    est.update(_obs(0.0), [_report(0.0)])
    est.update(_obs(1.5), [])
    assert _ids(est) == [1]
    est.update(_obs(3.0), [])
    assert _ids(est) == []


def test_target_track_starts_at_prior_and_fuses_fixes() -> None:
    from auvhunt.messages import TargetFix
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
    result = run_episode(sc, shadows=("last",))
    m = run_metrics(sc, result)
    k = m["estimation"]["neighbour_rmse_m"]
    last = result.shadow["last"]["neighbour_rmse_m"]
    assert m["channel"]["lost_impairment"] > 0
    assert k <= 0.7 * last, (k, last)


def test_track_equals_four_state_filter() -> None:
    """The (2, 2)-state track with one shared covariance is exactly the usual
    4-state [x, vx, y, vy] filter, on irregular report times."""
    from filterpy.common import Q_continuous_white_noise
    from filterpy.kalman import KalmanFilter

    from auvhunt.agents.kalman import Track

    rng = np.random.default_rng(7)
    r_diag, var = (0.04, 0.01), 0.3 ** 2
    track = Track((1.0, -2.0), (0.5, 0.2), (4.0, 9.0), 0.0, 0.3)
    ref = KalmanFilter(dim_x=4, dim_z=4)
    ref.x = np.array([1.0, 0.5, -2.0, 0.2])
    ref.P = np.diag([4.0, 9.0, 4.0, 9.0])
    ref.H = np.eye(4)
    t = 0.0
    for _ in range(40):
        t += float(rng.choice([0.8, 1.0, 6.4, 2.3]))
        pos, vel = rng.normal(size=2) * 5, rng.normal(size=2)
        assert track.update(np.array([pos, vel]), np.diag(r_diag), t)
        dt = t - (ref.t if hasattr(ref, "t") else 0.0)
        ref.t = t
        f = np.array([[1.0, dt, 0, 0], [0, 1, 0, 0], [0, 0, 1, dt], [0, 0, 0, 1]])
        ref.predict(F=f, Q=Q_continuous_white_noise(dim=2, dt=dt, spectral_density=var,
                                                      block_size=2))
        ref.update(np.array([pos[0], vel[0], pos[1], vel[1]]), R=np.diag(r_diag * 2))
        assert np.allclose(track.position_at(t), ref.x[[0, 2]], atol=1e-9)
        assert np.allclose(track.velocity, ref.x[[1, 3]], atol=1e-9)
        assert np.allclose(track.P, ref.P[:2, :2], atol=1e-9)
        assert np.allclose(ref.P[:2, 2:], 0.0) and np.allclose(ref.P[2:, 2:], ref.P[:2, :2])


def test_track_equals_filterpy_bit_for_bit() -> None:
    """A track steps its state with filterpy's operations and takes the
    covariance and gain of each step from filterpy: it equals a filterpy
    KalmanFilter fed the same reports to the last bit, over repeated steps
    (found in the memo), a zero step, refused old reports, a long gap and two
    tracks sharing the memo."""
    from filterpy.kalman import KalmanFilter

    from auvhunt.agents.kalman import _H, Track, _covariance_step, _inv2, _transition_and_noise

    rng = np.random.default_rng(3)
    r_a, r_b = np.diag([1e-4, 4e-4]), np.diag([0.25, 0.01])
    tracks = [Track((1.0, -2.0), (0.5, 0.2), (1e-4, 4e-4), 0.0, 0.3),
              Track((5.0, 5.0), (0.0, 1.0), (1e-4, 4e-4), 0.0, 0.3)]
    refs = []
    for tr in tracks:
        ref = KalmanFilter(dim_x=2, dim_z=2)
        ref.x, ref.P, ref.inv = tr.x.copy(), tr.P.copy(), _inv2
        ref.t = 0.0
        refs.append(ref)
    hits = _covariance_step.cache_info().hits
    t = 0.0
    for n in range(120):
        t += float(rng.choice([0.0, 0.8, 0.8, 6.4, 0.3, 19.2]))
        for tr, ref in zip(tracks, refs, strict=True):
            z = np.array([rng.normal(size=2) * 5, rng.normal(size=2)])
            r = r_a if n % 3 else r_b
            when = t - 1.0 if n % 17 == 5 else t  # now and then a report older than the track
            fused = tr.update(z, r, when)
            assert fused == (when >= ref.t - 1e-9)
            if not fused:
                continue
            if when - ref.t > 0:
                ref.F, ref.Q = _transition_and_noise(round(when - ref.t, 9), tr.var)
                ref.predict()
                ref.t = when
            ref.R = r
            ref.update(z, H=_H)
            assert tr.x.tobytes() == ref.x.tobytes() and tr.P.tobytes() == ref.P.tobytes()
    assert _covariance_step.cache_info().hits - hits > 100  # the memo served most steps
    assert tr.P.flags.writeable is False  # a shared covariance cannot be written into


def test_every_built_in_estimator_resolves() -> None:
    from auvhunt.scenarios.registry import REGISTRY

    for name in REGISTRY.names("estimator", builtin_only=True):
        est = estimator_class(name)(0, load(STATIC, [f"fleet.estimator={name}"]))
        assert est.neighbours(0.0) == [] and isinstance(est, LastValue)
    assert estimator_class("kalman") is Kalman


@pytest.mark.process
def test_nodes_of_a_fleet_without_kalman_do_not_import_filterpy() -> None:
    """filterpy imports scipy.stats (0.6 s per process): a fleet that does not
    filter must not pay it in each of its n + 2 processes."""
    code = ("import sys, auvhunt.fleet.world_node, auvhunt.fleet.channel_node, "
            "auvhunt.fleet.agent_node, auvhunt.fleet.recorder_node, auvhunt.fleet.launcher; "
            "from auvhunt.agents.brain import Brain; from auvhunt.scenarios import load; "
            f"import numpy as np; Brain(0, load({str(STATIC)!r}), np.random.default_rng(0)); "
            "print('filterpy' in sys.modules, 'scipy' in sys.modules)")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       timeout=60, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == ["False", "False"]
