"""Deployment tests of outages: a host's link down for a while under the
lockstep and the real-time clock, scripted link cuts (``[[faults]]``), a host
whose link returns and a host killed and started again, on hosts that the
test makes (tests/lan.py)."""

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
from tests.conftest import LONG_RUN, ROOT, STATIC, set_args
from tests.lan import (
    PORT,
    Fleet,
    Lan,
    deployment,
    ip,
    launch_parts,
)

pytestmark = pytest.mark.process


@deployment
def test_a_short_outage_delays_the_run_but_changes_nothing(lan: Lan, tmp_path: Path) -> None:
    """Host 2's link goes down for 3 s at tick 30, less than the Zenoh lease:
    TCP holds what was sent, the lockstep waits, and the record is still the
    in-process one bit for bit (no node decides anything on wall-clock time)."""
    seed = 2
    with Fleet(lan, tmp_path, seed, LONG_RUN) as fleet:
        fleet.wait_for_tick(30)
        ip("-n", lan.hosts[2], "link", "set", "eth0", "down")
        time.sleep(3.0)
        assert fleet.procs["world"].poll() is None  # the outage fell inside the run
        during = fleet.ticks_written()
        ip("-n", lan.hosts[2], "link", "set", "eth0", "up")
        fleet.wait(list(fleet.procs))
    dist = Record.read(fleet.record)
    assert during < len(dist.ticks)
    local = ah.run(load(STATIC, [f"run.seed={seed}", *LONG_RUN])).record
    assert not [e for t in dist.ticks for e in t.events]  # nobody was lost
    assert dist.ticks_bytes() == local.ticks_bytes()


@deployment
def test_under_the_realtime_clock_a_host_outage_delays_only_its_own_agents(
        lan: Lan, tmp_path: Path) -> None:
    """The outage of the lockstep test above under the real-time clock (100 ms
    ticks): the fleet does not wait for host 2. Its agents 4-7 are late for
    the ticks the link is down, their AUVs hold their commands meanwhile,
    nobody else is late, nobody is lost, and once the link is back they
    drive their AUVs again."""
    with Fleet(lan, tmp_path, 0, ("run.clock=realtime", "run.realtime_factor=10")) as fleet:
        fleet.wait_for_tick(20)
        ip("-n", lan.hosts[2], "link", "set", "eth0", "down")
        time.sleep(1.0)
        ip("-n", lan.hosts[2], "link", "set", "eth0", "up")
        fleet.wait(list(fleet.procs), timeout_s=180)
    rec = Record.read(fleet.record)
    # AUVs holding stale commands may touch (safety events); nobody is lost
    events = [e for t in rec.ticks for e in t.events
              if e["event"] not in ("collision", "safety_breach")]
    assert {e["event"] for e in events} == {"command_late"}, events[:5]
    late = {i: sorted(e["tick"] for e in events if e["agent"] == i) for i in range(8)}
    assert all(not late[i] for i in range(4)), late  # host 1's agents kept up
    for i in range(4, 8):
        ticks = late[i]
        assert len(ticks) >= 5 and ticks == list(range(ticks[0], ticks[-1] + 1)), (i, ticks)
        accel = [tuple(t.accel[2 * i:2 * i + 2]) for t in rec.ticks if t.accel]
        assert len({accel[k] for k in range(ticks[0] - 1, ticks[-1] + 1)}) == 1  # held
        assert accel[ticks[-1] + 1] != accel[ticks[-1]]  # back in control


def cut_scenario(lan: Lan, folder: Path, duration_s: float) -> Path:
    """paper_static with a scripted cut of host 2's link at tick 30."""
    text = (ROOT / "scenarios" / "paper_static.toml").read_text()
    text += (f'\n[[faults]]\nkind = "cut"\nnetns = "{lan.hosts[2]}"\ndevice = "eth0"\n'
             f"at_tick = 30\nduration_s = {duration_s}\n")
    scenario = folder / "cut.toml"
    scenario.write_text(text)
    return scenario


