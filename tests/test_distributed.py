"""The distributed runtime: real processes, real Zenoh sessions, bounded waits.

Every test checks that no process it caused is left running.
"""

from __future__ import annotations

import json
import math
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import msgpack
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import auvhunt as ah
from auvhunt.engine.record import Record
from auvhunt.scenarios.schema import load
from tests.conftest import LONG_RUN, ROOT, STATIC, set_args, write

ACOUSTIC = ROOT / "scenarios" / "acoustic_static.toml"
pytestmark = pytest.mark.process


def alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().split()[2] != "Z"
    except OSError:
        return False


def start(scenario: Path, out: Path, *extra: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "auvhunt", "launch", str(scenario),
                             "--out", str(out), *extra], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def wait_for(cond, timeout_s: float, what: str):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        v = cond()
        if v:
            return v
        time.sleep(0.05)
    raise AssertionError(f"timed out waiting for {what}")


def nodes_of(out: Path) -> dict[str, int]:
    p = out / "nodes.json"
    return json.loads(p.read_text())["nodes"] if p.exists() else {}


def ticks_written(out: Path) -> int:
    try:
        return len(Record.read(out / "record.msgpack").ticks)
    except (OSError, ValueError):
        return 0


def finish(proc: subprocess.Popen, out: Path, timeout_s: float = 120) -> tuple[int, str, str]:
    try:
        so, se = proc.communicate(timeout=timeout_s)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
        for pid in nodes_of(out).values():
            if alive(pid):
                os.kill(pid, signal.SIGKILL)
    return proc.returncode, so, se


@pytest.mark.parametrize("scenario", [STATIC, ACOUSTIC], ids=["paper", "acoustic"])
def test_launch_equals_run_bit_for_bit(scenario: Path, tmp_path: Path) -> None:
    for seed in (0, 1, 2):
        out = tmp_path / f"seed{seed}"
        rc, so, se = finish(start(scenario, out, "--seed", str(seed)), out)
        assert rc == 0, se
        dist = Record.read(out / "record.msgpack")
        local = ah.run(load(scenario, [f"run.seed={seed}"])).record
        assert dist.ticks_bytes() == local.ticks_bytes(), (scenario.name, seed)
        m = json.loads((out / "metrics.json").read_text())
        ml = ah.run(load(scenario, [f"run.seed={seed}"])).metrics
        for key in ("completion_step", "steps", "min_obstacle_distance_m", "path_length_m",
                    "heading_deflections", "formation", "channel", "estimation"):
            assert m[key] == ml[key], key
    # a clean run's logs say when each node joined and left it
    logs = sorted((out / "logs").glob("*.log"))
    assert len(logs) == 11
    for log in logs:
        text = log.read_text()
        assert "info: joined run " in text and "info: leaving run " in text, log.name


def test_agents_sharing_processes_equal_the_in_process_run(tmp_path: Path) -> None:
    """``--agents-per-process 3`` on the acoustic scenario (Kalman tracks, 8
    AUVs): 3 agent processes (0-2, 3-5, 6-7) beside the world, channel and
    recorder, each agent with its own keys, command key and token over its
    process's one session; the record is the in-process one, every agent is
    named with its process's pid in nodes.json, and a bad count is one line."""
    out = tmp_path / "grouped"
    rc, so, se = finish(start(ACOUSTIC, out, "--agents-per-process", "3"), out)
    assert rc == 0, se
    assert Record.read(out / "record.msgpack").ticks_bytes() == ah.run(
        load(ACOUSTIC)).record.ticks_bytes()
    pids = nodes_of(out)
    assert len(pids) == 11 and len(set(pids.values())) == 6, pids
    assert pids["agent 0"] == pids["agent 2"] != pids["agent 3"] == pids["agent 5"]
    assert sorted(p.name for p in (out / "logs").glob("agent*.log")) == [
        "agent0.log", "agent3.log", "agent6.log"]
    assert "launched 6 processes (world, channel, recorder, 8 agents in 3)" in so, so
    bad = subprocess.run([sys.executable, "-m", "auvhunt", "launch", str(ACOUSTIC),
                          "--agents-per-process", "0", "--out", str(tmp_path / "bad")],
                         capture_output=True, text=True, cwd=ROOT, timeout=60)
    assert bad.returncode == 2 and "--agents-per-process 0: give 1 or more" in bad.stderr


