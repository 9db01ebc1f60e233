"""Underwater acoustic link budget: the formulas of docs/channel.md, with their sources.

Frequencies in kHz where the formulas take kHz (Thorp, noise), levels in dB
re 1 uPa (source, received) or dB re 1 uPa^2/Hz (noise spectral density).
"""

from __future__ import annotations

import math

# The carrier frequencies where the empirical formulas below are used is
# checked by the scenario schema (auvhunt.scenarios.schema.F_MIN_KHZ, F_MAX_KHZ).


def thorp_db_per_km(f_khz: float) -> float:
    """Thorp absorption, dB/km (as in ns-3 uan-prop-model-thorp.cc)."""
    f2 = f_khz * f_khz
    if f_khz >= 0.4:
        return 0.11 * f2 / (1 + f2) + 44 * f2 / (4100 + f2) + 2.75e-4 * f2 + 0.003
    return 0.002 + 0.11 * f2 / (1 + f2) + 0.011 * f2


def transmission_loss_db(d_m: float, f_khz: float, spreading: float = 1.5,
                         alpha_db_per_km: float | None = None) -> float:
    """TL = k 10 log10(d) + (d / 1000) alpha(f); d >= 1 m (levels are re 1 m).
    ``alpha_db_per_km``: Thorp's alpha(f) if already known."""
    d = max(d_m, 1.0)
    alpha = thorp_db_per_km(f_khz) if alpha_db_per_km is None else alpha_db_per_km
    return spreading * 10 * math.log10(d) + d / 1000.0 * alpha


def noise_psd_db(f_khz: float, shipping: float = 0.5, wind_mps: float = 0.0) -> float:
    """Ambient noise spectral density, dB re 1 uPa^2/Hz (ns-3 uan-noise-model-default.cc).

    Turbulence, shipping (activity 0..1), wind (m/s) and thermal noise, summed
    as powers.
    """
    lf = math.log10(f_khz)
    turb = 17 - 30 * lf
    ship = 40 + 20 * (shipping - 0.5) + 26 * lf - 60 * math.log10(f_khz + 0.03)
    wind = 50 + 7.5 * math.sqrt(wind_mps) + 20 * lf - 40 * math.log10(f_khz + 0.4)
    therm = -15 + 20 * lf
    return 10 * math.log10(sum(10 ** (n / 10) for n in (turb, ship, wind, therm)))


def noise_level_db(f_khz: float, bandwidth_hz: float, shipping: float = 0.5,
                   wind_mps: float = 0.0) -> float:
    """Noise level in the band: NL = N(f) + 10 log10(B)."""
    return noise_psd_db(f_khz, shipping, wind_mps) + 10 * math.log10(bandwidth_hz)


def add_levels_db(*levels_db: float) -> float:
    """Power sum of levels: 10 log10(sum 10^(L/10))."""
    return 10 * math.log10(sum(10 ** (v / 10) for v in levels_db))


def ebn0_db(snr_db: float, bandwidth_hz: float, bitrate_bps: float) -> float:
    """Eb/N0 = SNR + 10 log10(B / R) (UnetStack handbook)."""
    return snr_db + 10 * math.log10(bandwidth_hz / bitrate_bps)


def bit_error_rate(modulation: str, ebn0_db_value: float) -> float:
    """BER for g = Eb/N0 (linear): BPSK 0.5 erfc(sqrt g), QPSK 0.5 erfc(sqrt(g/2)),
    BFSK 0.5 exp(-g/2) (DESIGN.md)."""
    g = 10 ** (ebn0_db_value / 10)
    if modulation == "bpsk":
        return 0.5 * math.erfc(math.sqrt(g))
    if modulation == "qpsk":
        return 0.5 * math.erfc(math.sqrt(g / 2))
    if modulation == "bfsk":
        return 0.5 * math.exp(-g / 2)
    raise ValueError(f"unknown modulation {modulation!r}")


def packet_error_rate(ber: float, n_bytes: int) -> float:
    """PER = 1 - (1 - BER)^(8 bytes), computed stably for tiny BER."""
    if ber <= 0:
        return 0.0
    if ber >= 1:
        return 1.0
    return -math.expm1(8 * n_bytes * math.log1p(-ber))


def airtime_s(n_bytes: int, bitrate_bps: float, preamble_s: float) -> float:
    """Time on the air: preamble + 8 bytes / bitrate."""
    return preamble_s + 8 * n_bytes / bitrate_bps


def mackenzie_sound_speed(temperature_c: float, salinity_ppt: float, depth_m: float) -> float:
    """Sound speed in sea water, m/s (Mackenzie 1981, the nine-term equation)."""
    t, s, d = temperature_c, salinity_ppt, depth_m
    return (1448.96 + 4.591 * t - 5.304e-2 * t * t + 2.374e-4 * t ** 3
            + 1.340 * (s - 35) + 1.630e-2 * d + 1.675e-7 * d * d
            - 1.025e-2 * t * (s - 35) - 7.139e-13 * t * d ** 3)
