"""filterpy Kalman tracks of the neighbours and the target (``fleet.estimator
= "kalman"``): a constant-velocity model, fused at each report's own time and
predicted to now. docs/robustness.md has the measurements behind the choices.
"""

from __future__ import annotations

import functools

import numpy as np
from filterpy.common import Q_continuous_white_noise
from filterpy.kalman import KalmanFilter

from auvhunt.agents.estimation import LastValue, fix_of
from auvhunt.messages import Observation, Packet, TargetFix
from auvhunt.scenarios.schema import Scenario


@functools.lru_cache(maxsize=4096)
def _transition_and_noise(dt: float, var: float) -> tuple[np.ndarray, np.ndarray]:
    """F and Q of one axis over ``dt`` (read-only). Memoised: the steps repeat
    (ticks, TDMA frames, across AUVs and runs), and building Q costs more
    than a filter update.

    Q is the continuous white-noise acceleration model (full rank). The
    piecewise-constant one (Q_discrete_white_noise) is rank one: over a long
    gap it forbids any manoeuvre but one constant acceleration, and the filter
    then half-ignores a report of a turn (on a 6.4 s TDMA frame it tracked
    worse than plain dead reckoning; docs/robustness.md).
    """
    f = np.array([[1.0, dt], [0.0, 1.0]])
    q = Q_continuous_white_noise(dim=2, dt=dt, spectral_density=var)
    f.setflags(write=False)
    q.setflags(write=False)
    return f, q


_H = np.eye(2)  # the measurement is the whole state
_H.setflags(write=False)


def _mat2(a: float, b: float, c: float, d: float) -> np.ndarray:
    """A new array [[a, b], [c, d]]: filling an empty one is cheaper than
    ``np.array`` on nested lists, and this runs twice per report."""
    m = np.empty((2, 2))
    m[0, 0] = a
    m[0, 1] = b
    m[1, 0] = c
    m[1, 1] = d
    return m


def _inv2(s: np.ndarray) -> np.ndarray:
    """Closed-form inverse of a 2 x 2 matrix (filterpy's ``inv`` hook)."""
    (a, b), (c, d) = s.tolist()
    det = a * d - b * c
    return _mat2(d / det, -b / det, -c / det, a / det)


@functools.lru_cache(maxsize=1 << 14)
def _covariance_step(p: bytes, dt: float | None, var: float, r: bytes,
                     ) -> tuple[np.ndarray, np.ndarray]:
    """The gain and the new covariance of one step of a track from covariance
    ``p`` (predict over ``dt`` unless it is None, then update with measurement
    noise ``r``; float64 bytes of 2 x 2 matrices), both read-only.

    A Kalman filter's covariance and gain never depend on the measurements
    (the Riccati recursion): they follow from the previous covariance, the
    step and the noises alone. filterpy's KalmanFilter takes each distinct
    step once, on a zero state; the tracks repeat the same steps (the same
    first covariance, TDMA frames, fixes a tick apart), so more than nine in
    ten steps are found here (docs/benchmarks.md, section 4).
    """
    kf = KalmanFilter(dim_x=2, dim_z=2)
    kf.x = np.zeros((2, 2))
    kf.P = np.frombuffer(p).reshape(2, 2).copy()
    kf.inv = _inv2
    if dt is not None:
        kf.F, kf.Q = _transition_and_noise(dt, var)
        kf.predict()
    kf.R = np.frombuffer(r).reshape(2, 2).copy()
    kf.update(kf.x, H=_H)
    k, cov = kf.K, kf.P
    k.setflags(write=False)
    cov.setflags(write=False)
    return k, cov


def _first(pair: tuple[float, object]) -> float:
    return pair[0]


class Track:
    """A constant-velocity filterpy Kalman track of a point in the plane.

    The state is a (2, 2) matrix [[x, y], [vx, vy]]: one column per axis,
    position over velocity. The axes are independent and alike (the same
    transition, process noise and measurement noise per axis, and a prior
    that is the same per axis), so one 2 x 2 covariance P serves both: this
    is exactly the 4-state filter [x, vx, y, vy] with its block-diagonal
    covariance, at a lower cost (``test_track_equals_four_state_filter``).

    The covariance and gain of a step come from filterpy
    (``_covariance_step``); the state takes the step with the same numpy
    operations as filterpy's ``predict`` and ``update``, so a track equals a
    KalmanFilter fed the same reports to the last bit
    (``test_track_equals_filterpy_bit_for_bit``).
    """

    def __init__(self, pos: tuple[float, float], vel: tuple[float, float],
                 p0_diag: tuple[float, float], t_s: float, accel_std: float) -> None:
        self.x = np.array([[pos[0], pos[1]], [vel[0], vel[1]]], dtype=float)
        self.P = np.diag(p0_diag).astype(float)  # per axis: position, velocity
        self.t_s = t_s
        self.last_update_s = t_s
        self.var = accel_std ** 2  # spectral density, m^2/s^3 (per 1 s)
        # x, y, vx, vy at t_s as floats, kept in step with x
        self.state = (float(pos[0]), float(pos[1]), float(vel[0]), float(vel[1]))

    def update(self, z: np.ndarray, r: np.ndarray, t_s: float) -> bool:
        """Fuse a measurement z = [[x, y], [vx, vy]] (per-axis covariance r)
        taken at ``t_s``, after predicting the filter there; an old one
        (before the track's time) is refused, so it cannot drag the estimate
        back."""
        if t_s < self.t_s - 1e-9:
            return False
        x = self.x
        dt = t_s - self.t_s
        step = None
        if dt > 0:
            step = round(dt, 9)
            x = np.dot(_transition_and_noise(step, self.var)[0], x)  # KalmanFilter.predict
            self.t_s = t_s
        k, self.P = _covariance_step(self.P.tobytes(), step, self.var, r.tobytes())
        self.x = x = x + np.dot(k, z - np.dot(_H, x))  # KalmanFilter.update
        self.last_update_s = t_s
        (px, py), (vx, vy) = x.tolist()
        self.state = (px, py, vx, vy)
        return True

    def position_at(self, t_s: float) -> tuple[float, float]:
        """Predicted position at ``t_s`` (the track itself is not moved)."""
        x, y, vx, vy = self.state
        dt = max(t_s - self.t_s, 0.0)
        return x + dt * vx, y + dt * vy

    @property
    def velocity(self) -> np.ndarray:
        return np.array(self.state[2:])


