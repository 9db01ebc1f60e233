"""Estimators: what an AUV believes about its neighbours and the target.

The controller reads only an estimator's output. ``LastValue`` keeps the last
report of each neighbour and the freshest target fix, as received;
``DeadReckoning`` moves them on to now at their reported velocities.
"""

from __future__ import annotations

import numpy as np
from filterpy.common import Q_continuous_white_noise
from filterpy.kalman import KalmanFilter

from agents.messages import Observation, Packet, TargetFix
from scenarios.schema import Scenario


def fix_of(p: Packet) -> TargetFix:
    """The target fix a packet reports (its target_ms must not be NO_TARGET)."""
    return TargetFix(np.array(p.target_cm, dtype=float) / 100.0,
                     np.array(p.target_vel_cmps, dtype=float) / 100.0,
                     p.target_ms / 1000.0, p.target_sigma_cm / 100.0)


class LastValue:
    """Last received value of each neighbour and the freshest target fix."""

    extrapolate = False

    def __init__(self, agent_id: int, sc: Scenario) -> None:
        self.agent_id = agent_id
        self.timeout_s = sc.fleet.neighbour_timeout_s
        self.prior_m = np.asarray(sc.target.start_m, dtype=float)
        self._heard: dict[int, Packet] = {}
        # per neighbour: x, y (m), vx, vy (m/s), sent (s), decoded once on arrival
        self._state: dict[int, tuple[float, float, float, float, float]] = {}
        self.target_fix: TargetFix | None = None

    def update(self, obs: Observation, inbox: list[Packet]) -> None:
        for p in inbox:
            if p.sender == self.agent_id:
                continue
            old = self._heard.get(p.sender)
            if old is None or p.sent_ms > old.sent_ms:
                self._heard[p.sender] = p
                self._state[p.sender] = (p.pos_cm[0] / 100.0, p.pos_cm[1] / 100.0,
                                         p.vel_cmps[0] / 100.0, p.vel_cmps[1] / 100.0,
                                         p.sent_ms / 1000.0)
            if p.has_target and (self.target_fix is None
                                 or p.target_ms / 1000.0 > self.target_fix.t_s):
                self.target_fix = fix_of(p)
        if obs.target is not None:
            self.target_fix = obs.target
        # Forget neighbours not heard for timeout_s.
        horizon_ms = (obs.t_s - self.timeout_s) * 1000.0
        for j in [j for j, p in self._heard.items() if p.sent_ms < horizon_ms]:
            del self._heard[j]
            del self._state[j]

    def neighbour_ids(self) -> list[int]:
        """Ids of the neighbours in ``neighbours_m`` order."""
        return sorted(self._state)

    def neighbours_m(self, t_s: float) -> np.ndarray:
        """(k, 2) believed positions of the neighbours, in sender id order."""
        if not self._state:
            return np.zeros((0, 2))
        rows = [self._state[j] for j in sorted(self._state)]
        if self.extrapolate:
            return np.array([(x + vx * (t_s - ts), y + vy * (t_s - ts))
                             for x, y, vx, vy, ts in rows])
        return np.array([(x, y) for x, y, _, _, _ in rows])

    def target(self, t_s: float) -> tuple[np.ndarray, np.ndarray]:
        """Believed target position and velocity (the a-priori start without a fix)."""
        if self.target_fix is None:
            return self.prior_m, np.zeros(2)
        fix = self.target_fix
        if self.extrapolate:
            return fix.pos_m + fix.vel_mps * (t_s - fix.t_s), fix.vel_mps
        return fix.pos_m, fix.vel_mps


class DeadReckoning(LastValue):
    """Last values moved on to now at their reported velocities."""

    extrapolate = True


ESTIMATORS = {"last": LastValue, "dead-reckoning": DeadReckoning}


