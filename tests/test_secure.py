"""Secure mode across hosts: who may join a fleet, and what each may put.

Three hosts run the fleet as in tests/test_hosts.py (network namespaces on
one switch, tests/lan.py); a fourth runs tests/intruder.py, which attacks the run for its
whole length: commands for AUV 3, inboxes with a ghost packet, a ``ctl``
abort, a forged ``truth``. In secure mode an intruder without a certificate
of the fleet's CA gets no link; one holding agent 2's certificate or the
viewer's gets a link but none of those puts through, and the record is the
in-process one bit for bit. In plain mode the same attacks reach the nodes,
are counted and crash nothing. Needs root; every namespace and process is
removed when the test ends.
"""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

import auvhunt as ah
from auvhunt.engine.record import Record
from auvhunt.fleet.secure import make_certs
from auvhunt.scenarios.schema import load
from tests.conftest import ROOT, STATIC
from tests.lan import PORT, Fleet, Lan, deployment, make_lan

pytestmark = pytest.mark.process
INTRUDER = 3  # the host index of the intruder
RUN = ("run.steps=300", "run.settle_steps=300")  # all 300 ticks, under attack
ATTACK_S = 20.0  # the intruders' time: from before the fleet's start to after its end


@pytest.fixture
def lan4() -> Iterator[Lan]:
    yield from make_lan(4)


def attack(lan: Lan, fleet: Fleet, identity: str, certs: Path, seconds: float
           ) -> subprocess.Popen:
    proto = "tcp" if identity == "plain" else "tls"
    return subprocess.Popen(
        ["ip", "netns", "exec", lan.hosts[INTRUDER], sys.executable, str(ROOT / "tests" /
         "intruder.py"), "--connect", f"{proto}/{lan.addr[0]}:{PORT}", "--address",
         lan.addr[INTRUDER], "--run-id", fleet.run_id, "--identity", identity,
         "--certs", str(certs), "--seconds", str(seconds)],
        cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        start_new_session=True, env={**os.environ, "PYTHONPATH": str(ROOT),
                                     "RUST_LOG": "warn"})


def results(procs: dict[str, subprocess.Popen]) -> dict[str, dict]:
    out = {}
    for name, p in procs.items():
        try:
            so, se = p.communicate(timeout=60)
        finally:
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGKILL)
                p.communicate()
        assert p.returncode == 0, (name, se[-600:])
        out[name] = {**json.loads(so.strip().splitlines()[-1]), "stderr": se[-1500:]}
    return out


@deployment
def test_secure_mode_keeps_outsiders_out_and_insiders_to_their_keys(
        lan4: Lan, tmp_path: Path) -> None:
    certs, stranger = tmp_path / "certs", tmp_path / "stranger"
    make_certs(certs, 8)
    make_certs(stranger, 8)  # a CA the fleet does not know, with an agent-2 of its own
    seed = 3
    attackers: dict[str, subprocess.Popen] = {}
    fleet = Fleet(lan4, tmp_path, seed, RUN, secure=certs)
    try:
        # the intruders are there from before the start to after the end
        for name, ident, folder in (("no certificate", "none", certs),
                                    ("another CA", "agent-2", stranger),
                                    ("agent 2", "agent-2", certs),
                                    ("viewer", "viewer", certs)):
            attackers[name] = attack(lan4, fleet, ident, folder, ATTACK_S)
        with fleet:
            fleet.wait(list(fleet.procs), timeout_s=180)
        got = results(attackers)
    finally:
        for p in attackers.values():
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGKILL)
    for name in ("no certificate", "another CA"):
        assert got[name]["peers"] == 0, (name, got[name])   # no link at all
        assert sum(got[name]["received"].values()) == 0, (name, got[name])
    for name in ("agent 2", "viewer"):
        assert got[name]["peers"] >= 1 and got[name]["puts"] > 100, (name, got[name]["stderr"])
    # each reads what its certificate may read, and nothing else
    a2, viewer = got["agent 2"]["received"], got["viewer"]["received"]
    assert a2["obs/2"] > 10 and a2["inbox/2"] > 10
    assert a2["truth"] == a2["cmd/*"] == a2["rec"] == 0, a2
    assert viewer["truth"] > 10 and viewer["cmd/*"] > 10 and viewer["rec"] > 10
    assert viewer["obs/2"] > 0 and viewer["inbox/2"] == 0, viewer
    # none of the puts went through: nothing dropped, repeated or foreign, and
    # the record is the in-process one bit for bit
    dist = Record.read(fleet.record)
    foot = dist.footer
    assert foot is not None and foot["type"] == "end"
    for count in ("dropped", "duplicates", "foreign_ctl"):
        assert sum(foot[count].values()) == 0, (count, foot[count])
    assert sum(foot["duplicate_commands"]) == 0
    local = ah.run(load(STATIC, [f"run.seed={seed}", *RUN])).record
    assert dist.ticks_bytes() == local.ticks_bytes()


