"""Peers that are not the fleet's: garbage on every key and a peer repeating
the fleet's own messages are counted and crash nothing."""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

import msgpack
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import auvhunt as ah
from auvhunt.engine.record import Record
from auvhunt.scenarios.schema import load
from tests.conftest import LONG_RUN, STATIC, set_args
from tests.fleet_run import (
    alive,
    finish,
    start,
    wait_for,
)

pytestmark = pytest.mark.process


def _garbage() -> st.SearchStrategy[bytes]:
    nums = st.one_of(st.integers(-10, 10**6), st.floats(allow_nan=True), st.text(max_size=4))
    structured = st.one_of(
        st.lists(nums, max_size=16),
        st.dictionaries(st.sampled_from(["tick", "t", "pos", "active", "type", "fates",
                                         "sent", "mac_dropped", "final", "role", "index",
                                         "dropped"]), nums, max_size=6),
        st.tuples(st.integers(0, 7), st.integers(0, 5), st.floats(allow_nan=True),
                  st.just(float("nan")), st.floats(), st.none()).map(list),
    ).map(lambda o: msgpack.packb(o, use_bin_type=True))
    return st.one_of(st.binary(max_size=64), structured)


KEYS = ["obs/{i}", "inbox/{i}", "cmd/{i}", "tx/{i}", "truth", "rec", "chan", "stats/agent/{i}"]


def _outsider(out: Path):
    """A Zenoh config of a peer that is not the fleet's, connected to the
    launched fleet's world, and the fleet's nodes.json."""
    import zenoh

    info = wait_for(lambda: (out / "nodes.json").exists()
                    and json.loads((out / "nodes.json").read_text()), 30, "nodes.json")
    host, port = info["endpoint"].split("/")[1].rsplit(":", 1)

    def listening() -> bool:
        import socket
        with socket.socket() as sock:
            sock.settimeout(0.2)
            return sock.connect_ex((host, int(port))) == 0
    wait_for(listening, 30, "the world's endpoint")  # else zenoh.open backs off
    conf = zenoh.Config()
    conf.insert_json5("mode", '"peer"')
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("listen/endpoints", '["tcp/127.0.0.1:0"]')
    conf.insert_json5("connect/endpoints", json.dumps([info["endpoint"]]))
    return conf, info


def _launch_with_garbage(out: Path, payloads: list[bytes], extra: tuple[str, ...] = (),
                         keys: list[str] = KEYS):
    """Launch the paper fleet (with the launch's ``extra`` arguments) and
    publish the payloads on every one of ``keys`` from the start until the
    run ends. Returns (rc, stderr, payloads sent, nodes.json)."""
    import zenoh

    proc = start(STATIC, out, *extra)
    try:
        conf, info = _outsider(out)
        base = f"auvhunt/{info['run_id']}/"
        # a well-formed command under another agent's key, and a NaN one
        spoofed = [("cmd/3", msgpack.packb([2, 5, 0.0, 0.0, 0.0, None])),
                   ("cmd/4", msgpack.packb([4, 5, math.nan, 0.0, 0.0, None]))]
        stream = [(keys[n % len(keys)].format(i=n % 8), p) for n, p in enumerate(payloads)]
        stream += spoofed
        sent = 0
        with zenoh.open(conf) as s:
            pubs = {k: s.declare_publisher(base + k) for k, _ in stream}
            deadline = time.monotonic() + 120
            while proc.poll() is None and time.monotonic() < deadline:
                for key, payload in stream:
                    if pubs[key].matching_status.matching:
                        pubs[key].put(payload)
                        sent += 1
                time.sleep(0.05)
        rc, so, se = finish(proc, out)
    finally:
        if proc.poll() is None:
            proc.kill()
    return rc, se, sent, info


@settings(max_examples=1, deadline=None, suppress_health_check=list(HealthCheck))
@given(payloads=st.lists(_garbage(), min_size=160, max_size=160, unique=True))
def test_garbage_on_every_key_crashes_nothing(tmp_path_factory, payloads: list[bytes]) -> None:
    local = ah.run(load(STATIC)).metrics
    for _attempt in range(2):
        out = tmp_path_factory.mktemp("garbage")
        rc, se, sent, info = _launch_with_garbage(out, payloads)
        assert rc == 0, se                      # nothing crashed, whatever arrived
        m = json.loads((out / "metrics.json").read_text())
        assert m["completion_step"] == local["completion_step"]  # garbage changed nothing
        assert not any(alive(p) for p in info["nodes"].values())
        if sent > 0 and sum(m["malformed_dropped"].values()) > 0:
            return                              # injected, counted, dropped
        # the harness reached no node in time (the run is short): once more
    raise AssertionError(f"garbage never reached a node (sent {sent})")


