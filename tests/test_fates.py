"""The fates of a tick stored as rows and runs (messages/fates.py): the same
fates as one object per (packet, receiver) pair, in the same order, in the
record, on the wire and in a record file of the format before."""

from __future__ import annotations

import dataclasses
import io
from pathlib import Path

import msgpack
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

import auvhunt as ah
from auvhunt.channel.ideal import IdealChannel
from auvhunt.engine.record import Record
from auvhunt.messages import ChannelReport, Fate, Fates, RangeLoss, Sizes
from auvhunt.messages.reports import DELIVERED, LOST_IMPAIRMENT, LOST_RANGE
from auvhunt.scenarios.config import FaultConfig

ROOT = Path(__file__).resolve().parents[1]
N = 9


@st.composite
def fate_lists(draw: st.DrawFn) -> list[Fate]:
    """Fates of a few packets, each at its receivers in id order or shuffled,
    lost_range at most of them."""
    out = []
    for seq in range(draw(st.integers(0, 4))):
        sender = draw(st.integers(0, N - 1))
        receivers = [r for r in range(N) if r != sender and draw(st.booleans())]
        if draw(st.booleans()):
            receivers = draw(st.permutations(receivers))
        for r in receivers:
            kind = draw(st.sampled_from([LOST_RANGE] * 4 + [DELIVERED, LOST_IMPAIRMENT]))
            out.append(Fate(sender, seq, r, kind, 0.5 * seq,
                            1.0 + seq if kind == DELIVERED else None))
    return out


@settings(max_examples=300, deadline=None)
@given(fate_lists())
def test_rows_and_runs_give_back_every_fate_in_order(fates: list[Fate]) -> None:
    f = Fates(fates)
    assert list(f) == fates and len(f) == len(fates)
    assert f.lost_range() == sum(x.outcome == LOST_RANGE for x in fates)
    assert list(f.in_reach()) == [x for x in fates if x.outcome != LOST_RANGE]
    # canonical: the runs rebuilt fate by fate, or as arrays, are equal
    assert Fates(f.rows) == f
    cols = Fates.from_arrays(*f.arrays())
    assert cols == Fates.from_arrays(*Fates(f.rows).arrays())
    assert list(cols) == fates and len(cols) == len(fates) and cols.rows == f.rows
    assert cols.lost_range() == f.lost_range()
    assert all(r.sender not in (r.first, r.last) for r in f.rows if isinstance(r, RangeLoss))
    # through the wire, as the channel node reports them
    back = ChannelReport.from_wire(ChannelReport(3, f, [], []).to_wire(), Sizes(n=N))
    assert back.fates == f and list(back.fates) == fates


def test_a_run_spans_its_sender_and_stops_at_a_gap() -> None:
    f = Fates()
    for r in (2, 3, 5, 6, 8):  # sender 4 skipped; 7 not a receiver (lost agent)
        f.append(Fate(4, 0, r, LOST_RANGE, 0.0, None))
    assert f.rows == [RangeLoss(4, 0, 2, 6, 0.0), RangeLoss(4, 0, 8, 8, 0.0)]
    assert [x.receiver for x in f] == [2, 3, 5, 6, 8]


def _reference_fates(packets, sent_at, pos, active, range_m):  # type: ignore[no-untyped-def]
    """The ideal channel's fates, one per (packet, live receiver) in that order."""
    out = []
    for p in sorted(packets, key=lambda p: (p.sender, p.seq)):
        for r in range(len(pos)):
            if r == p.sender or not active[r]:
                continue
            near = ((pos[r] - pos[p.sender]) ** 2).sum() <= range_m ** 2
            out.append(Fate(p.sender, p.seq, r, DELIVERED if near else LOST_RANGE, p.sent_s,
                            sent_at if near else None))
    return out


def test_the_fast_ideal_channel_finds_every_fate_of_the_pairwise_loop() -> None:
    from auvhunt.messages import make_packet
    from auvhunt.scenarios.schema import ChannelConfig
    rng = np.random.default_rng(5)
    n = 40
    for trial in range(20):
        ch = IdealChannel(n, ChannelConfig(), 10.0, rng, 1.0)
        pos = rng.uniform(0, 40, (n, 2))
        active = rng.random(n) > 0.15
        senders = [i for i in range(n) if active[i] and rng.random() > 0.2]
        packets = [make_packet(i, trial, 0.0, pos[i], np.zeros(2), None) for i in senders]
        ch.transmit(0.0, packets, pos, active)
        inboxes, fates = ch.deliver(1.0)
        assert list(fates) == _reference_fates(packets, 0.0, pos, active, 10.0), trial
        for r in range(n):
            assert [p.sender for p in inboxes[r]] == [
                f.sender for f in fates.in_reach() if f.receiver == r]


def test_fast_and_general_paths_agree_in_a_large_fleet_with_a_loss(monkeypatch) -> None:
    """64 AUVs (most pairs beyond range), agent 9 killed at tick 5."""
    sc = ah.load(ROOT / "scenarios" / "paper_static.toml",
                 ["fleet.count=64", "run.steps=12"])
    sc = dataclasses.replace(sc, faults=(FaultConfig(kind="kill", node="agent 9", at_tick=5),))
    fast = ah.run(sc).record
    monkeypatch.setattr(IdealChannel, "fast_path", False)
    slow = ah.run(sc).record
    assert fast.ticks_bytes() == slow.ticks_bytes()
    lost = sum(t.fates.lost_range() for t in fast.ticks)
    assert lost > 4 * sum(len(list(t.fates.in_reach())) for t in fast.ticks) > 0
    assert any(not all(t.active) for t in fast.ticks)


