"""The map messages (truth, rec, chan, ctl, ready, stats, telemetry): msgpack round
trips, today's wire bytes, malformed payloads named, and the payload table of
docs/distributed.md made from the classes."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import msgpack
import pytest

from auvhunt.messages import (
    Abort,
    ChannelReport,
    ChannelTelemetry,
    End,
    Fate,
    MacDrop,
    MessageError,
    NetFault,
    Ready,
    Sizes,
    Start,
    Stats,
    TickEntry,
    Truth,
    TxRecord,
    WorldTelemetry,
    control_from_wire,
    is_final,
    payload_markdown,
)
from auvhunt.messages.maps import WireMap

DOC = Path(__file__).resolve().parents[1] / "docs" / "distributed.md"
SIZES = Sizes(2, 1)  # two AUVs, one obstacle


def _entry(final: bool = False) -> TickEntry:
    return TickEntry(4, 0.8, [1.0, 2.0, 3.0, 4.0], [0.5, 0.0, 0.0, 0.5], [9.0, 9.0],
                     [0.1, 0.0], [5.0, 5.0], None if final else [0.1, 0.2, 0.3, 0.4], [], [],
                     [], [] if final else [[[[1, 3.0, 4.0]], [9.0, 9.0]], [[], []]],
                     [True, False], [{"tick": 4, "event": "agent_lost", "agent": 1}], final)


SAMPLES: list[WireMap] = [
    Truth(3, 0.6, [1.0, 2.0, 3.0, 4.0], [True, False], [1], []),
    _entry(),
    _entry(final=True),
    ChannelReport(3, [Fate(0, 7, 1, 0, 0.4, 0.45), Fate(1, 2, 0, 2, 0.4, None)],
                  [TxRecord(0, 7, 0.4, 0.05, 40)], [MacDrop(1, 3)]),
    Start(),
    End(9, None, 0.25, [{"tick": 2, "event": "command_late", "agent": 0}], 1, [0, 2], [1],
        {"tick_ms": {"mean": 1.0}}, 1.5e9, 1.5e9 + 3.0, [0, 4], ["agent 1"],
        {"agent/1": "10.0.0.2"}),
    Abort("the channel node vanished at tick 3"),
    Ready("0123abcd", {"run": {"seed": 1}}, "00112233445566778899aabbccddeeff", "10.0.0.2",
          [0, 1]),
    Stats("agent", 1, 2, 0, 1, "10.0.0.2", []),
    WorldTelemetry(3, 12.5, {"0": 3.25, "1": 4.0}, [1], [True, True]),
    ChannelTelemetry(3, {"0": 1.5}),
    NetFault(12, "partition", ["agent 1", "channel"], 1.5, 0.0, 0.0),
]


def _decode(msg: WireMap, data: bytes) -> WireMap:
    if isinstance(msg, NetFault):  # taken by a node's bus, not its own code
        return NetFault.from_wire(data, SIZES)
    if msg.KEY == "ctl":
        return control_from_wire(data, SIZES)
    return type(msg).from_wire(data, SIZES)


@pytest.mark.parametrize("msg", SAMPLES, ids=lambda m: type(m).__name__)
def test_every_map_message_round_trips_through_msgpack(msg: WireMap) -> None:
    data = msg.to_wire()
    back = _decode(msg, data)
    assert back == msg and back.to_wire() == data
    assert list(msgpack.unpackb(data)) == list(msg.to_map())  # keys in field order


def test_the_wire_bytes_are_the_maps_of_before() -> None:
    """The keys, their order and the values the nodes wrote as dict literals;
    ``rec`` and ``chan`` have carried the nodes' telemetry since it stopped
    travelling on ``tel/*``; the record's objects are as they were."""
    truth = SAMPLES[0]
    assert truth.to_wire() == msgpack.packb({"tick": 3, "t": 0.6, "pos": [1.0, 2.0, 3.0, 4.0],
                                             "active": [True, False], "late_before": [1],
                                             "groups": []})
    assert Start().to_wire() == msgpack.packb({"type": "start"})
    assert Abort("r").to_wire() == msgpack.packb({"type": "abort", "reason": "r"})
    report = SAMPLES[3]
    assert report.to_wire() == msgpack.packb({
        "tick": 3, "fates": {"times": [0.4, 0.45], "rows": [[0, 7, 1, 0, 0, 1],
                                                            [1, 2, 0, 2, 0, None]]},
        "sent": [[0, 7, 0.4, 0.05, 40]], "mac_dropped": [[1, 3]], "telemetry": None})
    e = _entry()
    assert list(e.record()) == ["tick", "t", "pos", "vel", "target", "target_vel",
                                "obstacles", "accel", "fates", "sent", "mac_dropped",
                                "beliefs", "active", "events"]
    assert e.to_wire() == msgpack.packb({**e.record(), "final": False, "telemetry": None})


def _with(msg: WireMap, **change: Any) -> bytes:
    m = msg.to_map()
    m.update(change)
    return msgpack.packb(m)


def _without(msg: WireMap, key: str) -> bytes:
    return msgpack.packb({k: v for k, v in msg.to_map().items() if k != key})


MALFORMED = [
    (SAMPLES[0], b"\xc1", "not msgpack"),
    (SAMPLES[0], msgpack.packb([3, 0.6]), "expected a map"),
    (SAMPLES[0], _without(SAMPLES[0], "late_before"), "missing late_before"),
    (SAMPLES[0], _with(SAMPLES[0], extra=1), "unknown extra"),
    (SAMPLES[0], _with(SAMPLES[0], pos=[1.0, 2.0]), "truth.pos"),
    (SAMPLES[0], _with(SAMPLES[0], t=float("nan")), "truth.t"),
    (SAMPLES[0], _with(SAMPLES[0], late_before=[2]), "truth.late_before"),
    (SAMPLES[0], _with(SAMPLES[0], groups=[[1, 0]]), "truth.groups"),
    (SAMPLES[0], _with(SAMPLES[0], groups=[[0, 2]]), "truth.groups"),
    (SAMPLES[1], _with(SAMPLES[1], beliefs=[None, None]), "rec.beliefs"),
    (SAMPLES[1], _with(SAMPLES[1], fates=[[0, 1, 1, 0, 0.0, None]]), "rec.fates"),
    (SAMPLES[1], _with(SAMPLES[1], obstacles=[]), "rec.obstacles"),
    (SAMPLES[1], _with(SAMPLES[1], final=1), "rec.final"),
    (SAMPLES[1], _with(SAMPLES[1], events=[{"event": "x"}]), "rec.events"),
    (SAMPLES[3], _with(SAMPLES[3], fates=[[0, 7, 1, 6, 0.4, None]]), "chan.fates"),
    (SAMPLES[3], _with(SAMPLES[3], fates=[[0, 7, 2, 0, 0.4, None]]), "chan.fates"),
    (SAMPLES[3], _with(SAMPLES[3], sent=[[0, 7, 0.4, 0.05]]), "chan.sent"),
    (SAMPLES[3], _with(SAMPLES[3], mac_dropped=[[-1, 3]]), "chan.mac_dropped"),
    (SAMPLES[4], msgpack.packb({"type": "other"}), "unknown type 'other'"),
    (SAMPLES[4], msgpack.packb({"type": "start", "x": 1}), "unknown x"),
    (SAMPLES[5], _without(SAMPLES[5], "final_tick"), "missing final_tick"),
    (SAMPLES[5], _with(SAMPLES[5], duplicate_commands=[0]), "ctl.duplicate_commands"),
    (SAMPLES[6], _with(SAMPLES[6], reason=3), "ctl.reason"),
    (SAMPLES[7], _with(SAMPLES[7], values=[1]), "ready/<role>/<i>.values"),
    (SAMPLES[7], _with(SAMPLES[7], group=[3]), "ready/<role>/<i>.group"),
    (SAMPLES[8], _with(SAMPLES[8], dropped=-1), "stats/<role>/<i>.dropped"),
    (SAMPLES[8], _with(SAMPLES[8], dropped=True), "stats/<role>/<i>.dropped"),
    (SAMPLES[8], _without(SAMPLES[8], "events"), "missing events"),
    (SAMPLES[9], _with(SAMPLES[9], arrival_ms={"x": 1.0}), "rec.telemetry.arrival_ms"),
    (SAMPLES[10], _with(SAMPLES[10], outbox_ms={"0": "1"}), "chan.telemetry.outbox_ms"),
    (SAMPLES[1], _with(SAMPLES[1], telemetry={"tick": 1}), r"rec.telemetry: missing tick_ms"),
    (SAMPLES[3], _with(SAMPLES[3], telemetry={"tick": 0, "outbox_ms": {"0": "1"}}),
     r"chan.telemetry: outbox_ms"),
    (SAMPLES[11], _with(SAMPLES[11], nodes="agent 1"), "ctl.nodes"),
    (SAMPLES[5], _with(SAMPLES[5], duplicate_identities=[3]), "ctl.duplicate_identities"),
]


@pytest.mark.parametrize(("msg", "data", "named"), MALFORMED,
                         ids=[f"{type(m).__name__}-{i}" for i, (m, _, _) in enumerate(MALFORMED)])
def test_a_malformed_payload_of_every_kind_is_named(msg: WireMap, data: bytes,
                                                    named: str) -> None:
    with pytest.raises(MessageError, match=re.escape(named)):
        _decode(msg, data)


def test_only_the_type_of_a_ctl_says_whether_it_is_final() -> None:
    assert is_final(msgpack.packb({"type": "end"})) and is_final(Abort("x").to_wire())
    assert not is_final(Start().to_wire()) and not is_final(b"\xc1")


def test_the_payload_table_of_the_document_is_made_from_the_classes() -> None:
    """docs/distributed.md has the table ``payload_markdown()`` makes (rerun it
    and paste its output there after a change to a message)."""
    assert payload_markdown() in DOC.read_text(encoding="utf-8")
