"""Multi-machine deployment: the fleet spread over hosts that this test makes.

Three hosts are Linux network namespaces on one switch (a bridge in a fourth
namespace), each with its own address, loopback and routing table, so a node
can reach another host only through the switch, as on a LAN. The nodes are
started by hand with ``auvhunt node`` as docs/distributed.md tells a user to,
or with one ``auvhunt launch --nodes PART`` per host: the world on one host,
the channel and the recorder on another with half the fleet, the rest of the
fleet on the third. Needs root (``ip netns``); every
namespace and process is removed when the test ends, pass or fail.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

import auvhunt as ah
from auvhunt.engine.record import Record
from auvhunt.fleet.bus import default_listen
from auvhunt.scenarios.schema import load
from tests.conftest import LONG_RUN, ROOT, STATIC, set_args

pytestmark = pytest.mark.process


def deployment(test: Callable[..., None]) -> Callable[..., None]:
    """A test of the deployment tier (``make test-deploy``), on the wall clock."""
    return pytest.mark.timing(pytest.mark.deploy(test))


ACOUSTIC = ROOT / "scenarios" / "acoustic_static.toml"
HOSTS = 3
PORT = 7447


def ip(*args: str) -> None:
    subprocess.run(["ip", *args], check=True, capture_output=True, timeout=10)


class Lan:
    """HOSTS namespaces, each joined by a veth pair to a bridge in a switch namespace."""

    def __init__(self, hosts: int = HOSTS) -> None:
        tag = f"ah{os.getpid() % 100000}"
        self.switch = f"{tag}sw"
        self.hosts = [f"{tag}h{k}" for k in range(hosts)]
        net = 1 + os.getpid() % 250
        self.addr = [f"10.231.{net}.{k + 1}" for k in range(hosts)]
        self.created: list[str] = []

    def up(self) -> None:
        for ns in (self.switch, *self.hosts):
            ip("netns", "add", ns)
            self.created.append(ns)
            ip("-n", ns, "link", "set", "lo", "up")
        ip("-n", self.switch, "link", "add", "br0", "type", "bridge")
        ip("-n", self.switch, "link", "set", "br0", "up")
        for k, ns in enumerate(self.hosts):
            # Created inside the switch, then one end moved to the host.
            ip("-n", self.switch, "link", "add", f"p{k}", "type", "veth", "peer", "name",
               "eth0", "netns", ns)
            ip("-n", self.switch, "link", "set", f"p{k}", "master", "br0", "up")
            ip("-n", ns, "addr", "add", f"{self.addr[k]}/24", "dev", "eth0")
            ip("-n", ns, "link", "set", "eth0", "up")

    def down(self) -> None:
        for ns in reversed(self.created):
            subprocess.run(["ip", "netns", "del", ns], capture_output=True, timeout=10)
        self.created.clear()

    def rx_bytes(self, k: int) -> int:
        out = subprocess.run(["ip", "netns", "exec", self.hosts[k], "cat",
                              "/sys/class/net/eth0/statistics/rx_bytes"],
                             check=True, capture_output=True, text=True, timeout=10)
        return int(out.stdout)


@pytest.fixture
def lan() -> Iterator[Lan]:
    yield from make_lan(HOSTS)


def make_lan(hosts: int) -> Iterator[Lan]:
    """A Lan of ``hosts`` namespaces, removed afterwards (skips without root)."""
    if os.geteuid() != 0 or shutil.which("ip") is None:
        pytest.skip("network namespaces need root and iproute2")
    net = Lan(hosts)
    try:
        net.up()
    except subprocess.CalledProcessError as exc:
        net.down()
        pytest.skip(f"cannot make network namespaces here: {exc.stderr!r}")
    try:
        yield net
    finally:
        net.down()


def net_ns(pid: int) -> str:
    return os.readlink(f"/proc/{pid}/ns/net")


def test_default_listen_is_loopback_only_for_a_fleet_on_one_machine() -> None:
    for connect in ([], ["tcp/127.0.0.1:7447"], ["tcp/localhost:7447"], ["tcp/[::1]:7447"],
                    ["tcp/127.0.0.1:7447#iface=lo"]):
        assert default_listen(connect) == ["tcp/127.0.0.1:0"], connect
    for connect in (["tcp/10.1.2.3:7447"], ["tcp/host-a:7447"],
                    ["tcp/127.0.0.1:7447", "tcp/[fd00::1]:7447"]):
        assert default_listen(connect) == ["tcp/0.0.0.0:0"], connect


class Fleet:
    """The nodes of one run started by hand on the hosts of a Lan, as a user
    would: the world on host 0 listening on its address, the channel, the
    recorder and the first half of the agents on host 1, the rest on host 2,
    each of these only connecting to the world (docs/distributed.md's recipe;
    a node connecting to another host listens on every interface by
    default). Every process is killed when the block ends."""

    def __init__(self, lan: Lan, out: Path, seed: int, overrides: tuple[str, ...] = (),
                 scenario: Path = STATIC, secure: Path | None = None,
                 run_key: str = "") -> None:
        self.lan, self.out = lan, out
        self.record = out / "record.msgpack"
        self.hub = f"{'tls' if secure else 'tcp'}/{lan.addr[0]}:{PORT}"
        self.run_id = f"lan-{seed}"
        self.run_key = run_key  # AUVHUNT_RUN_KEY of every node (docs/distributed.md)
        self.common = ["--scenario", str(scenario), "--run-id", self.run_id, "--seed",
                       str(seed), "--start-timeout", "30",
                       *set_args(overrides), *(["--secure", str(secure)] if secure else [])]
        half = load(scenario).fleet.count // 2
        self.plan = [(0, "world", ["--listen", self.hub]), (1, "channel", []),
                     (1, "recorder", ["--record", str(self.record)])]
        self.plan += [(1 if i < half else 2, "agent", ["--id", str(i)])
                      for i in range(2 * half)]
        self.procs: dict[str, subprocess.Popen] = {}

    def __enter__(self) -> Fleet:
        env = {k: v for k, v in os.environ.items()
               if k not in ("ZENOH_RUNTIME", "AUVHUNT_RUN_KEY")}
        if self.run_key:
            env["AUVHUNT_RUN_KEY"] = self.run_key
        try:
            for host, role, extra in self.plan:
                if role != "world":
                    extra = [*extra, "--connect", self.hub]
                name = f"{role}{extra[1] if role == 'agent' else ''}"
                with open(self.out / f"{name}.log", "wb") as log:
                    self.procs[name] = subprocess.Popen(
                        ["ip", "netns", "exec", self.lan.hosts[host], sys.executable, "-m",
                         "auvhunt", "node", role, *extra, *self.common],
                        cwd=ROOT, env=env, stdout=subprocess.DEVNULL, stderr=log,
                        start_new_session=True)
        except BaseException:
            self.kill()
            raise
        return self

    def __exit__(self, *exc: object) -> None:
        self.kill()

    def kill(self) -> None:
        for p in self.procs.values():
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait(timeout=10)

    def wait(self, names: list[str], timeout_s: float = 120) -> dict[str, int]:
        deadline = time.monotonic() + timeout_s
        rcs = {n: self.procs[n].wait(timeout=max(0.1, deadline - time.monotonic()))
               for n in names}
        logs = {n: (self.out / f"{n}.log").read_text(errors="replace")[-400:] for n in rcs}
        assert all(rc == 0 for rc in rcs.values()), (rcs, logs)
        return rcs

    def wait_for_tick(self, tick: int, timeout_s: float = 90) -> None:
        """Until the record holds ``tick`` ticks; the world must still run."""
        deadline = time.monotonic() + timeout_s
        while self.ticks_written() < tick:
            assert time.monotonic() < deadline, f"tick {tick} not reached"
            assert self.procs["world"].poll() is None, "the world ended early"
            time.sleep(0.05)

    def ticks_written(self) -> int:
        try:
            return len(Record.read(self.record).ticks)
        except (OSError, ValueError):
            return 0


@deployment
@pytest.mark.parametrize("scenario", [STATIC, ACOUSTIC], ids=["paper", "acoustic"])
def test_fleet_across_three_hosts_equals_the_in_process_run(scenario: Path, lan: Lan,
                                                            tmp_path: Path) -> None:
    seed = 3  # completes in both scenarios (acoustic seeds 1 and 2 do not)
    with Fleet(lan, tmp_path, seed, scenario=scenario) as fleet:
        # Each node really runs on its host: three network namespaces, none
        # ours (`ip netns exec` enters its namespace a moment after it starts;
        # the world waits for every node, so they are all still there).
        ours = net_ns(os.getpid())
        deadline = time.monotonic() + 10
        while any(net_ns(p.pid) == ours for p in fleet.procs.values()):
            assert time.monotonic() < deadline, "a node never left our namespace"
            time.sleep(0.01)
        spaces = {name: net_ns(p.pid) for name, p in fleet.procs.items()}
        assert len({spaces["world"], spaces["channel"], spaces["agent7"]}) == 3
        assert spaces["channel"] == spaces["agent0"] and spaces["agent4"] == spaces["agent7"]
        fleet.wait(list(fleet.procs))
    dist = Record.read(fleet.record)
    local = ah.run(load(scenario, [f"run.seed={seed}"])).record
    assert len(dist.ticks) == len(local.ticks) > 50
    assert dist.ticks_bytes() == local.ticks_bytes()
    assert dist.footer is not None and dist.footer["completion_step"] is not None
    # The hosts talked over the switch: the world's host alone heard every
    # agent's command each tick.
    assert lan.rx_bytes(0) > 100_000 and lan.rx_bytes(2) > 100_000


def launch_parts(lan: Lan, out: Path, parts: list[tuple[int, str, list[str]]],
                 common: list[str], timeout_s: float = 180,
                 scenario: Path = STATIC) -> list[tuple[int, str, str]]:
    """One `auvhunt launch --nodes PART` per host; (exit code, stdout, stderr) each."""
    env = {k: v for k, v in os.environ.items() if k != "ZENOH_RUNTIME"}
    procs: list[subprocess.Popen] = []
    try:
        for host, nodes, extra in parts:
            procs.append(subprocess.Popen(
                ["ip", "netns", "exec", lan.hosts[host], sys.executable, "-m",
                 "auvhunt", "launch", str(scenario), "--nodes", nodes, *extra, *common,
                 "--out", str(out / f"host{host}")],
                cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                start_new_session=True))
        outs = [p.communicate(timeout=timeout_s) for p in procs]
    finally:
        for p in procs:
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGKILL)
                p.communicate()
    return [(p.returncode, o[0], o[1]) for p, o in zip(procs, outs, strict=True)]


@deployment
def test_one_launch_per_host_runs_the_fleet(lan: Lan, tmp_path: Path) -> None:
    """The same deployment with one command per host, `auvhunt launch
    --nodes PART`: the world on host 0, channel, recorder and agents 0-3 on
    host 1, agents 4-7 on host 2. The record, written on host 1, is the
    in-process one, and the metrics are made there."""
    seed, hub = 3, f"tcp/{lan.addr[0]}:{PORT}"
    common = ["--seed", str(seed), "--run-id", f"parts-{seed}", "--start-timeout", "30"]
    parts = [(0, "world", ["--listen", hub]),
             (1, "channel,recorder,agents:0-3", ["--connect", hub]),
             (2, "agents:4-7", ["--connect", hub])]
    res = launch_parts(lan, tmp_path, parts, common)
    assert [r[0] for r in res] == [0, 0, 0], [r[2][-400:] for r in res]
    assert "ran agent 4, agent 5, agent 6, agent 7 of run parts-3 here" in res[2][1]
    dist = Record.read(tmp_path / "host1" / "record.msgpack")
    local = ah.run(load(STATIC, [f"run.seed={seed}"]))
    assert dist.ticks_bytes() == local.record.ticks_bytes()
    assert re.search(r"completed (safely )?at step", res[1][1])
    assert (tmp_path / "host1" / "metrics.json").exists()
    assert lan.rx_bytes(0) > 100_000 and lan.rx_bytes(2) > 100_000  # across the switch


@deployment
def test_firewalled_hosts_run_through_the_world_as_a_zenoh_router(lan: Lan,
                                                                  tmp_path: Path) -> None:
    """Hosts 1 and 2 cannot reach each other (blackhole routes), only host 0.
    As peers the fleet cannot start: the channel on host 1 and the agents on
    host 2 never meet, and the world says so. With the world's session a Zenoh
    router (`--cfg mode:"router"`) and every other node a client, all traffic
    goes through host 0, and the record is the in-process one."""
    ip("-n", lan.hosts[1], "route", "add", "blackhole", f"{lan.addr[2]}/32")
    ip("-n", lan.hosts[2], "route", "add", "blackhole", f"{lan.addr[1]}/32")
    hub = f"tcp/{lan.addr[0]}:{PORT}"
    seed = 4
    parts = [(0, "world", ["--listen", hub]),
             (1, "channel,recorder,agents:0-3", ["--connect", hub]),
             (2, "agents:4-7", ["--connect", hub])]
    peers = launch_parts(lan, tmp_path / "peer", parts,
                         ["--seed", str(seed), "--run-id", "fw-peer", "--start-timeout", "5"])
    assert peers[0][0] == 1 and "alive but not reaching" in peers[0][2], peers[0][2][-300:]
    routed = [(0, "world", ["--listen", hub, "--cfg", 'mode:"router"']),
              (1, "channel,recorder,agents:0-3", ["--connect", hub, "--cfg", 'mode:"client"']),
              (2, "agents:4-7", ["--connect", hub, "--cfg", 'mode:"client"'])]
    res = launch_parts(lan, tmp_path / "routed", routed,
                       ["--seed", str(seed), "--run-id", "fw-routed", "--start-timeout", "30"])
    assert [r[0] for r in res] == [0, 0, 0], [r[2][-300:] for r in res]
    dist = Record.read(tmp_path / "routed" / "host1" / "record.msgpack")
    local = ah.run(load(STATIC, [f"run.seed={seed}"]))
    assert dist.ticks_bytes() == local.record.ticks_bytes()


@deployment
def test_a_host_cut_off_mid_run_is_survived(lan: Lan, tmp_path: Path) -> None:
    """Host 2 (agents 4-7) loses its network at tick 30: its agents are marked
    lost together when their Zenoh lease (10 s) runs out, the rest of the
    fleet goes on to the end, and the record says who was lost and when.
    With the launcher's one rx worker per node instead of the node default
    (fleet/options.py, zenoh_runtime_node), the four links close one by one,
    10 s each, and the healthy agents give up waiting (60 s stall)."""
    seed = 0
    with Fleet(lan, tmp_path, seed, LONG_RUN) as fleet:
        fleet.wait_for_tick(30)
        ip("-n", lan.hosts[2], "link", "set", "eth0", "down")
        cut = time.monotonic()
        fleet.wait(["world", "channel", "recorder", "agent0", "agent1", "agent2", "agent3"])
        # one lease for all four links (10 s), not one after another (40 s)
        took = time.monotonic() - cut
        assert took < 30, took
    rec = Record.read(fleet.record)
    lost = [e for t in rec.ticks for e in t.events if e["event"] == "agent_lost"]
    assert sorted(e["agent"] for e in lost) == [4, 5, 6, 7]
    assert all(e["tick"] >= 30 for e in lost)
    assert rec.ticks[-1].active == [True] * 4 + [False] * 4
    assert rec.ticks[-1].tick > max(e["tick"] for e in lost)
    assert rec.footer is not None


@deployment
def test_a_vanished_world_ends_every_node_at_once(lan: Lan, tmp_path: Path) -> None:
    """The world's process dies at tick 30: every other node, on every host,
    ends within seconds, saying why, instead of at its 60 s stall timeout."""
    with Fleet(lan, tmp_path, 0, LONG_RUN) as fleet:
        fleet.wait_for_tick(30)
        world = fleet.procs.pop("world")
        os.killpg(world.pid, signal.SIGKILL)
        world.wait(timeout=10)
        killed = time.monotonic()
        rcs = {n: p.wait(timeout=60) for n, p in fleet.procs.items()}
        took = time.monotonic() - killed
    assert took < 20, took  # not the 60 s stall timeout
    logs = {n: (tmp_path / f"{n}.log").read_text(errors="replace") for n in rcs}
    for name, rc in rcs.items():
        assert rc == 1 and "the world node vanished before the end of the run" in logs[name], (
            name, rc, logs[name][-400:])
    assert Record.read(fleet.record).ticks  # the record so far stays readable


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
    if not lost:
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