def test_launch_equals_run_bit_for_bit_with_the_comms_aware_extensions(tmp_path: Path) -> None:
    """Seed 0 at 50 % loss: AUV 1 goes silent and rejoins, AUV 4 keeps a
    relayed fix over the rejoin, and the ring spacing (by sonar) and margin
    act on every AUV; the fleet's record is the in-process one."""
    over = ["channel.loss_probability=0.5", "fleet.estimator=kalman",
            "controller.hap-iapf.comms_aware=true"]
    out = tmp_path / "fleet"
    rc, so, se = finish(start(STATIC, out, *set_args(over)), out)
    assert rc == 0, se
    dist = Record.read(out / "record.msgpack")
    local = ah.run(load(STATIC, over)).record
    assert dist.ticks_bytes() == local.ticks_bytes()
    assert json.loads((out / "metrics.json").read_text())["completed"]


def test_launch_equals_run_bit_for_bit_on_a_drawn_world_with_the_safety_layer(
        tmp_path: Path) -> None:
    """A world of the moving family, drawn from seed 1001 by every node alike,
    at 50 % loss, with the comms-aware HAP-IAPF and its safety layer: the
    fleet's record (contacts sensed by the world node, filtered in each
    agent process) is the in-process one, and so is the world it drew."""
    moving = ROOT / "scenarios" / "worlds_moving.toml"
    over = ["channel.loss_probability=0.5", "fleet.estimator=kalman",
            "controller.hap-iapf.comms_aware=true", "run.seed=1001"]
    out = tmp_path / "fleet"
    rc, so, se = finish(start(moving, out, *set_args(over)), out)
    assert rc == 0, se
    dist = Record.read(out / "record.msgpack")
    local = ah.run(load(moving, over))
    assert load(moving, over).fleet.safety_barrier
    assert dist.header["scenario"]["obstacles"] == local.record.header["scenario"]["obstacles"]
    assert dist.header["world_drawn"] == local.record.header["world_drawn"]
    assert len(dist.header["scenario"]["obstacles"]) == 10
    assert dist.ticks_bytes() == local.record.ticks_bytes()
    m = json.loads((out / "metrics.json").read_text())
    assert m["completed_safely"] == local.metrics["completed_safely"]
    assert m["safety"] == local.metrics["safety"]


@pytest.mark.timing
def test_an_agent_restarted_with_another_scenario_is_told_and_ends(tmp_path: Path) -> None:
    """Agent 7 runs apart (``--nodes agent:7``), is killed at about tick 20
    and started again with another seed. The world calls it back, sees the
    other scenario in its answer and refuses it: the restarted agent ends at
    once, exit 1, naming the difference; the rest of the fleet runs to the
    end without it."""
    from auvhunt.fleet.launcher import free_port

    hub = f"tcp/127.0.0.1:{free_port()}"
    a, b, c = tmp_path / "a", tmp_path / "b", tmp_path / "c"
    common = ("--run-id", "refuse-1", *set_args((*REALTIME, "run.steps=150",
                                                 "run.settle_steps=150")))
    pa = start(STATIC, a, "--seed", "1", "--nodes", "world,channel,recorder,agents:0-6",
               "--listen", hub, *common)
    pb = start(STATIC, b, "--seed", "1", "--nodes", "agent:7", "--connect", hub, *common)
    pc = None
    try:
        wait_for(lambda: ticks_written(a) >= 20, 60, "tick 20")
        os.kill(nodes_of(b)["agent 7"], signal.SIGKILL)
        finish(pb, b, timeout_s=30)
        started = time.monotonic()
        pc = start(STATIC, c, "--seed", "2", "--nodes", "agent:7", "--connect", hub, *common)
        rc, so, se = finish(pc, c, timeout_s=60)
        assert time.monotonic() - started < 10  # told, not left to wait
        ra, soa, sea = finish(pa, a)
    finally:
        for p in (pa, pb, pc):
            if p is not None and p.poll() is None:
                p.kill()
                p.communicate()
    assert rc == 1, se
    assert ("the world did not take this agent back: it runs another scenario than the "
            "world: run.seed") in se, se
    assert ra == 0, sea
    world = (a / "logs" / "world.log").read_text()
    assert "agent 7 answered the call back with another scenario" in world, world[-800:]
    m = json.loads((a / "metrics.json").read_text())
    assert m["auvs_lost"] == 1 and m["auvs_regained"] == 0 and m["live_auvs"] == 7


