"""The distributed runtime: a launched fleet is the in-process run, bit for
bit (whole, in parts, agents sharing processes, under the real-time clock
when nobody is late), and parts that do not fit are told. Real processes,
real Zenoh sessions, bounded waits; every test checks that no process it
caused is left running.
"""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import auvhunt as ah
from auvhunt.engine.record import Record
from auvhunt.scenarios.schema import load
from tests.conftest import ROOT, STATIC, set_args
from tests.fleet_run import (
    ACOUSTIC,
    REALTIME,
    finish,
    nodes_of,
    start,
    ticks_written,
    wait_for,
)

pytestmark = pytest.mark.process


@pytest.mark.parametrize("scenario", [STATIC, ACOUSTIC], ids=["paper", "acoustic"])
def test_launch_equals_run_bit_for_bit(scenario: Path, tmp_path: Path) -> None:
    for seed in (0, 1):  # two seeds; the other bit-identity tests here run one
        out = tmp_path / f"seed{seed}"
        rc, so, se = finish(start(scenario, out, "--seed", str(seed)), out)
        assert rc == 0, se
        dist = Record.read(out / "record.msgpack")
        local = ah.run(load(scenario, [f"run.seed={seed}"]))
        assert dist.ticks_bytes() == local.record.ticks_bytes(), (scenario.name, seed)
        m = json.loads((out / "metrics.json").read_text())
        ml = local.metrics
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
    first, *_ = so.splitlines()  # said as the run starts, before its summary
    assert first.startswith("launched 6 processes (world, channel, recorder, 8 agents in 3), "
                            "run ") and first.endswith(" ends it)"), so
    bad = subprocess.run([sys.executable, "-m", "auvhunt", "launch", str(ACOUSTIC),
                          "--agents-per-process", "0", "--out", str(tmp_path / "bad")],
                         capture_output=True, text=True, cwd=ROOT, timeout=60)
    assert bad.returncode == 2
    assert "--agents-per-process 0: give a whole number, 1 or more" in bad.stderr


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
    assert re.search(r"agent [4-7] \(on \S+\) runs another scenario than the world: run.seed: "
                     r"here 1, there 2 \(its scenario file, --set or --seed differ\)", sea), sea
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


def test_a_part_of_another_run_id_than_its_world_names_the_run_seen(tmp_path: Path) -> None:
    """A world of run 'other-run' listens where a part of run 'wrong-id'
    connects, and leaves (its own start timeout) before the part gives up:
    the part names the run it saw, not an empty endpoint."""
    import zenoh

    from auvhunt.fleet.launcher import free_port

    hub = f"tcp/127.0.0.1:{free_port()}"
    conf = zenoh.Config()
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("listen/endpoints", json.dumps([hub]))
    with zenoh.open(conf) as s:
        token = s.liveliness().declare_token("auvhunt/other-run/alive/world/0")
        proc = start(STATIC, tmp_path / "part", "--nodes", "agent:4", "--connect", hub,
                     "--run-id", "wrong-id", "--start-timeout", "4")
        for _ in range(150):  # until the part's session has come (15 s at most)
            if list(s.info.peers_zid()):
                break
            time.sleep(0.1)
        time.sleep(0.5)
        token.undeclare()
    rc, so, se = finish(proc, tmp_path / "part", timeout_s=45)
    assert rc == 1, se
    assert ("agent 4: no world node of run 'wrong-id' appeared within 4 s, but one of run "
            "'other-run' did: another --run-id?") in se, se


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