def _as_format_1(rec: Record) -> bytes:
    """The record as the format before wrote it: every fate a row of its own."""
    packer = msgpack.Packer()
    out = [packer.pack({"format": "auvhunt-record/1", **rec.header})]
    for t in rec.ticks:
        obj = t.record()
        obj["fates"] = [list(f) for f in t.fates]
        out.append(packer.pack(obj))
    return b"".join(out)


def test_a_record_of_the_format_before_reads_as_the_same_view(tmp_path: Path) -> None:
    sc = ah.load(ROOT / "scenarios" / "paper_static.toml", ["fleet.count=32", "run.steps=20"])
    rec = ah.run(sc).record
    old = tmp_path / "old.msgpack"
    old.write_bytes(_as_format_1(rec))
    new = tmp_path / "new.msgpack"
    rec.write(new)
    a, b = Record.read(old), Record.read(new)
    assert a.ticks == b.ticks == rec.ticks
    assert [list(t.fates) for t in a.ticks] == [list(t.fates) for t in rec.ticks]
    assert new.stat().st_size < 0.8 * old.stat().st_size
    head = next(iter(msgpack.Unpacker(io.BytesIO(new.read_bytes()), raw=False)))
    assert head["format"] == "auvhunt-record/2"


def test_the_pairwise_loop_of_a_small_fleet_gives_the_same_fates(monkeypatch) -> None:
    """Below ``NUMPY_FROM`` AUVs the channel loops pair by pair; both ways agree."""
    from auvhunt.messages import make_packet
    from auvhunt.scenarios.schema import ChannelConfig
    rng = np.random.default_rng(8)
    for n in (3, 8, 20):
        pos = rng.uniform(0, 25, (n, 2))
        active = rng.random(n) > 0.2
        packets = [make_packet(i, 1, 0.0, pos[i], np.zeros(2), None)
                   for i in range(n) if active[i]]
        got = []
        for numpy_from in (10**9, 0):
            monkeypatch.setattr(IdealChannel, "NUMPY_FROM", numpy_from)
            ch = IdealChannel(n, ChannelConfig(), 10.0, rng, 1.0)
            ch.transmit(0.0, packets, pos, active)
            got.append(ch.deliver(1.0))
        (in_a, fa), (in_b, fb) = got
        assert fa == fb and fa.rows == fb.rows and in_a == in_b
        assert Fates(list(fa)).rows == fa.rows and len(Fates(list(fa))) == len(fa)
        assert list(fa) == _reference_fates(packets, 0.0, pos, active, 10.0)


def test_a_malformed_fates_map_on_the_wire_is_named() -> None:
    import pytest

    from auvhunt.messages import MessageError
    good = ChannelReport(1, Fates([Fate(0, 1, 2, DELIVERED, 0.5, 0.75)]), [], []).to_map()
    assert good["fates"] == {"times": [0.5, 0.75], "rows": [[0, 1, 2, 0, 0, 1]]}
    for fates, says in (({"times": [0.5], "rows": [[0, 1, 2, 0, 0, 3]]}, "index of times"),
                        ({"rows": []}, "map of times and rows"),
                        ({"times": [0.5], "rows": [[0, 1, 0, 3, 0]]}, "ends at its sender"),
                        ({"times": ["x"], "rows": []}, "finite float"),
                        ({"times": [0.5], "rows": [[True, 1, 2, 0, 0, None]]}, "agent id"),
                        ({"times": [0.5], "rows": [[0, 1, N, 0, 0, None]]}, "agent id"),
                        ({"times": [0.5], "rows": [[0, -1, 2, 0, 0, None]]}, "non-negative"),
                        ({"times": [0.5], "rows": [[0, 1, 2, 6, 0, None]]}, "outcome code"),
                        ({"times": [0.5], "rows": [[0, 1, 2, 0, 1.0, None]]}, "index of times"),
                        ({"times": [0.5], "rows": [[0, 1, 2, 0]]}, "not a list of 6"),
                        ({"times": [0.5], "rows": [[0, 1, 3, 2, 0]]}, "ends at its sender"),
                        ({"times": [0.5], "rows": ["row"]}, "not a list of 6"),
                        ({"times": [0.5], "rows": [], "x": 1}, "map of times and rows")):
        with pytest.raises(MessageError, match=says) as err:
            ChannelReport.from_map({**good, "fates": fates}, Sizes(n=N))
        assert "chan.fates" in str(err.value)


def test_the_wire_form_of_the_arrays_is_the_rows_wire_form() -> None:
    """``to_wire`` of fates held as arrays (numpy, the ideal channel) gives
    the same map as of the same rows one by one: each time once, in order
    of first use, -0.0 kept as it came; a run's arrival left out."""
    import math

    rng = np.random.default_rng(7)
    pool = np.array([0.0, -0.0, 1.0, 1.5, 2.25, 7.0, np.nan, 3.1])
    for _ in range(500):
        m = int(rng.integers(0, 40))
        ids = np.zeros((m, 5), dtype=np.int64)
        ids[:, :4] = rng.integers(0, 8, (m, 4))
        ids[:, 4] = rng.integers(0, 2, m)
        times = pool[rng.integers(0, len(pool), (m, 2))]
        times[:, 0] = np.where(np.isnan(times[:, 0]), 0.5, times[:, 0])
        arrays = Fates.from_arrays(ids, times)
        rows = Fates.canonical(list(arrays.rows))  # the same rows, not as arrays
        a, b = arrays.to_wire(), rows.to_wire()
        assert a == b
        assert [math.copysign(1.0, t) for t in a["times"]] == [
            math.copysign(1.0, t) for t in b["times"]]
