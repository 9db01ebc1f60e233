"""The recorder's state machine fed samples as its bus would deliver them,
the stall telemetry, the fleet's signatures and the world's command checks,
and a profiled node (no process, no Zenoh session)."""

from __future__ import annotations

import json
import os
from pathlib import Path
from types import SimpleNamespace

import msgpack
import pytest

from auvhunt.engine import files
from auvhunt.engine.files import write_text_atomic
from auvhunt.engine.record import Record
from auvhunt.fleet import recorder_node
from auvhunt.fleet.counters import Counters
from auvhunt.fleet.names import NodeName
from auvhunt.fleet.recorder_node import RecorderMachine, RecordFiles
from auvhunt.messages import Abort, Command, Start
from tests.machines import _ctl, _end, _entry, _report, _scenario, _stats

# -- the recorder -------------------------------------------------------------

def test_the_recorder_writes_each_tick_once_both_parts_are_in() -> None:
    sc = _scenario()
    counts = Counters()
    rec = RecorderMachine(sc, counts)
    assert rec.on_message("rec", _entry(sc, 0)).entries == []
    step = rec.on_message("chan", _report(0))
    (entry,) = step.entries
    assert entry["tick"] == 0 and entry["fates"] == {"times": [0.0, 0.1],
                                                     "rows": [[0, 0, 1, 0, 0, 1]]}
    assert "final" not in entry
    # two ahead waits; a duplicate is counted
    rec.on_message("rec", _entry(sc, 2, final=True))
    rec.on_message("rec", _entry(sc, 2, final=True))
    rec.on_message("chan", _report(0))  # of a tick written: a duplicate too
    assert counts.duplicates == 2
    rec.on_message("chan", _report(1))
    step = rec.on_message("rec", _entry(sc, 1))
    assert [e["tick"] for e in step.entries] == [1, 2]  # the final needs no report
    assert rec.wrote_final and not rec.finished  # no 'end' yet
    rec.on_message("rec", b"\x92\x01")  # not a map: dropped
    assert counts.dropped == 1