def test_a_fleet_launched_in_parts_equals_the_in_process_run(tmp_path: Path) -> None:
    """Two `auvhunt launch --nodes` commands, as on two machines (here both on
    loopback): one starts the world, channel, recorder and agents 0-3, the
    other agents 4-7. Together they are the fleet: the record is the
    in-process one, and each command says which nodes it ran."""
    from auvhunt.fleet.launcher import free_port

    hub = f"tcp/127.0.0.1:{free_port()}"
    a, b = tmp_path / "a", tmp_path / "b"
    common = ("--seed", "1", "--run-id", "parts-1")
    pa = start(STATIC, a, "--nodes", "world,channel,recorder,agents:0-3", "--listen", hub,
               *common)
    pb = start(STATIC, b, "--nodes", "agents:4-7", "--connect", hub, *common)
    rb, sob, seb = finish(pb, b)
    ra, soa, sea = finish(pa, a)
    assert (ra, rb) == (0, 0), (sea, seb)
    assert set(nodes_of(a)) == {"world", "channel", "recorder"} | {f"agent {i}" for i in range(4)}
    assert set(nodes_of(b)) == {f"agent {i}" for i in range(4, 8)}
    assert "ran agent 4, agent 5, agent 6, agent 7 of run parts-1 here" in sob
    assert not (b / "record.msgpack").exists()  # the record is where the recorder ran
    dist = Record.read(a / "record.msgpack")
    local = ah.run(load(STATIC, ["run.seed=1"]))
    assert dist.ticks_bytes() == local.record.ticks_bytes()
    m = json.loads((a / "metrics.json").read_text())
    assert m["completion_step"] == local.metrics["completion_step"] is not None
    assert re.search(r"completed (safely )?at step", soa)


def test_scenario_digest_follows_the_values_not_the_path(tmp_path: Path) -> None:
    from auvhunt.scenarios.schema import digest as scenario_digest

    copy = tmp_path / "elsewhere.toml"
    copy.write_text(STATIC.read_text())
    assert scenario_digest(load(copy)) == scenario_digest(load(STATIC))
    assert scenario_digest(load(STATIC, ["run.seed=1"])) != scenario_digest(load(STATIC))
    assert scenario_digest(load(STATIC, ["fleet.estimator=kalman"])) != scenario_digest(
        load(STATIC))


def test_parts_with_different_scenarios_are_stopped_before_the_first_tick(
        tmp_path: Path) -> None:
    """Two machines whose copies of the run differ (here the seed): each node
    answers the world's start call with its scenario's digest, and the world
    stops the run at once, naming a node of the other part, before any tick.
    Both launches fail, saying why."""
    from auvhunt.fleet.launcher import free_port

    hub = f"tcp/127.0.0.1:{free_port()}"
    a, b = tmp_path / "a", tmp_path / "b"
    pa = start(STATIC, a, "--nodes", "world,channel,recorder,agents:0-3", "--listen", hub,
               "--run-id", "mixed", "--seed", "1")
    pb = start(STATIC, b, "--nodes", "agents:4-7", "--connect", hub, "--run-id", "mixed",
               "--seed", "2")
    rb, _, seb = finish(pb, b, timeout_s=60)
    ra, _, sea = finish(pa, a, timeout_s=60)
    assert (ra, rb) == (1, 1), (sea, seb)
    assert re.search(r"agent [4-7] runs another scenario than the world: run.seed: here 1, "
                     r"there 2 \(its scenario file, --set or --seed differ\)", sea), sea
    assert "the world aborted the run: agent" in seb and "runs another scenario" in seb
    assert not Record.read(a / "record.msgpack").ticks  # stopped before the first tick


def test_a_part_whose_world_never_comes_ends_at_its_start_timeout(tmp_path: Path) -> None:
    """Agents started on a machine whose world is not there (wrong address,
    not started): they give up at the start timeout, not at the 60 s stall,
    and the launch names them together with the reason and the endpoint."""
    from auvhunt.fleet.launcher import free_port

    hub = f"tcp/127.0.0.1:{free_port()}"  # nobody listens there
    out = tmp_path / "part"
    proc = start(STATIC, out, "--nodes", "agents:4-5", "--connect", hub, "--run-id", "lonely",
                 "--start-timeout", "3")
    rc, so, se = finish(proc, out, timeout_s=45)  # well short of the stall timeout
    assert rc == 1, se
    assert (f"agent 4, agent 5: nothing listens at {hub} (within 3 s): is the world "
            "running there, and reachable from this machine?") in se
    assert "record so far" not in se  # no recorder ran here
    assert len(se.strip().splitlines()) == 1


