"""What an operator does with a running fleet: scripted faults (node and
network), a live Foxglove viewer, `status` and `stop`, a world killed from
outside, listening on every interface, and the raw bus recorded to MCAP."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

import auvhunt as ah
from auvhunt.engine.record import Record
from auvhunt.scenarios.schema import load
from tests.conftest import LONG_RUN, ROOT, STATIC, set_args, write
from tests.fleet_run import (
    REALTIME,
    alive,
    bus_counts,
    finish,
    nodes_of,
    start,
    ticks_written,
    wait_for,
)

pytestmark = pytest.mark.process


@pytest.mark.timing  # the real-time clock
def test_a_scenario_with_faults_is_one_launch_and_records_them(tmp_path: Path) -> None:
    """``scenarios/deploy_faults.toml`` (real-time clock x10): agent 3's process
    killed at tick 30, agent 5's paused for 2 s (20 ticks) at tick 40. One
    ``auvhunt launch`` carries both out; metrics.json lists them with the
    world's events; in-process the kill leaves as many live AUVs."""
    scenario = ROOT / "scenarios" / "deploy_faults.toml"
    out = tmp_path / "out"
    proc = start(scenario, out)
    rc, so, se = finish(proc, out)
    assert rc == 0, se
    assert "launcher 0: info" not in se, se  # its own session is not a node's log
    m = json.loads((out / "metrics.json").read_text())
    faults = [(e["event"], e["kind"], e["node"]) for e in m["faults"]]
    assert faults == [("fault", "kill", "agent 3"), ("fault", "pause", "agent 5"),
                      ("fault_end", "pause", "agent 5")]
    kill, pause, resume = m["faults"]
    assert 30 <= kill["tick"] <= 32 and 40 <= pause["tick"] <= 42
    assert 1.9 <= resume["wall_s"] - pause["wall_s"] <= 2.5
    lost = [e for e in m["events"] if e["event"] == "agent_lost"]
    assert [e["agent"] for e in lost] == [3] and kill["tick"] <= lost[0]["tick"] <= kill["tick"] + 3
    late5 = [e["tick"] for e in m["events"] if e["event"] == "command_late" and e["agent"] == 5]
    assert 15 <= len(late5) <= 25 and min(late5) >= pause["tick"]
    # the world's telemetry: a stall of about the pause, waiting for agent 5 only
    stalls = m["network"]["stalls"]
    assert stalls and {a for e in stalls for a in e["waited_for"]} == {"agent 5"}, stalls
    assert 1.5 <= max(e["wall_s"] for e in stalls) <= 2.5
    assert m["events"] == sorted(m["events"], key=lambda e: e["tick"])
    assert m["live_auvs"] == 7 == ah.run(load(scenario)).metrics["live_auvs"]
    assert not any(alive(p) for p in nodes_of(out).values())


def test_nodes_json_names_where_a_world_on_every_interface_listens() -> None:
    from auvhunt.fleet.launcher import _expand

    every = _expand("tcp/0.0.0.0:7447")
    assert "tcp/127.0.0.1:7447" in every and "tcp/0.0.0.0:7447" not in every
    assert _expand("tls/10.1.2.3:7447") == ["tls/10.1.2.3:7447"]


# The Foxglove WebSocket protocol: foxglove.websocket.v1, and foxglove.sdk.v1,
# its successor, which the Foxglove SDK's server speaks (the Foxglove app
# speaks both).
FOXGLOVE_PROTOCOLS = ["foxglove.sdk.v1", "foxglove.websocket.v1"]