@deployment
def test_plain_mode_counts_the_same_attacks_and_crashes_nothing(
        lan4: Lan, tmp_path: Path) -> None:
    seed = 3
    fleet = Fleet(lan4, tmp_path, seed, RUN, run_key="a secret of this run")
    intruder = attack(lan4, fleet, "plain", tmp_path, ATTACK_S)
    try:
        with fleet:
            fleet.wait(list(fleet.procs), timeout_s=180)  # every node ends with 0
    finally:
        got = results({"plain": intruder})["plain"]
    assert got["peers"] >= 1 and got["received"]["truth"] > 10
    foot = Record.read(fleet.record).footer
    assert foot is not None and foot["type"] == "end"
    assert sum(foot["foreign_ctl"].values()) >= 10   # the aborts, refused
    assert sum(foot["impostor_commands"]) > 0  # agent 3's forged commands, not signed
    assert sum(foot["duplicates"].values()) > 0       # truth, inboxes
    from auvhunt.studies.metrics import fleet_metrics

    security = fleet_metrics(load(STATIC, [f"run.seed={seed}", *RUN]),
                             Record.read(fleet.record), {})["security"]
    assert security["events"] > 0 and security["foreign_ctl"] >= 10
    m = ah.run(load(STATIC, [f"run.seed={seed}", *RUN])).metrics
    assert m["completed"]