def test_a_part_that_finds_a_listener_but_no_world_of_its_run_says_so(
        tmp_path: Path) -> None:
    """Something listens at the endpoint (here a bare Zenoh peer, as a world
    of another run would be), but no world of this run id comes: the message
    says that, not that nothing is there."""
    import zenoh

    from auvhunt.fleet.launcher import free_port

    hub = f"tcp/127.0.0.1:{free_port()}"
    conf = zenoh.Config()
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("listen/endpoints", json.dumps([hub]))
    with zenoh.open(conf):
        proc = start(STATIC, tmp_path / "part", "--nodes", "agent:4", "--connect", hub,
                     "--run-id", "wrong-id", "--start-timeout", "3")
        rc, so, se = finish(proc, tmp_path / "part", timeout_s=45)
    assert rc == 1, se
    assert (f"agent 4: something listens at {hub}, but no world node of run 'wrong-id' "
            "appeared there within 3 s: another --run-id?") in se, se


REALTIME = ("run.clock=realtime", "run.realtime_factor=10")  # 100 ms per tick


@pytest.mark.timing
def test_realtime_clock_keeps_pace_and_equals_lockstep_when_nobody_is_late(
        tmp_path: Path) -> None:
    """Under the real-time clock the world paces the ticks (100 ms each here,
    about 20 times what a tick takes); with every agent in time the record
    is the lockstep, in-process one."""
    out = tmp_path / "rt"
    rc, so, se = finish(start(STATIC, out, "--seed", "1",
                              *set_args((*REALTIME, "run.steps=40"))), out)
    assert rc == 0, se
    rec = Record.read(out / "record.msgpack")
    local = ah.run(load(STATIC, ["run.seed=1", "run.steps=40"])).record
    assert rec.ticks_bytes() == local.ticks_bytes()
    # tick k starts at t0 + k x 100 ms: 41 entries, the last tick starts 3.9 s in
    wall = rec.footer["end_wall"] - rec.footer["first_tick_wall"]
    assert wall >= (len(rec.ticks) - 2) * 0.1 - 0.01, wall
    m = json.loads((out / "metrics.json").read_text())
    assert (m["clock"], m["late_commands"], m["stale_commands"]) == ("realtime", 0, 0)
    assert "real-time clock x10: 0 late command(s), 0 stale" in so


def run_with_agent_3_stalled(out: Path, overrides: tuple[str, ...]) -> Record:
    """Launch the paper's static fleet, stop agent 3's process (SIGSTOP) at
    tick 20 for 1.5 s, let the run end; its record."""
    proc = start(STATIC, out, *set_args(overrides))
    nodes = wait_for(lambda: nodes_of(out), 30, "nodes.json")
    try:
        wait_for(lambda: ticks_written(out) >= 20, 60, "tick 20")
        os.kill(nodes["agent 3"], signal.SIGSTOP)
        time.sleep(1.5)
    finally:
        os.kill(nodes["agent 3"], signal.SIGCONT)
    rc, so, se = finish(proc, out)
    assert rc == 0, se
    return Record.read(out / "record.msgpack")


@pytest.mark.timing
def test_realtime_clock_holds_a_stalled_agents_command(tmp_path: Path) -> None:
    """Agent 3's process is stopped (SIGSTOP) for 1.5 s of a real-time run:
    the fleet does not wait for it. Each tick it misses is a command_late
    event, its AUV holds its last command meanwhile, the rest of the fleet
    goes on, and once resumed it catches up (its stale commands are counted
    and dropped) and drives its AUV again."""
    out = tmp_path / "rt"
    rec = run_with_agent_3_stalled(out, REALTIME)
    events = [e for t in rec.ticks for e in t.events  # held commands may touch
              if e["event"] not in ("collision", "safety_breach")]
    late = [e["tick"] for e in events if e["event"] == "command_late"]
    assert {e["agent"] for e in events} == {3} and {e["event"] for e in events} == {
        "command_late"}  # nobody lost, nobody else late
    assert len(late) >= 5 and late == list(range(late[0], late[-1] + 1))  # one stretch
    accel3 = [tuple(t.accel[6:8]) for t in rec.ticks if t.accel is not None]
    assert len({accel3[k] for k in range(late[0] - 1, late[-1] + 1)}) == 1  # held
    assert late[-1] + 5 < len(accel3) and accel3[late[-1] + 1] != accel3[late[-1]]  # back
    m = json.loads((out / "metrics.json").read_text())
    assert m["late_commands"] == len(late) and m["stale_commands"] >= 1