@pytest.mark.timing
def test_a_foxglove_client_watches_the_fleet_live(tmp_path: Path) -> None:
    """``launch --viewer PORT``: a WebSocket client speaking the Foxglove
    protocol (FOXGLOVE_PROTOCOLS) sees the /scene and /metrics
    channels advertised, subscribes, and receives scene messages while the
    fleet runs (real-time clock x10, 60 ticks: 6 s)."""
    from websockets.exceptions import ConnectionClosedOK
    from websockets.sync.client import connect

    from auvhunt.fleet.launcher import free_port

    port = free_port()
    out = tmp_path / "live"
    proc = start(STATIC, out, "--viewer", f"127.0.0.1:{port}", *set_args(
        ["run.clock=realtime", "run.realtime_factor=10", "run.steps=60",
         "run.settle_steps=60"]))
    frames: dict[int, int] = {}
    try:
        deadline = time.monotonic() + 30
        ws = None
        while ws is None:
            assert time.monotonic() < deadline, "the viewer never listened"
            try:
                ws = connect(f"ws://127.0.0.1:{port}", subprotocols=FOXGLOVE_PROTOCOLS,
                             open_timeout=2)
            except OSError:
                time.sleep(0.2)
        with ws:
            assert ws.subprotocol in FOXGLOVE_PROTOCOLS
            channels: dict[str, dict] = {}
            while len(channels) < 2:
                msg = json.loads(ws.recv(timeout=10))
                if msg["op"] == "advertise":
                    channels.update({c["topic"]: c for c in msg["channels"]})
            assert channels["/scene"]["schemaName"] == "foxglove.SceneUpdate"
            assert channels["/metrics"]["encoding"] == "json"
            ws.send(json.dumps({"op": "subscribe", "subscriptions": [
                {"id": 1, "channelId": channels["/scene"]["id"]},
                {"id": 2, "channelId": channels["/metrics"]["id"]}]}))
            end = time.monotonic() + 20
            last = None
            while time.monotonic() < end and frames.get(1, 0) < 10:
                data = ws.recv(timeout=10)
                if isinstance(data, bytes) and data[0] == 1:  # message data
                    sub = int.from_bytes(data[1:5], "little")
                    frames[sub] = frames.get(sub, 0) + 1
                    if sub == 2:
                        last = json.loads(data[13:])
            # the fleet's end closes the server with a close frame
            with pytest.raises(ConnectionClosedOK):
                while time.monotonic() < end + 30:
                    ws.recv(timeout=10)
    finally:
        rc, so, se = finish(proc, out)
    assert frames.get(1, 0) >= 10 and frames.get(2, 0) >= 5, frames
    assert last is not None and last["live_auvs"] == 8 and last["formation_error_m"] >= 0
    assert rc == 0, se
    assert "launched 12 processes (world, channel, recorder, 8 agents, viewer)" in so, so
    assert not any(alive(p) for p in nodes_of(out).values())


@pytest.mark.timing
def test_status_lists_a_running_launch_and_stop_ends_it(tmp_path: Path,
                                                       monkeypatch: pytest.MonkeyPatch) -> None:
    """`auvhunt status` lists the launches on this host with their live
    nodes; `auvhunt stop RUN_ID` ends one as Ctrl-C would (no node left,
    the metrics so far written); a run id nobody runs is one line, exit 2."""
    monkeypatch.setenv("AUVHUNT_RUNS_DIR", str(tmp_path / "runs"))
    out = tmp_path / "run"
    # 40 s of 100 ms ticks: still running when two cold CLIs have started
    # (a lockstep run of 400 ticks can end in 2 s)
    proc = start(STATIC, out, *set_args((*LONG_RUN, *REALTIME)))
    try:
        nodes = wait_for(lambda: nodes_of(out), 30, "nodes.json")
        wait_for(lambda: ticks_written(out) >= 5, 90, "tick 5")
        run_id = json.loads((out / "nodes.json").read_text())["run_id"]
        listed = subprocess.run([sys.executable, "-m", "auvhunt", "status", "--json"],
                                capture_output=True, text=True, timeout=60, cwd=ROOT)
        (run,) = json.loads(listed.stdout)
        assert run["run_id"] == run_id and run["launcher_pid"] == proc.pid
        assert run["nodes_alive"] == len(nodes) == 11
        stopped = subprocess.run([sys.executable, "-m", "auvhunt", "stop", run_id],
                                 capture_output=True, text=True, timeout=60, cwd=ROOT)
        assert stopped.returncode == 0 and f"stopped {run_id}" in stopped.stdout
        assert ("kept record.msgpack, metrics.json, trajectory.png (so far) in "
                f"{out}") in stopped.stdout, stopped.stdout
        assert proc.wait(timeout=10) == 130
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.communicate()
    assert not any(alive(p) for p in nodes.values())
    assert json.loads((out / "metrics.json").read_text())["partial"] is True
    again = subprocess.run([sys.executable, "-m", "auvhunt", "stop", run_id],
                           capture_output=True, text=True, timeout=60, cwd=ROOT)
    assert again.returncode == 2 and "no launch of that run id" in again.stderr
    listed = subprocess.run([sys.executable, "-m", "auvhunt", "status"], capture_output=True,
                            text=True, timeout=60, cwd=ROOT)
    assert listed.stdout.strip() == "no launch running on this host"