def test_a_record_is_under_its_name_only_once_its_header_is_in(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A reader polling for ``record.msgpack`` (a test, a live view) never
    finds an empty file: the header is written under another name first."""
    path = tmp_path / "run" / "record.msgpack"
    seen: list[tuple[bool, int]] = []
    replace = os.replace

    def spy(src: str, dst: str) -> None:
        seen.append((Path(dst).exists(), len(Record.read(src).ticks)))
        replace(src, dst)

    monkeypatch.setattr(recorder_node.os, "replace", spy)
    sc = _scenario()
    with RecordFiles(path, RecorderMachine(sc, Counters())):
        assert seen == [(False, 0)]
        assert Record.read(path).header["name"] == sc.run.name
        assert sorted(p.name for p in path.parent.iterdir()) == ["record.msgpack",
                                                                 "telemetry.jsonl"]


def test_a_json_file_is_replaced_whole(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """nodes.json, metrics.json and the live-run files go in whole: until the
    rename a reader finds the old file, and a failed write leaves it and no
    part behind."""
    path = tmp_path / "nodes.json"
    path.write_text("old\n")
    seen: list[str] = []
    replace = os.replace

    def spy(src: str, dst: str) -> None:
        seen.extend([Path(dst).read_text(), Path(src).read_text()])
        replace(src, dst)

    monkeypatch.setattr(files.os, "replace", spy)
    write_text_atomic(path, '{"nodes": {}}\n')
    assert seen == ["old\n", '{"nodes": {}}\n'] and path.read_text() == '{"nodes": {}}\n'
    with pytest.raises(UnicodeEncodeError):
        write_text_atomic(path, "\ud800")  # a lone surrogate: no UTF-8 for it
    assert path.read_text() == '{"nodes": {}}\n' and [p.name for p in tmp_path.iterdir()] == [
        "nodes.json"]


def test_the_recorders_end_waits_for_the_final_entry_then_the_footer() -> None:
    sc = _scenario()
    counts = Counters()
    rec = RecorderMachine(sc, counts)
    rec.on_message("ctl", _ctl(_end(0))[2])
    assert not rec.finished  # the 'end' overtook the final entry
    rec.on_message("stats", _stats("agent", 1, dropped=2))
    rec.on_stats(msgpack.packb({"role": "agent"}))  # malformed: counted
    step = rec.on_message("rec", _entry(sc, 0, final=True))
    assert [e["tick"] for e in step.entries] == [0] and rec.finished
    rec.on_stats(_stats("world", 0))
    foot = rec.footer(NodeName("recorder"), "here")["footer"]
    assert foot["type"] == "end" and foot["final_tick"] == 0
    assert foot["dropped"] == {"agent/1": 2, "recorder/0": 1, "world/0": 0}
    assert foot["host"] == {"agent/1": "h", "recorder/0": "here", "world/0": "h"}
    rec2 = RecorderMachine(sc, Counters())
    rec2.on_message("ctl", _ctl(Abort("r"))[2])
    assert rec2.finished  # an abort ends at once


class _TimedBus:
    """A bus whose samples come at given times, on a clock of its own."""

    def __init__(self, arrivals: list[float]) -> None:
        self.now, self.arrivals = 0.0, [(t, _stats("agent", i)) for i, t in enumerate(arrivals)]

    def clock(self) -> float:
        return self.now

    def poll(self, timeout_s: float) -> tuple[str, str, bytes, None] | None:
        if self.arrivals and self.arrivals[0][0] <= self.now + timeout_s:
            self.now, payload = self.arrivals.pop(0)
            return "stats", "k", payload, None
        self.now += timeout_s
        return None


@pytest.mark.parametrize(("arrivals", "expected", "got", "ended_s"), [
    ([1.0, 3.5, 6.0, 8.5], 4, 4, 8.5),  # each within 3 s of the last: all in, past 3 s
    ([1.0], 3, 1, 4.0),                 # then silence (lost nodes): 3 s after the last
    ([2.5 * k for k in range(1, 7)], 6, 4, 10.0),  # a steady trickle: 10 s in all
])
def test_the_recorder_waits_for_the_nodes_counts_while_they_come(
        monkeypatch: pytest.MonkeyPatch, arrivals: list[float], expected: int, got: int,
        ended_s: float) -> None:
    bus = _TimedBus(arrivals)
    monkeypatch.setattr(recorder_node.time, "monotonic", bus.clock)
    machine = RecorderMachine(_scenario(), Counters())
    recorder_node.collect_stats(bus, machine, expected)  # type: ignore[arg-type]
    assert (len(machine.stats), bus.now) == (got, pytest.approx(ended_s))


def test_the_recorders_telemetry_lines() -> None:
    """The world's and the channel's telemetry ride in their tick's ``rec``
    and ``chan``: one line each for ``telemetry.jsonl``, none for a second
    copy of the tick or for the final entry (nil); a malformed one drops
    its message, named."""
    sc = _scenario()
    rec = RecorderMachine(sc, Counters())
    chan = msgpack.unpackb(_report(0))
    step = rec.on_message("chan", msgpack.packb(
        {**chan, "telemetry": {"tick": 0, "outbox_ms": {"1": 2.5}}}))
    assert step.telemetry == ['{"tick": 0, "outbox_ms": {"1": 2.5}, "from": "channel"}\n']
    entry = msgpack.unpackb(_entry(sc, 0))
    line = {"tick": 0, "tick_ms": 1.5, "arrival_ms": {"0": 1.0}, "late": [], "active":
            [True] * sc.fleet.count}
    step = rec.on_message("rec", msgpack.packb({**entry, "telemetry": line}))
    assert [json.loads(t) for t in step.telemetry] == [{**line, "from": "world"}]
    assert len(step.entries) == 1 and "telemetry" not in step.entries[0]
    again = rec.on_message("rec", msgpack.packb({**entry, "telemetry": line}))
    assert again.telemetry == [] and rec.counts.duplicates == 1
    bad = rec.on_message("chan", msgpack.packb(
        {**msgpack.unpackb(_report(1)), "telemetry": {"tick": 1, "outbox_ms": {"1": "x"}}}))
    assert bad.telemetry == [] and rec.counts.dropped == 1
    assert rec.on_message("rec", _entry(sc, 1, final=True)).telemetry == []
    assert rec.on_message("ctl", _ctl(Start())[2]).ready


def test_a_lockstep_stall_names_only_the_agents_that_came_in_its_second_half() -> None:
    """Ticks of 1 ms, then one of 4 s in which agents 0-3 came within 20 ms
    (a few normal ticks: the world's own hiccup, not theirs) and agents 4-7
    at 3.9 s: the stall names agents 4-7 only."""
    from auvhunt.fleet.telemetry import Telemetry

    tel = Telemetry(realtime=False)
    for t in range(10):
        tel.observe(t, 0.001, {a: 0.5 for a in range(8)}, [])
    tel.observe(10, 4.0, {**{a: 20.0 for a in range(4)}, **{a: 3900.0 for a in range(4, 8)}},
                [])
    tel.observe(11, 0.001, {a: 0.5 for a in range(8)}, [])
    (stall,) = tel.summary()["events"]
    assert stall["waited_for"] == ["agent 4", "agent 5", "agent 6", "agent 7"], stall


def test_the_fleets_signature_is_hmac_sha256() -> None:
    """'ctl' and commands are signed with HMAC-SHA256, as docs/distributed.md
    says: RFC 4231's test case 2 (key "Jefe"), so that a node written in
    another language can check them."""
    from auvhunt.fleet.keys import ctl_mac, signed
    mac = ctl_mac(b"Jefe", b"what do ya want for nothing?")
    assert mac.hex() == ("5bdcc146bf60754e6a042426089575c7"
                         "5a003f089d2739839dec58b964ec3843")
    assert signed(b"Jefe", b"what do ya want for nothing?", mac)
    assert not signed(b"Jefe", b"what do ya want for nothing!", mac)


def test_the_world_believes_no_command_of_an_agent_before_its_key() -> None:
    """A peer that puts agent 3's command before agent 3's 'ready' reached
    the world (a stolen certificate, a race at the start) is refused there;
    once the key is pinned only its signature counts; other nodes pin
    nothing and pass every command on to their own checks."""
    from auvhunt.fleet.auth import CommandAuth
    from auvhunt.fleet.keys import ctl_mac
    key = bytes(range(16))
    cmd = Command(3, 0, (9.0, 9.0), 0.0, [[], []]).to_wire()
    world = CommandAuth(secure=True, pins=True)
    assert not world.admits("auvhunt/r/cmd/3", cmd, None)
    assert world.pin(NodeName("agent", 0), key.hex())
    assert not world.admits("auvhunt/r/cmd/3", cmd, None)  # agent 3 still without a key
    assert world.pin(NodeName("agent", 3), key.hex())
    def mark(raw: bytes) -> SimpleNamespace:  # a sample's attachment
        return SimpleNamespace(to_bytes=lambda: raw)
    assert not world.admits("auvhunt/r/cmd/3", cmd, mark(b"intruder"))
    assert world.admits("auvhunt/r/cmd/3", cmd, mark(ctl_mac(key, cmd)))
    assert world.impostor_counts(4) == [0, 0, 0, 1]
    world.release(3)  # lost: what it still sends is the intake's to count as stale
    assert world.admits("auvhunt/r/cmd/3", cmd, None)
    other = CommandAuth(secure=True)
    assert other.admits("auvhunt/r/cmd/3", cmd, None)


def test_a_profiled_node_leaves_its_profile_and_cpu_seconds(tmp_path: Path) -> None:
    """``AUVHUNT_PROFILE=DIR`` (benchmarks/fleet_profile.py): the node's role
    runs under cProfile and leaves DIR/agent3.prof, readable by pstats, and
    DIR/agent3.json with its CPU and wall seconds; its exit code is kept."""
    import json
    import pstats

    from auvhunt.fleet.nodes import _profiled

    def role() -> int:
        return sum(i * i for i in range(200_000)) % 7 + 2

    rc = _profiled(tmp_path / "p", NodeName("agent", 3), role)
    assert rc == sum(i * i for i in range(200_000)) % 7 + 2
    row = json.loads((tmp_path / "p" / "agent3.json").read_text())
    assert row["node"] == "agent 3" and row["user_s"] > 0 and row["wall_s"] > 0
    names = {f[2] for f in pstats.Stats(str(tmp_path / "p" / "agent3.prof")).stats}
    assert "role" in names