class Track:
    """A constant-velocity filterpy Kalman track, state [x, vx, y, vy] at ``t_s``."""

    def __init__(self, z: np.ndarray, r_diag: np.ndarray, t_s: float, accel_std: float,
                 p0_diag: np.ndarray | None = None,
                 cache: dict[float, tuple[np.ndarray, np.ndarray]] | None = None) -> None:
        kf = KalmanFilter(dim_x=4, dim_z=4)
        kf.x = z.astype(float).copy()
        kf.P = np.diag(p0_diag if p0_diag is not None else r_diag)
        kf.H = np.eye(4)
        self.kf = kf
        self.t_s = t_s
        self.last_update_s = t_s
        self.var = accel_std ** 2  # spectral density, m^2/s^3 (per 1 s)
        # (F, Q) by time step: the steps repeat (ticks, TDMA frames), and
        # building Q costs more than the filter update itself.
        self.cache = cache if cache is not None else {}

    @staticmethod
    def transition(dt: float) -> np.ndarray:
        return np.array([[1.0, dt, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0],
                         [0.0, 0.0, 1.0, dt], [0.0, 0.0, 0.0, 1.0]])

    def predict_to(self, t_s: float) -> None:
        dt = t_s - self.t_s
        if dt <= 0:
            return
        fq = self.cache.get(dt)
        if fq is None:
            fq = self.cache[dt] = (self.transition(dt), self._q(dt))
        self.kf.predict(F=fq[0], Q=fq[1])
        self.t_s = t_s

    def _q(self, dt: float) -> np.ndarray:
        # Continuous white-noise acceleration (full rank). The piecewise-
        # constant model (Q_discrete_white_noise) is rank one per axis: over
        # a long gap it forbids any manoeuvre but one constant acceleration,
        # and the filter then half-ignores a report of a turn (measured on a
        # 6.4 s TDMA frame: neighbour RMSE 5.3 m against 4.7 m for plain
        # dead reckoning).
        return Q_continuous_white_noise(dim=2, dt=dt, spectral_density=self.var, block_size=2)

    def update(self, z: np.ndarray, r: np.ndarray, t_s: float) -> bool:
        """Fuse a measurement z (covariance r) taken at ``t_s``; an old one
        (before the track's time) is refused, so it cannot drag the estimate
        back."""
        if t_s < self.t_s - 1e-9:
            return False
        self.predict_to(t_s)
        self.kf.update(z, R=r)
        self.last_update_s = t_s
        return True

    def position_at(self, t_s: float) -> tuple[float, float]:
        """Predicted position at ``t_s`` (the track itself is not moved)."""
        x0, v0, y0, w0 = self.kf.x.tolist()
        dt = max(t_s - self.t_s, 0.0)
        return x0 + dt * v0, y0 + dt * w0

    @property
    def velocity(self) -> np.ndarray:
        return np.array([self.kf.x[1], self.kf.x[3]])

    @property
    def position_sigma(self) -> float:
        return float(np.sqrt(0.5 * (self.kf.P[0, 0] + self.kf.P[2, 2])))


def _z(pos: tuple[float, float] | np.ndarray, vel: tuple[float, float] | np.ndarray
       ) -> np.ndarray:
    return np.array([pos[0], vel[0], pos[1], vel[1]], dtype=float)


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
        # Measurement noise: the sensors' stated accuracy, floored at the
        # packet's 1 cm quantisation.
        self.r_nav_diag = np.array([max(w.nav_position_std_m, 0.01) ** 2,
                                    max(w.nav_velocity_std_mps, 0.01) ** 2] * 2)
        self.r_nav = np.diag(self.r_nav_diag)
        self._fix_rs: dict[float, np.ndarray] = {}
        self.v_sigma = max(w.target_velocity_std_mps, 0.05)
        self.tracks: dict[int, Track] = {}
        self.refused = 0
        self._nb_cache: dict[float, tuple[np.ndarray, np.ndarray]] = {}
        vmax = sc.fleet.max_speed_mps
        self.target_track = Track(_z(self.prior_m, (0.0, 0.0)),
                                  np.ones(4), 0.0, self.tg_std,
                                  p0_diag=np.array([est.prior_position_std_m ** 2, vmax ** 2,
                                                    est.prior_position_std_m ** 2, vmax ** 2]))
        self._fused_fix_s = -np.inf

    def _fix_r(self, fix: TargetFix) -> np.ndarray:
        r = self._fix_rs.get(fix.sigma_m)
        if r is None:
            sp = max(fix.sigma_m, 0.01)
            r = self._fix_rs[fix.sigma_m] = np.diag([sp * sp, self.v_sigma ** 2] * 2)
        return r

    def update(self, obs: Observation, inbox: list[Packet]) -> None:
        fixes: list[TargetFix] = []
        for p in inbox:
            if p.sender == self.agent_id:
                continue
            (x, y), (vx, vy) = p.pos_cm, p.vel_cmps
            z = np.array([x / 100.0, vx / 100.0, y / 100.0, vy / 100.0])
            tr = self.tracks.get(p.sender)
            if tr is None:
                self.tracks[p.sender] = Track(z, self.r_nav_diag, p.sent_s, self.nb_std,
                                              cache=self._nb_cache)
            elif not tr.update(z, self.r_nav, p.sent_s):
                self.refused += 1
            if p.has_target:
                fixes.append(fix_of(p))
        if obs.target is not None:
            fixes.append(obs.target)
        for fix in sorted(fixes, key=lambda f: f.t_s):
            if fix.t_s <= self._fused_fix_s:
                continue  # already fused (the same fix relayed again) or older
            if self.target_track.update(_z(fix.pos_m, fix.vel_mps), self._fix_r(fix),
                                        fix.t_s):
                self._fused_fix_s = fix.t_s
                self.target_fix = fix
        for j in [j for j, tr in self.tracks.items()
                  if obs.t_s - tr.last_update_s > self.timeout_s]:
            del self.tracks[j]

    def neighbour_ids(self) -> list[int]:
        return sorted(self.tracks)

    def neighbours_m(self, t_s: float) -> np.ndarray:
        if not self.tracks:
            return np.zeros((0, 2))
        return np.array([self.tracks[j].position_at(t_s) for j in sorted(self.tracks)])


    def target(self, t_s: float) -> tuple[np.ndarray, np.ndarray]:
        tr = self.target_track
        return np.array(tr.position_at(t_s)), tr.velocity


ESTIMATORS["kalman"] = Kalman