@deployment
@pytest.mark.parametrize("clock", ["lockstep", "realtime"])
def test_a_scripted_link_cut_is_a_stall_in_the_footer_metrics_and_logs(
        clock: str, lan: Lan, tmp_path: Path) -> None:
    """A deployment test as a scenario file: ``[[faults]]`` cuts host 2's link
    (agents 4-7) for 2 s at tick 30, carried out by the launcher of the
    world's host. The world's telemetry names the stall and the agents it
    waited for, host by host, in the record's footer, metrics.json and the
    world's log. In lockstep the ticks stay the in-process ones bit for bit."""
    seed = 0
    run = [*LONG_RUN] if clock == "lockstep" else [
        "run.clock=realtime", "run.realtime_factor=10", "run.steps=100",
        "run.settle_steps=100"]
    scenario = cut_scenario(lan, tmp_path, 2.0)
    hub = f"tcp/{lan.addr[0]}:{PORT}"
    common = ["--seed", str(seed), "--run-id", f"cut-{clock}", "--start-timeout", "30",
              *set_args(run)]
    parts = [(0, "world,channel,recorder", ["--listen", hub]),
             (1, "agents:0-3", ["--connect", hub]), (2, "agents:4-7", ["--connect", hub])]
    res = launch_parts(lan, tmp_path, parts, common, scenario=scenario)
    assert [r[0] for r in res] == [0, 0, 0], [r[2][-400:] for r in res]
    out = tmp_path / "host0"
    m = json.loads((out / "metrics.json").read_text())
    cut = [e for e in m["faults"] if e["kind"] == "cut"]
    assert [e["event"] for e in cut] == ["fault", "fault_end"] and cut[0]["tick"] >= 30
    stalls = m["network"]["stalls"]
    assert stalls, m["network"]
    big = max(stalls, key=lambda e: e["wall_s"])
    # the stall begins once the link is down (the event's tick: the world's
    # when ``ip`` was done)
    assert 30 <= big["tick"] <= cut[0]["tick"] + 3 and big["wall_s"] >= 1.0, (big, cut)
    # what held the fleet back: some or all of host 2's agents, none of host
    # 1's (their commands came late too, their inboxes waiting for host 2's
    # packets: the channel saw the cause first)
    waited = {int(a.split()[1]) for a in big.get("channel_waited_for") or big["waited_for"]}
    assert cut[0]["at_tick"] == 30 <= cut[0]["tick"]
    hosts = m["network"]["by_host"]
    # Under load Zenoh may drop host 2's sessions during the cut: its AUVs are
    # then lost and re-admitted once the link is back. Either way only host
    # 2's AUVs are lost, and each of them comes back.
    lost = {e["agent"] for e in m["events"] if e["event"] == "agent_lost"}
    regained = {e["agent"] for e in m["events"] if e["event"] == "agent_regained"}
    assert lost <= {4, 5, 6, 7} and regained == lost, (lost, regained)
    # the stall is host 2's, whether its agents were lost while the world
    # waited for them (their lease ran out) or their commands came late
    # (what the channel itself reported, should it not name the cause)
    foot = Record.read(out / "record.msgpack").footer or {}
    assert waited and waited <= {4, 5, 6, 7}, (stalls, foot.get("node_events"))
    assert hosts[lan.addr[2]]["stalls"] >= 1 and hosts[lan.addr[1]]["stalls"] == 0, hosts
    assert hosts[lan.addr[2]]["stalled_s"] >= 1.0
    if clock == "lockstep" and not lost:  # the commands it waited for came after the cut
        assert hosts[lan.addr[2]]["arrival_max_ms"] > 1000.0 > hosts[lan.addr[1]][
            "arrival_max_ms"]
    rec = Record.read(out / "record.msgpack")
    assert rec.footer is not None and any(
        (e["event"], e["tick"], e["wall_s"]) == ("stall", big["tick"], big["wall_s"])
        for e in rec.footer["telemetry"]["events"])
    log = (out / "logs" / "world.log").read_text()
    assert re.search(r"Z auvhunt node world 0: event: stall at ticks \d+-\d+: \d\.\d\d s", log)
    assert (out / "telemetry.jsonl").stat().st_size > 0
    if clock == "lockstep":
        local = ah.run(load(scenario, [f"run.seed={seed}", *run])).record
        assert rec.ticks_bytes() == local.ticks_bytes()
    elif not lost:
        late = {e["agent"] for t in rec.ticks for e in t.events
                if e["event"] == "command_late"}
        assert late == {4, 5, 6, 7}, late


REJOIN_RUN = ("run.clock=realtime", "run.realtime_factor=10", "run.steps=400",
              "run.settle_steps=400")  # 40 s of 100 ms ticks
# 40 s of 200 ms ticks: when host 2's links come back, the handshakes of its
# four sessions with every other node take the two cores that all three
# hosts share: healthy commands came 17-72 ms after the tick's start (tick
# 186 at factor 10, docs/distributed.md); with 100 ms
# ticks that once made a healthy agent late, an artefact of one machine
# playing three. 200 ms ticks leave room for it.
LINK_RUN = ("run.clock=realtime", "run.realtime_factor=5", "run.steps=200",
            "run.settle_steps=200")


def rejoin_facts(out: Path) -> tuple[dict, list[dict], dict[int, list[int]]]:
    """metrics.json, the record's loss and re-admission events, and the
    ticks each agent was late in."""
    m = json.loads((out / "metrics.json").read_text())
    rec = Record.read(out / "record.msgpack")
    events = [e for t in rec.ticks for e in t.events
              if e["event"] in ("agent_lost", "agent_regained")]
    late: dict[int, list[int]] = {i: [] for i in range(8)}
    for t in rec.ticks:
        for e in t.events:
            if e["event"] == "command_late":
                late[e["agent"]].append(e["tick"])
    return m, events, late


