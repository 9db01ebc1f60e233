"""The channel's keys (``[channel]``), its modem presets and the airtime of a
frame."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from auvhunt.scenarios.fields import PluginTables, plugin_tables, spec

# Carrier frequencies where the absorption and noise formulas of
# auvhunt.channel.physics are used (Thorp; Wenz-type noise), kHz.
F_MIN_KHZ, F_MAX_KHZ = 0.1, 100.0


# Modem presets: approximations of public modem classes. Figures marked
# "assumed" are not published with the modem; see docs/channel.md.
CHANNEL_PRESETS: dict[str, dict[str, Any]] = {
    # Newcastle nanomodem V3: 24-32 kHz, ~168 dB re 1 uPa @ 1 m, 640 bit/s raw,
    # BPSK-based keying, messages up to 64 B, > 2 km. Preamble assumed.
    "nanomodem-v3": {"carrier_khz": 28.0, "bandwidth_hz": 8000.0, "bitrate_bps": 640.0,
                     "source_level_db": 168.0, "modulation": "bpsk", "preamble_s": 0.1,
                     "frame_bytes": 64},
    # WHOI Micro-Modem, PSK: 5 kHz band, burst ~5000 bit/s, ~0.3 s probe and null
    # before the packet. Band centre, modulation order and source level assumed.
    "micromodem-psk": {"carrier_khz": 25.0, "bandwidth_hz": 5000.0, "bitrate_bps": 5000.0,
                       "source_level_db": 185.0, "modulation": "qpsk", "preamble_s": 0.3,
                       "frame_bytes": 64},
    # WHOI Micro-Modem, FH-FSK: 4 kHz band, 80 bit/s. Band centre and source
    # level assumed.
    "micromodem-fsk": {"carrier_khz": 25.0, "bandwidth_hz": 4000.0, "bitrate_bps": 80.0,
                       "source_level_db": 185.0, "modulation": "bfsk", "preamble_s": 0.3,
                       "frame_bytes": 64},
}


@dataclass(frozen=True)
class ChannelConfig(PluginTables):
    plugin_kind = "channel"
    model: str = spec("ideal", "Channel model: 'ideal' (paper assumption 3), "
                      "'acoustic' (delay, airtime, link budget, collisions), or a "
                      "plugin's name (docs/plugins.md).", plugin="channel")
    preset: str = spec("", "Modem preset giving defaults for the modem keys "
                       "(explicit keys win): " + ", ".join(CHANNEL_PRESETS) + ".",
                       choices=("", *CHANNEL_PRESETS))
    range_m: float = spec(0.0, "Hard range limit; 0 means the fleet's sensing range L "
                          "for 'ideal' and none (the link budget decides) for "
                          "'acoustic'.", "m", lo=0.0)
    mac: str = spec("every_tick", "Medium access: 'every_tick' (every AUV sends at "
                    "each tick), 'tdma' (own slot in a frame of n slots), 'aloha' "
                    "(send with a probability, at a random instant of the tick).",
                    choices=("every_tick", "tdma", "aloha"))
    tdma_slot_s: float = spec(0.0, "TDMA slot length; 0 means the airtime of a full "
                              "frame plus the guard time.", "s", lo=0.0)
    tdma_guard_s: float = spec(0.1, "TDMA guard time (covers propagation delay).", "s",
                               lo=0.0)
    aloha_probability: float = spec(0.5, "ALOHA: probability of sending a tick's "
                                    "packet.", lo=0.0, hi=1.0)
    loss_probability: float = spec(0.0, "Impairment: a delivered packet is then lost "
                                   "with this probability.", lo=0.0, hi=1.0)
    extra_delay_s: float = spec(0.0, "Impairment: added to every arrival.", "s", lo=0.0)
    jitter_s: float = spec(0.0, "Impairment: uniform [0, jitter] added to every "
                           "arrival.", "s", lo=0.0)
    frame_bytes: int = spec(64, "Largest frame the modem carries.", "bytes", lo=16)
    carrier_khz: float = spec(28.0, "Carrier frequency.", "kHz", lo=0.0, strict_lo=True)
    bandwidth_hz: float = spec(8000.0, "Signal bandwidth B.", "Hz", lo=0.0, strict_lo=True)
    bitrate_bps: float = spec(640.0, "Bit rate R.", "bit/s", lo=0.0, strict_lo=True)
    source_level_db: float = spec(168.0, "Source level SL.", "dB re 1 uPa @ 1 m")
    modulation: str = spec("bpsk", "Modulation for the BER formula.",
                           choices=("bpsk", "qpsk", "bfsk"))
    preamble_s: float = spec(0.1, "Preamble before the data bits.", "s", lo=0.0)
    spreading: float = spec(1.5, "Spreading factor k (1 cylindrical, 1.5 practical, "
                            "2 spherical).", lo=1.0, hi=2.0)
    fading: str = spec("none", "Acoustic model: small-scale fading of each reception's "
                       "received power, 'none' or 'rayleigh' (a power gain drawn from "
                       "Exp(1) per packet and receiver: flat, block fading).",
                       choices=("none", "rayleigh"))
    shadowing_std_db: float = spec(0.0, "Acoustic model: log-normal shadowing, a "
                                   "N(0, sigma) dB offset of each reception's "
                                   "received level.", "dB", lo=0.0)
    shipping: float = spec(0.5, "Shipping activity s of the noise model.", lo=0.0, hi=1.0)
    wind_mps: float = spec(5.0, "Wind speed of the noise model.", "m/s", lo=0.0)
    sound_speed_mps: float = spec(1500.0, "Sound speed; 0 means Mackenzie (1981) from "
                                  "temperature, salinity and depth.", "m/s", lo=0.0)
    temperature_c: float = spec(10.0, "Water temperature (Mackenzie).", "degC",
                                lo=-2.0, hi=30.0)
    salinity_ppt: float = spec(35.0, "Salinity (Mackenzie).", "ppt", lo=25.0, hi=40.0)
    depth_m: float = spec(20.0, "Depth (Mackenzie).", "m", lo=0.0, hi=8000.0)
    plugins: dict[str, object] = plugin_tables()


def frame_airtime_s(ch: ChannelConfig) -> float:
    """Airtime of a full frame; zero on the ideal channel."""
    if ch.model == "ideal":
        return 0.0
    return ch.preamble_s + 8 * ch.frame_bytes / ch.bitrate_bps