@pytest.mark.timing  # the real-time clock
def test_vehicle_watchdog_brakes_a_stalled_agents_auv(tmp_path: Path) -> None:
    """The same stall with `fleet.command_timeout_s = 3`: the AUV holds its
    last command while it is 1 or 2 s old, then brakes (-v / dt, within
    a_max) until its agent is back, and slows down meanwhile."""
    rec = run_with_agent_3_stalled(tmp_path / "rt", (*REALTIME, "fleet.command_timeout_s=3"))
    late = [e["tick"] for t in rec.ticks for e in t.events if e["agent"] == 3]
    assert len(late) >= 8 and late == list(range(late[0], late[-1] + 1))
    ticks = {t.tick: t for t in rec.ticks}
    last = ticks[late[0] - 1].accel[6:8]
    for k in late:
        accel, vel = ticks[k].accel[6:8], ticks[k].vel[6:8]
        if k - late[0] + 1 < 3:  # its command is 1 or 2 s old: held
            assert accel == last, k
        else:  # 3 s or more: the watchdog brakes
            assert accel == pytest.approx([-vel[0], -vel[1]]), k  # dt = 1 s
    speed = [float(np.hypot(*ticks[k].vel[6:8])) for k in (late[0] + 2, late[-1] + 1)]
    assert speed[1] < speed[0] - 1.0, speed


def test_launch_equals_run_with_fading_and_shadowing(tmp_path: Path) -> None:
    """The channel node draws the same fades as the in-process channel (a
    quiet modem, SL 95 dB, so that the fades lose packets)."""
    fades = ("channel.source_level_db=95", "channel.fading=rayleigh",
             "channel.shadowing_std_db=4")
    rc, so, se = finish(start(ACOUSTIC, tmp_path, "--seed", "2", *set_args(fades)), tmp_path)
    assert rc == 0, se
    dist = Record.read(tmp_path / "record.msgpack")
    local = ah.run(load(ACOUSTIC, ["run.seed=2", *fades]))
    assert dist.ticks_bytes() == local.record.ticks_bytes()
    plain = ah.run(load(ACOUSTIC, ["run.seed=2", fades[0]]))
    assert local.metrics["channel"]["lost_snr"] > plain.metrics["channel"]["lost_snr"] + 50


def test_one_process_per_node_and_none_left(tmp_path: Path) -> None:
    out = tmp_path / "run"
    # the real-time clock keeps the fleet up for 4 s: a lockstep run of 40
    # ticks can end between the first tick written and the look at the pids
    proc = start(STATIC, out, "--set", "run.steps=40", *set_args(REALTIME))
    nodes = wait_for(lambda: nodes_of(out), 30, "nodes.json")
    assert set(nodes) == {"world", "channel", "recorder"} | {f"agent {i}" for i in range(8)}
    pids = list(nodes.values())
    assert len(set(pids)) == 11 and os.getpid() not in pids
    wait_for(lambda: ticks_written(out) >= 1, 60, "the first tick")
    assert all(alive(p) for p in pids)
    rc, so, se = finish(proc, out)
    assert rc == 0, se
    assert "launched 11 processes" in so
    assert not any(alive(p) for p in pids)


def test_sigkill_one_agent_at_tick_30(tmp_path: Path) -> None:
    out = tmp_path / "run"
    # LONG_RUN: once the paper's run ended before the kill (8 live AUVs).
    proc = start(STATIC, out, *set_args(LONG_RUN))
    nodes = wait_for(lambda: nodes_of(out), 30, "nodes.json")
    wait_for(lambda: ticks_written(out) >= 30, 90, "tick 30")
    os.kill(nodes["agent 3"], signal.SIGKILL)
    rc, so, se = finish(proc, out)
    assert rc == 0, se
    m = json.loads((out / "metrics.json").read_text())
    assert m["live_auvs"] == 7
    lost = [e for e in m["events"] if e["event"] == "agent_lost"]
    assert [e["agent"] for e in lost] == [3] and lost[0]["tick"] >= 30
    rec = Record.read(out / "record.msgpack")
    assert not rec.ticks[-1].active[3] and rec.ticks[-1].tick > lost[0]["tick"]
    assert not any(alive(p) for p in nodes.values())


