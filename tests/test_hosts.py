"""Multi-machine deployment: the fleet spread over hosts that this test makes.

Three hosts are Linux network namespaces on one switch (a bridge in a fourth
namespace), each with its own address, loopback and routing table, so a node
can reach another host only through the switch, as on a LAN. The nodes are
started by hand with ``auvhunt node`` as docs/distributed.md tells a user to,
or with one ``auvhunt launch --nodes PART`` per host: the world on one host,
the channel and the recorder on another with half the fleet, the rest of the
fleet on the third. Needs root (``ip netns``); every
namespace and process is removed when the test ends, pass or fail. The
hosts and the fleet on them: tests/lan.py; outages: tests/test_host_outages.py.
"""

from __future__ import annotations

import os
import re
import signal
import time
from pathlib import Path

import pytest

import auvhunt as ah
from auvhunt.engine.record import Record
from auvhunt.fleet.bus import default_listen
from auvhunt.scenarios.schema import load
from tests.conftest import LONG_RUN, STATIC
from tests.lan import (
    ACOUSTIC,
    PORT,
    Fleet,
    Lan,
    deployment,
    ip,
    launch_parts,
    net_ns,
)

pytestmark = pytest.mark.process


def test_default_listen_is_loopback_only_for_a_fleet_on_one_machine() -> None:
    for connect in ([], ["tcp/127.0.0.1:7447"], ["tcp/localhost:7447"], ["tcp/[::1]:7447"],
                    ["tcp/127.0.0.1:7447#iface=lo"]):
        assert default_listen(connect) == ["tcp/127.0.0.1:0"], connect
    for connect in (["tcp/10.1.2.3:7447"], ["tcp/host-a:7447"],
                    ["tcp/127.0.0.1:7447", "tcp/[fd00::1]:7447"]):
        assert default_listen(connect) == ["tcp/0.0.0.0:0"], connect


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

