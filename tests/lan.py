"""Hosts for the deployment tests: Linux network namespaces on one switch (a
bridge in a namespace of its own), each with its own address, loopback and
routing table, so a node can reach another host only through the switch, as
on a LAN; a fleet started on them by hand with ``auvhunt node`` as
docs/distributed.md tells a user to, or with one ``auvhunt launch --nodes
PART`` per host. Needs root (``ip netns``); every namespace and process is
removed when the test ends, pass or fail (the ``lan`` fixture, tests/conftest.py).
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from auvhunt.engine.record import Record
from auvhunt.scenarios.schema import load
from tests.conftest import ROOT, STATIC, set_args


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
