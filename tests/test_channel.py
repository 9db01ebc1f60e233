"""Channels against numbers checked by hand, and the MAC, loss and delivery rules."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from auvhunt.channel import physics
from auvhunt.channel.acoustic import AcousticChannel
from auvhunt.channel.base import (
    DELIVERED,
    LOST_COLLISION,
    LOST_HALF_DUPLEX,
    LOST_IMPAIRMENT,
    LOST_RANGE,
)
from auvhunt.channel.ideal import IdealChannel
from auvhunt.messages import make_packet
from auvhunt.scenarios.schema import ChannelConfig, ScenarioError, load
from tests.conftest import STATIC


def _packet(i: int, seq: int = 0, t: float = 0.0):
    return make_packet(i, seq, t, np.zeros(2), np.zeros(2), None)


def _cfg(**kw) -> ChannelConfig:
    return dataclasses.replace(ChannelConfig(), **kw)


# -- physics, hand values -------------------------------------------------------
def test_thorp_at_two_frequencies() -> None:
    # f = 10 kHz: 0.11*100/101 + 44*100/4200 + 2.75e-4*100 + 0.003
    assert physics.thorp_db_per_km(10.0) == pytest.approx(
        0.108911 + 1.047619 + 0.0275 + 0.003, abs=1e-5)
    # f = 0.2 kHz (low-frequency branch): 0.002 + 0.11*0.04/1.04 + 0.011*0.04
    assert physics.thorp_db_per_km(0.2) == pytest.approx(0.002 + 0.0042308 + 0.00044,
                                                         abs=1e-6)


def test_transmission_loss_and_noise() -> None:
    # 1 km at 10 kHz, practical spreading: 15 * 3 + 1.18703
    assert physics.transmission_loss_db(1000, 10.0, 1.5) == pytest.approx(46.18703, abs=1e-4)
    # noise at 10 kHz, s = 0.5, w = 0: components -13, 5.922, 29.319, 5 dB
    n = physics.noise_psd_db(10.0, 0.5, 0.0)
    assert n == pytest.approx(10 * math.log10(10 ** -1.3 + 10 ** 0.5922 + 10 ** 2.93187
                                              + 10 ** 0.5), abs=1e-3)
    assert physics.noise_level_db(10.0, 1000.0, 0.5, 0.0) == pytest.approx(n + 30.0)


def test_ber_per_airtime_sound_speed() -> None:
    assert physics.bit_error_rate("bpsk", 9.6) == pytest.approx(1.0e-5, rel=0.1)
    assert physics.bit_error_rate("bfsk", 13.4) == pytest.approx(0.5 * math.exp(-21.878 / 2),
                                                                 rel=1e-3)
    assert physics.bit_error_rate("qpsk", 9.6 + 10 * math.log10(2)) == pytest.approx(
        physics.bit_error_rate("bpsk", 9.6), rel=1e-9)  # QPSK as written: g -> g/2
    assert physics.packet_error_rate(1e-5, 64) == pytest.approx(1 - (1 - 1e-5) ** 512,
                                                                rel=1e-9)
    assert physics.airtime_s(40, 640.0, 0.1) == pytest.approx(0.6)
    # Mackenzie (1981) at 10 degC, 35 ppt, 100 m
    assert physics.mackenzie_sound_speed(10, 35, 100) == pytest.approx(1491.435, abs=1e-3)
    assert physics.ebn0_db(10.0, 8000.0, 640.0) == pytest.approx(10 + 10 * math.log10(12.5))


# -- the acoustic channel ---------------------------------------------------------
def _acoustic(n: int, **kw) -> AcousticChannel:
    return AcousticChannel(n, _cfg(model="acoustic", **kw), math.inf,
                           np.random.default_rng(0), 1.0)


def test_delay_is_distance_over_c_and_airtime_from_size() -> None:
    ch = _acoustic(2, mac="every_tick")
    pos = np.array([[0.0, 0.0], [150.0, 0.0]])
    p = _packet(0)
    ch.transmit(0.0, [p], pos)
    inboxes, fates = ch.deliver(1.0)
    (f,) = fates
    assert f.outcome == DELIVERED
    assert f.arrival_s == pytest.approx(150.0 / 1500.0 + 0.1 + 8 * p.size_bytes / 640.0,
                                        abs=1e-12)
    assert inboxes[1] == [p]


def test_per_increases_with_range() -> None:
    ch = _acoustic(2)
    pers = [ch.per(ch.level_db(d) - ch.noise_db, 40) for d in
            (100, 1000, 3000, 5000, 7000, 10000)]
    assert all(a <= b for a, b in zip(pers, pers[1:], strict=False))
    assert pers[0] < 1e-6 and pers[-1] > 0.99


def test_rayleigh_fading_gives_the_closed_form_ber() -> None:
    """Rayleigh fading: power gain G ~ Exp(1) (mean 1). BPSK averaged over it
    has the closed form 0.5 (1 - sqrt(g / (1 + g))), g the mean Eb/N0: at
    10 dB, 0.5 (1 - sqrt(10/11)) = 0.02327 (against 3.9e-6 without fading)."""
    ch = _acoustic(2, fading="rayleigh")
    g_db = np.array([ch.fade_db() for _ in range(100_000)])
    assert np.mean(10 ** (g_db / 10)) == pytest.approx(1.0, rel=0.02)
    ber = np.mean([physics.bit_error_rate("bpsk", 10.0 + g) for g in g_db])
    assert 0.5 * (1 - math.sqrt(10 / 11)) == pytest.approx(0.02327, abs=1e-5)
    assert ber == pytest.approx(0.02327, rel=0.03)
    assert physics.bit_error_rate("bpsk", 10.0) < 4e-6


def test_shadowing_is_a_normal_offset_in_db() -> None:
    ch = _acoustic(2, shadowing_std_db=4.0)
    g = np.array([ch.fade_db() for _ in range(50_000)])
    assert abs(g.mean()) < 0.06 and g.std() == pytest.approx(4.0, rel=0.02)
    assert _acoustic(2).fade_db() == 0.0  # off: no draw, no offset


def test_fading_loses_packets_on_a_link_that_noise_alone_never_loses() -> None:
    """A 4.5 km link (Eb/N0 14.3 dB, PER 4e-11 without fading): over 400
    packets none is lost. With Rayleigh fading the expected loss is
    E[PER(SNR + 10 log G)], G ~ Exp(1), here integrated numerically
    (about 0.12 for the 16-byte packet); the channel's count lies within 4
    binomial standard deviations of it."""
    pos = np.array([[0.0, 0.0], [4500.0, 0.0]])
    runs, lost = 400, {}
    for fading in ("none", "rayleigh"):
        ch = _acoustic(2, mac="every_tick", fading=fading)
        outcomes = []
        for k in range(runs):
            ch.transmit(10.0 * k, [_packet(0, k, 10.0 * k)], pos)
            outcomes += [f.outcome for f in ch.deliver(10.0 * k + 9.0)[1]]
        assert len(outcomes) == runs
        lost[fading] = sum(o != DELIVERED for o in outcomes)
    size = _packet(0, 1, 10.0).size_bytes
    snr = ch.level_db(4500.0) - ch.noise_db
    assert ch.per(snr, size) < 1e-10 and lost["none"] == 0
    g = np.linspace(1e-6, 20.0, 2001)  # trapezoid rule over the Exp(1) density e^-G
    y = np.array([ch.per(snr + 10 * math.log10(x), size) for x in g]) * np.exp(-g)
    expected = float(((y[1:] + y[:-1]) / 2 * np.diff(g)).sum())
    assert 0.08 < expected < 0.16
    sd = math.sqrt(runs * expected * (1 - expected))
    assert abs(lost["rayleigh"] - runs * expected) < 4 * sd, (lost, runs * expected)


def test_collision_when_overlapping_at_similar_levels() -> None:
    # B = R (no processing gain): at 0 dB SIR, Eb/N0 = 0 dB, BER 0.16, PER ~ 1
    ch = _acoustic(3, mac="every_tick", bandwidth_hz=5000.0, bitrate_bps=5000.0,
                   modulation="qpsk", source_level_db=185.0)
    pos = np.array([[0.0, 0.0], [100.0, 0.0], [50.0, 0.0]])  # 2 is in the middle
    ch.transmit(0.0, [_packet(0), _packet(1)], pos)
    _, fates = ch.deliver(2.0)
    at2 = {f.sender: f.outcome for f in fates if f.receiver == 2}
    assert at2 == {0: LOST_COLLISION, 1: LOST_COLLISION}
    # 0 and 1 both transmit while the other's packet arrives: half-duplex
    assert {f.outcome for f in fates if f.receiver != 2} == {LOST_HALF_DUPLEX}


def test_no_collision_when_apart_in_time() -> None:
    ch = _acoustic(3, mac="every_tick", bandwidth_hz=5000.0, bitrate_bps=5000.0,
                   modulation="qpsk", source_level_db=185.0)
    pos = np.array([[0.0, 0.0], [100.0, 0.0], [50.0, 0.0]])
    ch.transmit(0.0, [_packet(0)], pos)
    ch.deliver(1.0)
    ch.transmit(1.0, [_packet(1, t=1.0)], pos)
    _, fates = ch.deliver(3.0)
    _, fates0 = ch.deliver(3.0)
    assert {f.outcome for f in [*fates, *fates0]} == {DELIVERED}


def test_half_duplex_loss() -> None:
    ch = _acoustic(2, mac="every_tick")
    pos = np.array([[0.0, 0.0], [30.0, 0.0]])
    ch.transmit(0.0, [_packet(0), _packet(1)], pos)
    _, fates = ch.deliver(2.0)
    assert [f.outcome for f in fates] == [LOST_HALF_DUPLEX, LOST_HALF_DUPLEX]


def test_tdma_schedule() -> None:
    ch = _acoustic(4, mac="tdma", tdma_slot_s=1.0)
    assert [ch._slot_start(2, t) for t in (0.0, 0.5, 2.0, 2.1, 6.0)] == [2.0, 2.0, 2.0,
                                                                       6.0, 6.0]
    pos = np.array([[0.0, 0.0], [40.0, 0.0], [0.0, 40.0], [40.0, 40.0]])
    sent = []
    for k in range(12):
        ch.deliver(float(k))
        ch.transmit(float(k), [_packet(i, k, float(k)) for i in range(4)], pos)
        s, _ = ch.take_sent()
        sent += s
    # each AUV in its own slot, once per 4 s frame, the freshest packet
    starts = sorted((x.start_s, x.sender) for x in sent)
    assert starts[:8] == [(0.0, 0), (1.0, 1), (2.0, 2), (3.0, 3), (4.0, 0), (5.0, 1),
                          (6.0, 2), (7.0, 3)]
    assert {x.seq for x in sent if x.start_s == 6.0} == {5}


def test_fixed_loss_rate_within_binomial_interval() -> None:
    ch = IdealChannel(4, _cfg(loss_probability=0.3), 100.0, np.random.default_rng(7), 1.0)
    pos = np.zeros((4, 2))
    outcomes = []
    for k in range(1000):
        _, fates = ch.deliver(float(k))
        outcomes += [f.outcome for f in fates]
        ch.transmit(float(k), [_packet(i, k, float(k)) for i in range(4)], pos)
    n = len(outcomes)
    assert n >= 10_000
    lost = outcomes.count(LOST_IMPAIRMENT) / n
    half = 2.576 * math.sqrt(0.3 * 0.7 / n)
    assert 0.3 - half <= lost <= 0.3 + half


def test_ideal_range_timing_and_order() -> None:
    ch = IdealChannel(3, _cfg(), 10.0, np.random.default_rng(0), 1.0)
    pos = np.array([[0.0, 0.0], [10.0, 0.0], [10.01, 0.0]])
    ch.transmit(0.0, [_packet(2), _packet(0)], pos)
    inboxes, fates = ch.deliver(1.0)
    got = {(f.sender, f.receiver): f.outcome for f in fates}
    assert got == {(0, 1): DELIVERED, (0, 2): LOST_RANGE, (2, 0): LOST_RANGE,
                   (2, 1): DELIVERED}
    # a packet sent at t_k is not in tick k's inbox; inboxes sorted by sender
    assert [p.sender for p in inboxes[1]] == [0, 2]
    assert inboxes[0] == [] and inboxes[2] == []
    assert ch.deliver(2.0) == ([[], [], []], [])


@pytest.mark.parametrize("override,key", [
    ("channel.bitrate_bps=-640", "channel.bitrate_bps"),
    ("channel.carrier_khz=250", "channel.carrier_khz"),
    ("channel.tdma_slot_s=0.2", "channel.tdma_slot_s"),
    ("channel.preset=nanomodem", "channel.preset"),
])
def test_bad_channel_parameters(override: str, key: str) -> None:
    base = ["channel.model=acoustic", "channel.mac=tdma"]
    with pytest.raises(ScenarioError) as exc:
        load(STATIC, [*base, override])
    assert key in str(exc.value)


def test_presets_fill_unset_keys_only() -> None:
    sc = load(STATIC, ["channel.model=acoustic", "channel.preset=micromodem-fsk",
                       "channel.bitrate_bps=100"])
    assert (sc.channel.bandwidth_hz, sc.channel.modulation, sc.channel.bitrate_bps) == (
        4000.0, "bfsk", 100.0)


def test_ideal_fast_path_matches_general_path(monkeypatch) -> None:

    import auvhunt as ah
    for path in ("paper_static", "paper_dynamic"):
        sc = load(STATIC.parent / f"{path}.toml", ["run.seed=4"])
        fast = ah.run(sc).record
        monkeypatch.setattr(IdealChannel, "fast_path", False)
        slow = ah.run(sc).record
        monkeypatch.setattr(IdealChannel, "fast_path", True)
        assert fast.ticks_bytes() == slow.ticks_bytes(), path


def test_pruning_changes_no_fate(monkeypatch) -> None:
    """Forgetting old transmissions is exact: with pruning off, every fate of
    a collision-rich run (ALOHA, no range limit, so delays up to seconds) is
    the same."""

    import auvhunt as ah
    from auvhunt.channel.base import Channel
    sc = load(STATIC.parent / "acoustic_static.toml",
              ["run.seed=2", "run.steps=60", "channel.mac=aloha", "channel.range_m=0",
               "channel.aloha_probability=0.6", "channel.jitter_s=0.4"])
    pruned = ah.run(sc).record
    monkeypatch.setattr(Channel, "_prune", lambda self, t_s: None)
    kept = ah.run(sc).record
    fates = [f for t in kept.ticks for f in t.fates]
    assert sum(f[3] == LOST_COLLISION for f in fates) > 10
    assert pruned.ticks_bytes() == kept.ticks_bytes()