class Kalman(LastValue):
    """filterpy Kalman tracks: one per neighbour, one for the target.

    A report is fused at the time it describes (its send time, or the fix
    time for the target), after predicting the track there; the belief is the
    track predicted to now. Reports older than the track are refused (counted
    in ``refused``). The target track starts at the a-priori target position
    with a wide covariance and fuses own detections and neighbours' fixes,
    each fix once (fixes are identified by their time).
    """

    def __init__(self, agent_id: int, sc: Scenario) -> None:
        super().__init__(agent_id, sc)
        est, w = sc.estimation, sc.world
        self.nb_std = est.neighbour_accel_std_mps2
        self.tg_std = est.target_accel_std_mps2
        # Measurement noise per axis (position, velocity): the sensors'
        # stated accuracy, floored at the packet's 1 cm quantisation.
        self.r_nav_diag = (max(w.nav_position_std_m, 0.01) ** 2,
                           max(w.nav_velocity_std_mps, 0.01) ** 2)
        self.r_nav = np.diag(self.r_nav_diag)
        self._fix_rs: dict[float, np.ndarray] = {}
        self.v_sigma = max(w.target_velocity_std_mps, 0.05)
        self.tracks: dict[int, Track] = {}
        self.refused = 0
        vmax = sc.fleet.max_speed_mps
        px, py = self.prior_m.tolist()
        self.target_track = Track((px, py), (0.0, 0.0),
                                  (est.prior_position_std_m ** 2, vmax ** 2), 0.0, self.tg_std)
        self._fused_fix_s = -np.inf

    def _fix_r(self, sigma_m: float) -> np.ndarray:
        r = self._fix_rs.get(sigma_m)
        if r is None:
            sp = max(sigma_m, 0.01)
            r = self._fix_rs[sigma_m] = np.diag([sp * sp, self.v_sigma ** 2])
        return r

    def update(self, obs: Observation, inbox: list[Packet]) -> None:
        # target fixes by their time: a neighbour's packet (made a TargetFix
        # only if fused) or this AUV's own detection
        fixes: list[tuple[float, Packet | TargetFix]] = []
        for p in inbox:
            if p.sender == self.agent_id:
                continue
            (x, y), (vx, vy) = p.pos_cm, p.vel_cmps
            tr = self.tracks.get(p.sender)
            if tr is None:
                self.tracks[p.sender] = Track((x / 100.0, y / 100.0), (vx / 100.0, vy / 100.0),
                                              self.r_nav_diag, p.sent_s, self.nb_std)
            elif not tr.update(_mat2(x / 100.0, y / 100.0, vx / 100.0, vy / 100.0),
                                self.r_nav, p.sent_s):
                self.refused += 1
            if p.has_target and p.target_ms / 1000.0 > self._fused_fix_s:
                fixes.append((p.target_ms / 1000.0, p))
        if obs.target is not None:
            fixes.append((obs.target.t_s, obs.target))
        if len(fixes) > 1:
            fixes.sort(key=_first)  # stable: equal times keep their order
        for t_s, src in fixes:
            if t_s <= self._fused_fix_s:
                continue  # already fused (the same fix relayed again) or older
            if isinstance(src, TargetFix):
                z = _mat2(*src.pos_m.tolist(), *src.vel_mps.tolist())
                sigma_m = src.sigma_m
            else:  # as fix_of(src) has them
                (cx, cy), (cvx, cvy) = src.target_cm, src.target_vel_cmps
                z = _mat2(cx / 100.0, cy / 100.0, cvx / 100.0, cvy / 100.0)
                sigma_m = src.target_sigma_cm / 100.0
            if self.target_track.update(z, self._fix_r(sigma_m), t_s):
                self._fused_fix_s = t_s
                self.target_fix = src if isinstance(src, TargetFix) else fix_of(src)
        for j in [j for j, tr in self.tracks.items()
                  if obs.t_s - tr.last_update_s > self.timeout_s]:
            del self.tracks[j]

    def neighbours(self, t_s: float) -> list[list[float]]:
        rows = []
        for j, tr in sorted(self.tracks.items()):  # Track.position_at, inlined
            x, y, vx, vy = tr.state
            dt = t_s - tr.t_s
            if dt < 0.0:
                dt = 0.0
            rows.append([j, x + dt * vx, y + dt * vy])
        return rows

    def target(self, t_s: float) -> tuple[np.ndarray, np.ndarray]:
        tr = self.target_track
        return np.array(tr.position_at(t_s)), tr.velocity