@pytest.mark.timing
def test_a_world_killed_from_outside_is_named_with_its_signal(tmp_path: Path) -> None:
    out = tmp_path / "killed"
    proc = start(STATIC, out, "--set", "run.clock=realtime", "--set", "run.realtime_factor=5")
    try:
        wait_for(lambda: ticks_written(out) >= 3, 60, "three ticks")
        os.kill(nodes_of(out)["world"], signal.SIGKILL)
    finally:
        rc, so, se = finish(proc, out, timeout_s=60)
    assert rc == 1
    assert "world: killed by signal 9 (SIGKILL)" in se, se
    assert not any(alive(p) for p in nodes_of(out).values())


def test_a_whole_fleet_that_also_listens_needs_no_run_id(tmp_path: Path) -> None:
    """``--listen`` without ``--nodes``: every node here, the world also
    listening there (for a viewer elsewhere); the run keeps its own run id
    and its signed 'ctl', and equals the in-process run."""
    from auvhunt.fleet.launcher import free_port

    out = tmp_path / "listening"
    rc, so, se = finish(start(STATIC, out, "--listen", f"tcp/127.0.0.1:{free_port()}"), out)
    assert rc == 0, se
    info = json.loads((out / "nodes.json").read_text())
    assert info["run_id"].startswith("paper_static-0-")
    dist = Record.read(out / "record.msgpack")
    assert dist.ticks_bytes() == ah.run(load(STATIC)).record.ticks_bytes()
    m = json.loads((out / "metrics.json").read_text())
    assert m["foreign_ctl"] == 0  # no node refused the world's (signed) 'ctl'


@pytest.mark.timing
def test_network_faults_the_fleet_applies_itself_change_the_run_as_scripted(
        tmp_path: Path) -> None:
    """'delay', 'loss' and 'partition' with no netem and no root (real-time
    clock x10: a tick is 100 ms): agent 2's messages held 300 ms for 2 s from
    tick 10, agent 4's all lost for 1 s from tick 35, agent 6 cut off for 1 s
    from tick 50. Each makes only its agent late, in its window; the world
    records each start, and each node what it dropped or held."""
    scenario = write(tmp_path, STATIC.read_text() + """
[[faults]]
kind = "delay"
node = "agent 2"
delay_ms = 300.0
at_tick = 10
duration_s = 2.0

[[faults]]
kind = "loss"
node = "agent 4"
probability = 1.0
at_tick = 35
duration_s = 1.0

[[faults]]
kind = "partition"
nodes = ["agent 6"]
at_tick = 50
duration_s = 1.0
""")
    out = tmp_path / "out"
    rc, so, se = finish(start(scenario, out, *set_args(
        ["run.clock=realtime", "run.realtime_factor=10", "run.steps=64",
         "run.settle_steps=64"])), out)
    assert rc == 0, se
    m = json.loads((out / "metrics.json").read_text())
    began = [(e["tick"], e["kind"], e["node"]) for e in m["events"] if e["event"] == "net_fault"]
    assert began == [(10, "delay", "agent 2"), (35, "loss", "agent 4"),
                     (50, "partition", "agent 6")]
    late: dict[int, list[int]] = {}
    for e in m["events"]:  # tick 0 aside: a first command may miss it (start-up)
        if e["event"] == "command_late" and e["tick"] > 0:
            late.setdefault(e["agent"], []).append(e["tick"])
    assert set(late) == {2, 4, 6}, late
    assert 10 <= min(late[2]) and max(late[2]) <= 10 + 25 and len(late[2]) >= 10
    assert 35 <= min(late[4]) and max(late[4]) <= 35 + 14 and len(late[4]) >= 6
    assert 50 <= min(late[6]) and max(late[6]) <= 50 + 14 and len(late[6]) >= 6
    effects = {e["node"]: e for events in Record.read(out / "record.msgpack").footer[
        "node_events"].values() for e in events if e["event"] == "net_fault_effect"}
    assert effects["world"]["dropped"] >= 6 and effects["world"]["delayed"] >= 10
    assert effects["agent 6"]["dropped"] >= 6  # the world's and the channel's, cut off
    # and the world's telemetry has each start among its events
    tel = Record.read(out / "record.msgpack").footer["telemetry"]["events"]
    assert [e["tick"] for e in tel if e["event"] == "net_fault"] == [10, 35, 50]


