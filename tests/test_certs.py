"""The fleet's certificates grown with the fleet: ``auvhunt certs DIR --add``
signs, with the CA there, the nodes of a larger fleet that have none, and
changes nothing else (the CA, the other certificates, the revocations)."""

from __future__ import annotations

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
