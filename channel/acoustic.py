"""Acoustic channel: delay, airtime, link budget, interference and half-duplex.

A reception at distance d starts at send + d / c and lasts the airtime. Its
level is SL - TL(d), plus a random gain per reception with ``channel.fading``
(Rayleigh) or ``channel.shadowing_std_db`` (log-normal). It is lost by range
beyond ``channel.range_m`` (if set), by half-duplex if the receiver transmits
during it, and otherwise survives with probability
1 - PER(SINR): one uniform draw u, lost_snr if u < PER(SNR) (noise alone would
have killed it), lost_collision if PER(SNR) <= u < PER(SINR) (the overlapping
receptions did), delivered otherwise.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from auvhunt.channel import physics
from auvhunt.channel.base import (
    DELIVERED,
    LOST_COLLISION,
    LOST_HALF_DUPLEX,
    LOST_SNR,
    Channel,
    Transmission,
)

if TYPE_CHECKING:
    from auvhunt.scenarios.schema import ChannelConfig


def sound_speed(cfg: ChannelConfig) -> float:
    """channel.sound_speed_mps, or Mackenzie (1981) from water properties when 0."""
    if cfg.sound_speed_mps > 0:
        return cfg.sound_speed_mps
    return physics.mackenzie_sound_speed(cfg.temperature_c, cfg.salinity_ppt, cfg.depth_m)


class AcousticChannel(Channel):
    def __init__(self, n: int, cfg: ChannelConfig, range_m: float,
                 rng: np.random.Generator, dt_s: float) -> None:
        super().__init__(n, cfg, range_m, rng, dt_s)
        self.c_mps = sound_speed(cfg)
        self.noise_db = physics.noise_level_db(cfg.carrier_khz, cfg.bandwidth_hz,
                                               cfg.shipping, cfg.wind_mps)
        # Constant per channel, computed once: the absorption at the carrier
        # and the SNR -> Eb/N0 offset (each reception used to redo them).
        self.alpha_db_per_km = physics.thorp_db_per_km(cfg.carrier_khz)
        self.ebn0_offset_db = physics.ebn0_db(0.0, cfg.bandwidth_hz, cfg.bitrate_bps)
        self.fades = cfg.fading != "none" or cfg.shadowing_std_db > 0

    def airtime(self, size_bytes: int) -> float:
        return physics.airtime_s(size_bytes, self.cfg.bitrate_bps, self.cfg.preamble_s)

    def level_db(self, d_m: float) -> float:
        cfg = self.cfg
        return cfg.source_level_db - physics.transmission_loss_db(
            d_m, cfg.carrier_khz, cfg.spreading, self.alpha_db_per_km)

    def fade_db(self) -> float:
        """This reception's random gain, dB: Rayleigh fading (power gain
        ~ Exp(1), mean 0 dB in power) and log-normal shadowing, as set; 0 and
        no draw when both are off (records without fading stay as they were)."""
        g = 0.0
        if self.cfg.fading == "rayleigh":
            g += 10 * math.log10(max(self.rng.exponential(), 1e-30))
        if self.cfg.shadowing_std_db > 0:
            g += self.rng.normal(0.0, self.cfg.shadowing_std_db)
        return g

    def per(self, sinr_db: float, n_bytes: int) -> float:
        ber = physics.bit_error_rate(self.cfg.modulation, sinr_db + self.ebn0_offset_db)
        return physics.packet_error_rate(ber, n_bytes)

    def receptions(self, tx: Transmission) -> None:
        sx, sy = tx.tx_pos_m.tolist()
        for r, (x, y) in zip(tx.receivers, tx.rx_pos_m[tx.receivers].tolist(), strict=True):
            d = math.hypot(x - sx, y - sy)
            if 0 < self.range_m < d:
                continue
            a = tx.start_s + d / self.c_mps
            tx.windows[r] = (a, a + tx.airtime_s)
            tx.levels_db[r] = self.level_db(d) + (self.fade_db() if self.fades else 0.0)

    def decide(self, tx: Transmission, r: int) -> int:
        others = self.interferers(tx, r)
        if others is None:
            return LOST_HALF_DUPLEX
        size = tx.size_bytes
        level = tx.levels_db[r]
        per_noise = self.per(level - self.noise_db, size)
        per_all = per_noise
        if others:
            noise = physics.add_levels_db(self.noise_db, *(o.levels_db[r] for o in others))
            per_all = max(per_noise, self.per(level - noise, size))
        u = self.rng.random()
        if u < per_noise:
            return LOST_SNR
        if u < per_all:
            return LOST_COLLISION
        return DELIVERED