@pytest.mark.parametrize("node", ["channel", "recorder"])
def test_losing_the_channel_or_recorder_stops_the_run_at_once(node: str, tmp_path: Path) -> None:
    out = tmp_path / "run"
    proc = start(STATIC, out, *set_args(LONG_RUN))
    nodes = wait_for(lambda: nodes_of(out), 30, "nodes.json")
    wait_for(lambda: ticks_written(out) >= 30, 90, "tick 30")
    os.kill(nodes[node], signal.SIGKILL)
    killed = time.monotonic()
    rc, so, se = finish(proc, out)
    assert rc == 1
    assert time.monotonic() - killed < 15  # not the nodes' 60 s stall timeout
    assert f"the {node} node vanished at tick" in se and "record so far" in se
    assert ticks_written(out) >= 30  # what was recorded stays readable
    assert not any(alive(p) for p in nodes.values())


def test_missing_node_is_named_within_the_start_timeout(tmp_path: Path) -> None:
    from auvhunt.fleet.launcher import launch
    sc = load(STATIC)
    t0 = time.monotonic()
    res = launch(sc, tmp_path, start_timeout_s=3.0, skip=("agent 5",))
    took = time.monotonic() - t0
    assert res.world_rc == 1
    assert "missing agent 5" in res.errors["world"]
    assert took < 3.0 + 12.0
    assert not any(alive(p) for p in res.nodes.values())


def test_free_port_is_below_the_ephemeral_range() -> None:
    import socket

    from auvhunt.fleet.endpoints import ephemeral_low, free_port
    for _ in range(20):
        port = free_port()
        assert 10000 <= port < ephemeral_low()
        with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
            s.bind(("127.0.0.1", port))  # free indeed


def test_world_that_cannot_listen_stops_the_fleet_at_once(tmp_path: Path, monkeypatch) -> None:
    import socket

    from auvhunt.fleet import launcher
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        monkeypatch.setattr(launcher, "free_port", lambda: taken.getsockname()[1])
        t0 = time.monotonic()
        res = launcher.launch(load(STATIC), tmp_path, start_timeout_s=20.0)
        took = time.monotonic() - t0
    assert res.world_rc != 0
    assert "Address already in use" in res.errors["world"]
    assert took < 15.0  # not the agents' 20 s start timeout, nor the per-node waits
    assert not any(alive(p) for p in res.nodes.values())


@pytest.mark.timing
def test_ctrl_c_stops_every_node_and_keeps_the_record(tmp_path: Path) -> None:
    out = tmp_path / "run"
    proc = start(STATIC, out)
    nodes = wait_for(lambda: nodes_of(out), 30, "nodes.json")
    wait_for(lambda: ticks_written(out) >= 10, 90, "tick 10")
    t0 = time.monotonic()
    proc.send_signal(signal.SIGINT)
    rc, so, se = finish(proc, out, timeout_s=10)
    assert time.monotonic() - t0 < 5.0
    assert rc == 130 and "record so far" in se
    assert not any(alive(p) for p in nodes.values())
    assert ticks_written(out) >= 10
    m = json.loads((out / "metrics.json").read_text())  # the metrics so far, marked
    assert m["partial"] is True and m["steps"] >= 9 and "metrics so far (partial)" in se


@pytest.mark.timing
@pytest.mark.parametrize("how", ["hangup", "launcher killed"])
def test_a_dropped_session_or_a_killed_launcher_leaves_no_node(tmp_path: Path,
                                                              how: str) -> None:
    """An ssh session that drops sends the launcher SIGHUP: it stops every
    node and writes the metrics so far (partial), as Ctrl-C does. Killed
    outright (SIGKILL: no handler runs), it still takes its nodes with it:
    each dies with the process that started it."""
    out = tmp_path / "run"
    proc = start(STATIC, out, *set_args(LONG_RUN))
    nodes = wait_for(lambda: nodes_of(out), 30, "nodes.json")
    wait_for(lambda: ticks_written(out) >= 10, 90, "tick 10")
    proc.send_signal(signal.SIGHUP if how == "hangup" else signal.SIGKILL)
    rc, _, _ = finish(proc, out, timeout_s=10)
    wait_for(lambda: not any(alive(p) for p in nodes.values()), 5, "every node gone")
    if how == "hangup":
        assert rc == 130
        assert json.loads((out / "metrics.json").read_text())["partial"] is True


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
    proc = start(STATIC, out, *set_args(LONG_RUN))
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


def bus_counts(mcap_path: Path) -> dict[str, int]:
    """Messages per topic of a ``--record-bus`` file."""
    from mcap.reader import make_reader

    counts: dict[str, int] = {}
    with open(mcap_path, "rb") as fh:
        for _schema, channel, _message in make_reader(fh).iter_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
    return counts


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