@pytest.mark.parametrize("mode", ["plain", "secure"])
def test_record_bus_keeps_every_message_of_the_run_raw(tmp_path: Path, mode: str) -> None:
    """``launch --record-bus FILE``: read back with the ``mcap`` package, the
    file has the run's metadata, one ``/bus/truth`` per tick from tick 0,
    every agent's commands (msgpack that decodes as a Command), the
    observations, inboxes, outboxes and record entries, no ``ready`` (the
    command keys), and log times within the run; the record is still the
    in-process one. In secure mode it reads as the launcher."""
    from mcap.reader import make_reader

    from auvhunt.messages import Command

    out, mcap_path = tmp_path / "run", tmp_path / "bus.mcap"
    extra = []
    if mode == "secure":
        from auvhunt.fleet.secure import make_certs

        make_certs(tmp_path / "certs", 8)
        extra = ["--secure", str(tmp_path / "certs")]
    proc = start(STATIC, out, "--record-bus", str(mcap_path), *extra)
    rc, so, se = finish(proc, out)
    assert rc == 0, se
    assert re.search(r"recorded the bus to \S+bus.mcap: \d+ messages on \d+ keys, from tick 0",
                     so), so
    rec = Record.read(out / "record.msgpack")
    assert rec.ticks_bytes() == ah.run(load(STATIC)).record.ticks_bytes()
    with open(mcap_path, "rb") as fh:
        reader = make_reader(fh)
        meta = {m.name: m.metadata for m in reader.iter_metadata()}["auvhunt bus"]
        counts: dict[str, int] = {}
        times = []
        cmd3 = None
        for _schema, channel, message in reader.iter_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            times.append(message.log_time / 1e9)
            if channel.topic == "/bus/cmd/3" and cmd3 is None:
                cmd3 = Command.from_wire(message.data)
    assert meta["run_id"] == json.loads((out / "nodes.json").read_text())["run_id"]
    assert meta["scenario"] == "paper_static" and meta["seed"] == "0"
    n_ticks = len(rec.ticks) - 1  # the final entry is a state, not an exchange
    assert counts["/bus/truth"] == n_ticks and counts["/bus/rec"] == len(rec.ticks), counts
    for i in range(8):
        assert counts[f"/bus/cmd/{i}"] == n_ticks and counts[f"/bus/obs/{i}"] == n_ticks
        assert counts[f"/bus/tx/{i}"] == n_ticks and counts[f"/bus/inbox/{i}"] >= n_ticks
    assert not [t for t in counts if t.startswith("/bus/ready")], counts
    assert cmd3 is not None and (cmd3.agent, cmd3.tick) == (3, 0)
    foot = rec.footer
    assert foot is not None
    assert foot["first_tick_wall"] - 30 <= min(times) and max(times) <= foot["end_wall"] + 30


def test_record_bus_with_agents_sharing_processes(tmp_path: Path) -> None:
    """With ``--agents-per-process 4`` the fleet is 5 processes, not 11: the
    tap answers the start call once it has a link to each of them (it used
    to wait for 11 links and the start timed out), and the file has the
    batches (``/bus/obs/0-3``, ``/bus/cmd/4-7``) from tick 0."""

    out, mcap_path = tmp_path / "run", tmp_path / "bus.mcap"
    rc, so, se = finish(start(STATIC, out, "--record-bus", str(mcap_path),
                              "--agents-per-process", "4"), out)
    assert rc == 0, se
    assert re.search(r"recorded the bus to \S+bus.mcap: \d+ messages on \d+ keys, from tick 0",
                     so), so
    rec = Record.read(out / "record.msgpack")
    assert rec.ticks_bytes() == ah.run(load(STATIC)).record.ticks_bytes()
    counts = bus_counts(mcap_path)
    n_ticks = len(rec.ticks) - 1
    for part in ("obs/0-3", "obs/4-7", "cmd/0-3", "cmd/4-7", "tx/0-3", "tx/4-7"):
        assert counts[f"/bus/{part}"] == n_ticks, (part, counts)
