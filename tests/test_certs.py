"""The fleet's certificates grown with the fleet: ``auvhunt certs DIR --add``
signs, with the CA there, the nodes of a larger fleet that have none, and
changes nothing else (the CA, the other certificates, the revocations)."""

from __future__ import annotations

import time
from pathlib import Path

import pytest

import auvhunt as ah
from auvhunt.cli import main
from auvhunt.fleet.secure import SecureError, check_identity
from tests.conftest import STATIC


def test_a_larger_fleet_gets_its_new_nodes_certificates_from_the_ca_there(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    certs = tmp_path / "certs"
    ah.certs(ah.load(STATIC), certs)  # 8 agents
    ah.revoke(certs, "agent-2")
    kept = {p.name: p.read_bytes() for p in certs.iterdir()}
    with pytest.raises(SecureError, match=r"no certificate agent-8.pem for agent-8 \(make "
                       r"them with: auvhunt certs .* --scenario SCENARIO --add, signed by "
                       r"its CA\)"):
        check_identity(certs, "agent-8")
    assert main(["certs", str(certs), "--scenario", str(STATIC), "--set", "fleet.count=10"]) == 2
    assert "--add (add=True) for the nodes without one" in capsys.readouterr().err
    assert main(["certs", str(certs), "--scenario", str(STATIC), "--set", "fleet.count=10",
                 "--add"]) == 0
    assert "2 nodes that had none: agent-8, agent-9" in capsys.readouterr().out
    check_identity(certs, "agent-8")  # signed by the fleet's CA
    check_identity(certs, "agent-9")
    assert {name: (certs / name).read_bytes() for name in kept} == kept  # nothing else changed
    assert ah.certs(ah.load(STATIC), certs, add=True) == []  # every node has one
    (certs / "agent-3.key").unlink()  # a key lost; a revoked node's certificate lost
    (certs / "agent-2.pem").unlink()
    assert ah.certs(ah.load(STATIC), certs, add=True) == ["agent-2", "agent-3"]
    check_identity(certs, "agent-2")  # under its current common name (names.json)
    check_identity(certs, "agent-3")
    with pytest.raises(ah.ArgumentError, match="--add and --force: give one"):
        ah.certs(ah.load(STATIC), certs, add=True, force=True)
    with pytest.raises(ah.ArgumentError, match=r"--add: .* holds no ca.pem, the fleet CA"):
        ah.certs(ah.load(STATIC), tmp_path / "empty", add=True)


def test_a_node_whose_certificate_expires_leaves_at_that_moment_naming_it(
        tmp_path: Path) -> None:
    """Zenoh closes a link when the peer's certificate expires; the node itself
    ends at its own certificate's expiry, with the file and the clock, not
    at the stall timeout nor as a bare 'nothing heard'."""
    import zenoh

    from auvhunt.fleet.bus import Bus, NodeError, NodeOptions
    from auvhunt.fleet.expiry import CertClock
    from auvhunt.fleet.secure import make_certs

    certs = tmp_path / "certs"
    make_certs(certs, 2, days=2 / 86400)  # valid for 2 s from now
    assert CertClock(None, "agent-1").at == float("inf")  # plain mode: never
    opts = NodeOptions("expiry", secure=str(certs), fleet_count=2, stall_timeout_s=60)
    conf = zenoh.Config()
    conf.insert_json5("mode", '"peer"')
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("listen/endpoints", "[]")
    with zenoh.open(conf) as session:
        bus = Bus(session, opts, "agent", 1)
        with pytest.raises(NodeError, match=r"^this node's certificate agent-1\.pem in \S+ "
                           r"expired at .* UTC \(this machine's clock says .* UTC\), and an "
                           r"expired certificate closes its links, so the node leaves the run"):
            bus.get()  # the world's token never comes: only the expiry ends the wait
    expired = tmp_path / "expired"
    make_certs(expired, 1, days=-1 / 1440)  # expired a minute ago (valid from 5 minutes ago)
    clock = CertClock(str(expired), "world")
    assert clock.at < time.monotonic()
    assert clock.error().startswith(f"this node's certificate world.pem in {expired} expired")
    assert CertClock(str(expired), "nobody").error().startswith("the fleet's CA ca.pem in")