@deployment
def test_a_host_whose_link_returns_is_re_admitted_and_stalls_only_itself(
        lan: Lan, tmp_path: Path) -> None:
    """Host 2 (agents 4-7) loses its link for 15 s under the real-time clock
    (a scripted cut, carried out by host 0's launcher): its agents are late,
    then lost when the Zenoh lease runs out; they wait for the world instead
    of ending, and once the link is back the world calls them back: active
    again (``agent_regained``), driving their AUVs to the end, exit 0 on
    every host. Agents 0-3 (host 1) are never late, through the cut, the
    loss and the links' return (200 ms ticks: see LINK_RUN), and ``by_host``
    charges every stall to host 2 alone."""
    scenario = cut_scenario(lan, tmp_path, 15.0)
    hub = f"tcp/{lan.addr[0]}:{PORT}"
    common = ["--seed", "0", "--run-id", "cut-15", "--start-timeout", "30",
              *set_args(LINK_RUN)]
    parts = [(0, "world,channel,recorder", ["--listen", hub]),
             (1, "agents:0-3", ["--connect", hub]), (2, "agents:4-7", ["--connect", hub])]
    res = launch_parts(lan, tmp_path, parts, common, scenario=scenario)
    assert [r[0] for r in res] == [0, 0, 0], [r[2][-600:] for r in res]
    m, events, late = rejoin_facts(tmp_path / "host0")
    lost = {e["agent"]: e["tick"] for e in events if e["event"] == "agent_lost"}
    back = {e["agent"]: e["tick"] for e in events if e["event"] == "agent_regained"}
    assert sorted(lost) == sorted(back) == [4, 5, 6, 7], events
    assert all(lost[i] < back[i] < 190 for i in lost), events
    assert all(late[i] == [] for i in range(4)), {i: late[i][:5] for i in range(4)}
    assert all(len(late[i]) > 10 for i in range(4, 8)), late  # host 2 was
    hosts = m["network"]["by_host"]
    assert hosts[lan.addr[2]]["stalls"] >= 1, hosts
    assert hosts[lan.addr[1]]["stalls"] == 0 and hosts[lan.addr[0]]["stalls"] == 0, hosts
    assert m["auvs_regained"] == 4, m.get("auvs_regained")
    assert ("AUVs lost during the run: 4, re-admitted: 4; active at the end: 8 of 8"
            in res[0][1]), res[0][1]
    log = (tmp_path / "host2" / "logs" / "agent4.log").read_text()
    assert "called back by the world" in log, log[-800:]
    world = (tmp_path / "host0" / "logs" / "world.log").read_text()
    assert re.search(r"agent 4 re-admitted at tick \d+", world), world[-800:]


@deployment
def test_a_host_killed_and_restarted_with_the_same_run_id_is_re_admitted(
        lan: Lan, tmp_path: Path) -> None:
    """Host 2's launcher (agents 4-7) is killed at about tick 40 and started
    again with the same run id: its AUVs are lost, then active again, and
    the restarted part ends with exit 0."""
    hub = f"tcp/{lan.addr[0]}:{PORT}"
    # 30 s of 100 ms ticks: the part is back by about tick 100
    common = ["--seed", "0", "--run-id", "restart-1", "--start-timeout", "30",
              *set_args(REJOIN_RUN[:2] + ("run.steps=300", "run.settle_steps=300"))]
    env = {k: v for k, v in os.environ.items() if k != "ZENOH_RUNTIME"}

    def part(host: int, nodes: str, extra: list[str], out: str) -> subprocess.Popen:
        return subprocess.Popen(
            ["ip", "netns", "exec", lan.hosts[host], sys.executable, "-m", "auvhunt", "launch",
             str(STATIC), "--nodes", nodes, *extra, *common, "--out", str(tmp_path / out)],
            cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
            start_new_session=True)
    procs = [part(0, "world,channel,recorder,agents:0-3", ["--listen", hub], "host0"),
             part(2, "agents:4-7", ["--connect", hub], "host2")]
    try:
        record = tmp_path / "host0" / "record.msgpack"
        deadline = time.monotonic() + 90
        while not (record.exists() and len(Record.read(record).ticks) >= 40):
            assert time.monotonic() < deadline and procs[0].poll() is None
            time.sleep(0.2)
        os.killpg(procs[1].pid, signal.SIGKILL)
        procs[1].communicate()
        time.sleep(2.0)
        procs.append(part(2, "agents:4-7", ["--connect", hub], "host2-again"))
        outs = [procs[0].communicate(timeout=120), procs[2].communicate(timeout=60)]
    finally:
        for p in procs:
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGKILL)
                p.communicate()
    assert procs[0].returncode == 0 and procs[2].returncode == 0, [o[1][-600:] for o in outs]
    m, events, late = rejoin_facts(tmp_path / "host0")
    lost = {e["agent"]: e["tick"] for e in events if e["event"] == "agent_lost"}
    back = {e["agent"]: e["tick"] for e in events if e["event"] == "agent_regained"}
    assert sorted(lost) == sorted(back) == [4, 5, 6, 7], events
    assert all(40 <= lost[i] < back[i] for i in lost), events
    assert m["auvs_regained"] == 4