def test_a_secure_fleet_on_loopback_equals_the_in_process_run(tmp_path: Path) -> None:
    """``auvhunt certs`` then ``auvhunt launch --secure`` from the command line:
    TLS with client certificates and the access rules, the same record."""
    certs = tmp_path / "certs"
    r = subprocess.run([sys.executable, "-m", "auvhunt", "certs", str(certs), "--scenario",
                        str(STATIC)], cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and "13 nodes" in r.stdout, r.stderr
    again = subprocess.run([sys.executable, "-m", "auvhunt", "certs", str(certs),
                            "--scenario", str(STATIC)], cwd=ROOT, capture_output=True,
                           text=True, timeout=60)
    assert again.returncode == 2 and "holds a fleet CA already" in again.stderr
    out = tmp_path / "out"
    # the access decisions logged too (trace), as for a diagnosis: Zenoh logs
    # an 'unauthorized' line per subject it checks, in a clean run too, and
    # none is an integrity event: --strict exits 0
    acl = "zenoh::net::routing::interceptor::access_control=trace"
    r = subprocess.run([sys.executable, "-m", "auvhunt", "launch", str(STATIC), "--secure",
                        str(certs), "--out", str(out), "--strict"], cwd=ROOT,
                       capture_output=True, text=True, timeout=180,
                       env={**os.environ, "RUST_LOG": f"error,{acl}"})
    assert r.returncode == 0, r.stderr
    sec = json.loads((out / "metrics.json").read_text())["security"]
    assert sec["events"] == 0 and sec["zenoh_refusal"] == "", sec
    assert "is unauthorized to" in (out / "logs" / "world.log").read_text(errors="replace")
    nodes = json.loads((out / "nodes.json").read_text())
    assert nodes["endpoint"].startswith("tls/127.0.0.1:")
    dist = Record.read(out / "record.msgpack")
    local = ah.run(load(STATIC)).record
    assert dist.ticks_bytes() == local.ticks_bytes()
    bad = subprocess.run([sys.executable, "-m", "auvhunt", "launch", str(STATIC), "--secure",
                          str(tmp_path / "none"), "--out", str(tmp_path / "o2")], cwd=ROOT,
                         capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "none: no such folder" in bad.stderr, bad.stderr
    assert not (tmp_path / "o2").exists()  # nothing started
    (certs / "viewer.pem").unlink()  # the viewer's certificate is checked with --viewer
    no_viewer = subprocess.run([sys.executable, "-m", "auvhunt", "launch", str(STATIC),
                                "--secure", str(certs), "--viewer", "--out",
                                str(tmp_path / "o3")], cwd=ROOT, capture_output=True,
                               text=True, timeout=60)
    assert no_viewer.returncode == 2 and "no certificate viewer.pem" in no_viewer.stderr


# lockstep: nobody is ever late, so the record must be the in-process one;
# 400 ticks (a few seconds) so that the thief, whose connection may take a few
# retries, forges for most of the run
LONG = ["--set", "run.steps=400", "--set", "run.settle_steps=400"]


def launch_beside_thief(tmp_path: Path, certs: Path, stolen: Path, run_id: str,
                        env: dict[str, str] | None = None, after_world: bool = False
                        ) -> tuple[subprocess.CompletedProcess, dict]:
    """A secure ``launch --strict`` on loopback from ``certs`` (the
    environment's RUST_LOG replaced by ``env``'s, if any) and, beside it,
    tests/intruder.py as ``agent-3`` with the certificate and key in
    ``stolen``, started once the world's session is open when ``after_world``
    (Zenoh tries a TLS handshake that fails once: before the world listens it
    would meet a closed port); the launch's outcome and the thief's report."""
    from auvhunt.fleet.launcher import free_port

    hub = f"tls/127.0.0.1:{free_port()}"
    launch = subprocess.Popen(
        [sys.executable, "-m", "auvhunt", "launch", str(STATIC), "--secure", str(certs),
         "--listen", hub, "--run-id", run_id, "--strict", "--out", str(tmp_path / "out"),
         *LONG], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        start_new_session=True,
        env={**{k: v for k, v in os.environ.items() if k != "RUST_LOG"}, **(env or {})})
    world_log = tmp_path / "out" / "logs" / "world.log"
    deadline = time.monotonic() + 60
    while after_world and not (world_log.exists() and "joined run" in world_log.read_text()):
        assert time.monotonic() < deadline and launch.poll() is None, "no world session"
        time.sleep(0.05)
    thief = subprocess.Popen(
        [sys.executable, str(ROOT / "tests" / "intruder.py"), "--connect", hub, "--address",
         "127.0.0.1", "--run-id", run_id, "--identity", "agent-3", "--certs", str(stolen),
         "--seconds", "18"], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
        text=True, start_new_session=True, env={**os.environ, "PYTHONPATH": str(ROOT),
                                                "RUST_LOG": "warn"})
    try:
        so, se = launch.communicate(timeout=120)
        got = results({"thief": thief})["thief"]
    finally:
        for p in (launch, thief):
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGKILL)
                p.communicate()
    return subprocess.CompletedProcess(launch.args, launch.returncode, so, se), got


def in_process_record() -> Record:
    return ah.run(load(STATIC, [s for s in LONG if s != "--set"])).record


@deployment
def test_a_stolen_certificate_cannot_command_its_auv_and_is_named(tmp_path: Path) -> None:
    """A second peer with agent 3's own certificate and key (tests/
    intruder.py as ``agent-3``, on loopback) puts well-formed commands for
    AUV 3 at the current tick from the moment the world listens (before the
    start handshake is through) to after the end, and a forged abort. The
    world believes only the commands signed with the key agent 3 pinned at
    start-up: the record equals the in-process run,
    ``security.duplicate_identities`` names agent 3, and ``--strict`` exits 3."""
    certs = tmp_path / "certs"
    make_certs(certs, 8)
    # with RUST_LOG, Zenoh's own log of what its access rules denied reaches
    # the node logs: the thief's forged 'truth', refused by the channel
    acl = "zenoh::net::routing::interceptor::access_control=trace"
    launch, got = launch_beside_thief(tmp_path, certs, certs, "stolen-3",
                                      {"RUST_LOG": f"error,{acl}"}, after_world=True)
    assert got["puts"] > 100 and got["last_tick"] >= 10, got  # it was there, and forged
    assert launch.returncode == 3, launch.stderr  # --strict: integrity events
    m = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert m["security"]["duplicate_identities"] == ["agent 3"]
    # how many forgeries meet the run depends on how long its lockstep ticks
    # last in wall time (16 in a fast CI run): some did, and none counted
    assert m["security"]["impostor_commands"] >= 1
    record = Record.read(tmp_path / "out" / "record.msgpack")
    assert record.ticks_bytes() == in_process_record().ticks_bytes()
    assert "a second peer of agent 3" in launch.stderr
    log = (tmp_path / "out" / "logs" / "channel.log").read_text(errors="replace")
    assert re.search(r"CertCommonName\(agent-3\).* is unauthorized to Put \(ingress\) on "
                     r"auvhunt/stolen-3/truth", log), log[-1500:]
    assert "\x1b[" not in log  # a log file gets no colour codes


@deployment
def test_a_refused_tls_session_is_counted_and_makes_strict_exit_3(tmp_path: Path) -> None:
    """An outsider with a certificate of another CA (tests/intruder.py as
    ``agent-3``) tries to join a secure launch: Zenoh refuses its TLS
    handshakes, and without any RUST_LOG the world's log has them, the
    metrics count them in ``security.refused_sessions``, the end of the
    launch warns of them and ``--strict`` exits 3; the record is the
    in-process one."""
    certs, stranger = tmp_path / "certs", tmp_path / "stranger"
    make_certs(certs, 8)
    make_certs(stranger, 8)
    launch, got = launch_beside_thief(tmp_path, certs, stranger, "refused-1",
                                      after_world=True)
    assert got["peers"] == 0 and sum(got["received"].values()) == 0, got
    assert launch.returncode == 3, launch.stderr
    sec = json.loads((tmp_path / "out" / "metrics.json").read_text())["security"]
    assert sec["refused_sessions"] >= 1 and sec["events"] == sec["refused_sessions"], sec
    assert sec["zenoh_refusal"].startswith("world: "), sec
    assert "Zenoh refused" in launch.stderr and "TLS session(s)" in launch.stderr, launch.stderr
    record = Record.read(tmp_path / "out" / "record.msgpack")
    assert record.ticks_bytes() == in_process_record().ticks_bytes()


@deployment
def test_a_revoked_certificate_can_do_nothing_in_the_fleet(tmp_path: Path) -> None:
    """``auvhunt certs DIR --revoke agent-3`` after the theft: agent 3 runs on
    its new certificate, while the thief, with the old one, completes TLS
    but reads nothing and nothing it puts or declares reaches a node: no
    integrity event at all (``--strict`` exits 0), the in-process record."""
    certs, stolen = tmp_path / "certs", tmp_path / "stolen"
    make_certs(certs, 8)
    stolen.mkdir()
    for f in ("ca.pem", "agent-3.pem", "agent-3.key"):
        (stolen / f).write_bytes((certs / f).read_bytes())
    r = subprocess.run([sys.executable, "-m", "auvhunt", "certs", str(certs), "--revoke",
                        "agent-3"], cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and "common name agent-3.r2" in r.stdout, r.stderr
    # after_world: started with the launch, the thief once met a closed port
    # and Zenoh's next try came after the run (``peers`` 0)
    launch, got = launch_beside_thief(tmp_path, certs, stolen, "revoked-3", after_world=True)
    assert launch.returncode == 0, launch.stderr
    assert got["peers"] >= 1 and got["puts"] > 100, got  # it had a link, and tried
    assert sum(got["received"].values()) == 0 and got["last_tick"] == -1, got
    m = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert m["security"]["events"] == 0 and m["security"]["duplicate_identities"] == [], m
    record = Record.read(tmp_path / "out" / "record.msgpack")
    assert record.ticks_bytes() == in_process_record().ticks_bytes()


@pytest.mark.process
def test_a_start_that_fails_on_refused_certificates_says_so(tmp_path: Path) -> None:
    """An agent started by hand with the certificates of another CA gets no
    link: the launch's start timeout names the agent it missed and the TLS
    sessions Zenoh refused, with the first refusal, not only 'missing agent 7'."""
    from auvhunt.fleet.endpoints import free_port

    ours, theirs = tmp_path / "ours", tmp_path / "theirs"
    make_certs(ours, 8)
    make_certs(theirs, 8)
    hub = f"tls/127.0.0.1:{free_port()}"
    common = ["--run-id", "tls-refused", "--start-timeout", "4"]
    # the agent, started first, keeps trying for longer than the world waits:
    # under load the world may listen only seconds after it (Zenoh retries a
    # connect at growing intervals)
    agent = subprocess.Popen([sys.executable, "-m", "auvhunt", "node", "agent", "--id", "7",
                              "--scenario", str(STATIC), "--connect", hub, "--secure",
                              str(theirs), "--run-id", "tls-refused", "--start-timeout", "12"],
                             cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                             text=True, start_new_session=True)
    try:
        r = subprocess.run([sys.executable, "-m", "auvhunt", "launch", str(STATIC), "--nodes",
                            "world,channel,recorder,agents:0-6", "--listen", hub, "--secure",
                            str(ours), "--out", str(tmp_path / "out"), *common], cwd=ROOT,
                           capture_output=True, text=True, timeout=120)
        agent.communicate(timeout=60)
    finally:
        if agent.poll() is None:
            os.killpg(agent.pid, signal.SIGKILL)
            agent.communicate()
    assert r.returncode == 1, r.stderr
    assert "agent 7" in r.stderr and re.search(
        r"Zenoh refused \d+ TLS session\(s\) here \(a certificate of another CA\?\), the "
        r"first: world: ", r.stderr), r.stderr
    assert agent.returncode == 1


@pytest.fixture
def lan3() -> Iterator[Lan]:
    yield from make_lan(3)


@deployment
def test_a_certificate_that_expires_mid_run_is_named_as_the_cause(lan3: Lan,
                                                                 tmp_path: Path) -> None:
    """Certificates valid for 25 s, nodes started by hand on three hosts (a
    node checks only that its certificate is valid now; a launch would refuse
    them): when they expire the world ends, whether it sees its own
    certificate expire first or a node vanish as its links close, and its
    error names the expiry and the clock instead of a bare 'the channel node
    vanished'."""
    certs = tmp_path / "certs"
    make_certs(certs, 8, days=25 / 86400)
    fleet = Fleet(lan3, tmp_path, 0, ("run.clock=realtime", "run.realtime_factor=10",
                                      "run.steps=900", "run.settle_steps=900"), secure=certs)
    with fleet:
        world = fleet.procs["world"]
        rc = world.wait(timeout=120)
    log = (tmp_path / "world.log").read_text(errors="replace")
    assert rc == 1, log[-800:]
    assert re.search(r"(node vanished at tick \d+; \S+\.pem|this node's certificate world\.pem)"
                     r" in \S+ expired at .* UTC \(this machine's clock says .*\), and an "
                     r"expired certificate closes its links", log), log[-1200:]
    assert Record.read(fleet.record).ticks  # the record so far stays readable