def test_a_peer_repeating_the_fleets_keys_is_counted_and_crashes_nothing(
        tmp_path: Path) -> None:
    """Plain mode: a peer that reads the run's keys and repeats them (an
    agent's command right after each real one, an 'abort' and an 'end' from
    nowhere, a tick entry whose belief is None) is refused and counted, and
    the run ends normally with its metrics."""
    import zenoh

    # LONG_RUN: the paper's 80 ticks once ended before the outsider, who
    # joins after the start, had seen 20 commands.
    local_run = ah.run(load(STATIC, list(LONG_RUN)))
    local = local_run.metrics
    out = tmp_path / "out"
    proc = start(STATIC, out, *set_args(LONG_RUN))
    forged = {"abort": 0, "end": 0, "cmd": 0}
    try:
        conf, info = _outsider(out)
        base = f"auvhunt/{info['run_id']}/"
        seen: list[tuple[str, bytes]] = []
        with zenoh.open(conf) as s:
            s.declare_subscriber(base + "cmd/3", lambda x: seen.append(
                ("cmd", x.payload.to_bytes())))
            s.declare_subscriber(base + "rec", lambda x: seen.append(
                ("rec", x.payload.to_bytes())))
            cmd, ctl, rec = (s.declare_publisher(base + k) for k in ("cmd/3", "ctl", "rec"))
            deadline = time.monotonic() + 120
            while proc.poll() is None and time.monotonic() < deadline:
                while seen:
                    kind, payload = seen.pop(0)
                    if kind == "cmd" and payload and msgpack.unpackb(payload)[2] != 9.0:
                        agent, tick, *_ = msgpack.unpackb(payload)
                        cmd.put(msgpack.packb([agent, tick, 9.0, 9.0, 0.0, [[], []]]))
                        forged["cmd"] += 1
                    elif kind == "rec":
                        entry = msgpack.unpackb(payload)
                        if entry["beliefs"] and entry["beliefs"][0] is not None:
                            entry["tick"] += 1
                            entry["beliefs"] = [None] * len(entry["beliefs"])
                            rec.put(msgpack.packb(entry))
                for kind, after in (("abort", 10), ("end", 40)):
                    if forged["cmd"] >= after and not forged[kind]:
                        ctl.put(msgpack.packb({"type": kind, "reason": "forged",
                                               "final_tick": 3, "late_before": [0, 1]}))
                        forged[kind] += 1
                time.sleep(0.002)
        rc, so, se = finish(proc, out)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert forged["cmd"] > 20 and forged["abort"] == forged["end"] == 1
    assert rc == 0, se
    m = json.loads((out / "metrics.json").read_text())
    # Not one forged command is signed with the key agent 3 pinned at its
    # start, so the world refused them all, whichever came first (the last
    # may come after the world's last tick); plain mode names no identity
    assert forged["cmd"] - 4 <= m["security"]["impostor_commands"] <= forged["cmd"]
    # counted by the agent they claimed to be, and warned of at the end
    assert m["security"]["impostors_by_agent"] == {"agent 3": m["security"]["impostor_commands"]}
    assert f"not signed by their agent (agent 3: {m['security']['impostor_commands']})" in se, se
    assert m["duplicate_commands"] == 0 and m["security"]["duplicate_identities"] == []
    assert m["completed"] and m["completion_step"] == local["completion_step"]
    dist = Record.read(out / "record.msgpack")
    assert dist.ticks_bytes() == local_run.record.ticks_bytes()
    assert sum(m["malformed_dropped"].values()) >= 10  # the tick entries without belief
    assert m["foreign_ctl"] == 2 * (len(info["nodes"]) - 1)  # every node but the world
    for log in (out / "logs").glob("*.log"):
        said = log.read_text().count("ignored a 'ctl' that the world did not send (not signed")
        assert said == (0 if log.name == "world.log" else 1), log.name  # said once
    assert (out / "trajectory.png").stat().st_size > 0
    assert not any(alive(p) for p in info["nodes"].values())
