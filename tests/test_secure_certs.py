"""Secure mode's certificates, checked on a node's own host before any
session opens: missing, of another CA, expired or expiring during the run,
someone else's, revoked; and the access rules that give each node its own
keys only."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

import auvhunt as ah
from auvhunt.fleet.secure import make_certs
from tests.conftest import ROOT, STATIC

pytestmark = pytest.mark.process  # as tests/test_secure.py: `auvhunt certs` runs as a process


def test_a_nodes_own_certificate_is_checked_before_any_session(tmp_path: Path) -> None:
    """Missing, signed by another CA, expired, or someone else's: one line
    naming the file, before any session opens."""
    from auvhunt.fleet.secure import SecureError, check_identity

    good, other, old = tmp_path / "good", tmp_path / "other", tmp_path / "old"
    make_certs(good, 4)
    make_certs(other, 4)
    make_certs(old, 4, days=1e-9)  # expired a moment after it was made
    check_identity(good, "agent-3")
    with pytest.raises(SecureError, match="no certificate agent-9.pem for agent-9"):
        check_identity(good, "agent-9")
    (tmp_path / "mixed").mkdir()
    for name, src in (("ca.pem", good), ("agent-1.pem", other), ("agent-1.key", other)):
        (tmp_path / "mixed" / name).write_bytes((src / name).read_bytes())
    with pytest.raises(SecureError, match=r"agent-1.pem is not signed by this folder's "
                                          r"ca.pem \(unknown CA\)"):
        check_identity(tmp_path / "mixed", "agent-1")
    # a host's folder (the CA's certificate, no CA key) without this node's
    # files: copy them, since nothing here can sign them; no folder at all
    with pytest.raises(SecureError, match=r"no certificate agent-2.pem for agent-2 \(copy "
                       r"agent-2.pem and agent-2.key here from the folder where auvhunt certs "
                       r"made them \(this one holds no ca.key"):
        check_identity(tmp_path / "mixed", "agent-2")
    with pytest.raises(SecureError, match=r"--secure \S+nowhere: no such folder"):
        check_identity(tmp_path / "nowhere", "agent-2")
    with pytest.raises(SecureError, match=r"agent-2.pem: the certificate expired on "):
        check_identity(old, "agent-2")
    (good / "agent-2.key").write_bytes((good / "agent-1.key").read_bytes())
    with pytest.raises(SecureError, match=r"agent-2.key is not the key of agent-2.pem"):
        check_identity(good, "agent-2")
    (good / "agent-0.pem").write_bytes((good / "agent-1.pem").read_bytes())
    with pytest.raises(SecureError, match=r"agent-0.pem is the certificate of \['agent-1'\]"):
        check_identity(good, "agent-0")


def test_certificates_that_would_expire_during_the_run_are_refused_before_it(
        tmp_path: Path) -> None:
    """A certificate that expires mid-run drops every link at that tick: the
    launch refuses it first, in one line naming the file, the expiry and the
    clock it was judged by; nothing starts."""
    from auvhunt.fleet.secure import SecureError, check_identity

    short = tmp_path / "short"
    make_certs(short, 8, days=600 / 86400)  # ten minutes
    check_identity(short, "agent-3", valid_for_s=300)
    with pytest.raises(SecureError, match=r"agent-3.pem: the certificate expires at .* UTC, "
                                          r"before the run can end \(3600 s from now"):
        check_identity(short, "agent-3", valid_for_s=3600)
    sc = ah.load(STATIC, {"run.steps": 400})  # a launch budget of 20 + 60 + 2 x 400 s
    with pytest.raises(ah.ArgumentError, match=r"expires at .* before the run can end .*"
                                               r"this machine's clock says") as err:
        ah.launch(sc, out=tmp_path / "run", secure=short)
    assert "\n" not in str(err.value) and not (tmp_path / "run").exists()
    assert f"make new ones with auvhunt certs {short} --force" in str(err.value)
    # an agent's host has the CA's certificate, not its key: renewing there
    # would make a CA the other hosts do not trust
    host = tmp_path / "host2"
    host.mkdir()
    for name in ("ca.pem", "agent-3.pem", "agent-3.key", "names.json"):
        if (short / name).exists():
            (host / name).write_bytes((short / name).read_bytes())
    with pytest.raises(SecureError, match=r"in the folder that holds the fleet's ca.key \(not "
                                          r"here: .*host2 has none"):
        check_identity(host, "agent-3", valid_for_s=3600)


def test_the_access_rules_give_each_node_its_own_keys_only() -> None:
    from auvhunt.fleet.secure import access_control

    acl = access_control("R", 3)
    assert acl["default_permission"] == "deny"
    rules = {r["id"]: r for r in acl["rules"]}
    puts = rules["agent-2 puts"]
    assert puts["flows"] == ["ingress"] and sorted(puts["key_exprs"]) == [
        "auvhunt/R/cmd/2", "auvhunt/R/ready/agent/2", "auvhunt/R/stats/agent/2",
        "auvhunt/R/tx/2"]
    assert "viewer puts" not in rules  # the viewer puts nothing
    assert rules["to viewer"]["flows"] == ["egress"]
    assert "auvhunt/R/ctl" in rules["world puts"]["key_exprs"]
    assert not any("ctl" in k for cn in ("channel", "recorder", "agent-0", "viewer",
                                          "launcher") for k in rules.get(
        f"{cn} puts", {"key_exprs": []})["key_exprs"])
    assert {p["subjects"][0] for p in acl["policies"]} == {
        "world", "channel", "recorder", "agent-0", "agent-1", "agent-2", "viewer", "launcher"}


def test_a_revoked_certificate_is_refused_by_the_node_check(tmp_path: Path) -> None:
    """The old certificate put back on agent 3's host, or the new one on a host
    that lacks the new names.json: one line that says which, before any
    session; a second revocation makes generation 3."""
    from auvhunt.fleet.secure import SecureError, access_control, check_identity, revoke

    certs = tmp_path / "certs"
    make_certs(certs, 4)
    old = (certs / "agent-3.pem").read_bytes(), (certs / "agent-3.key").read_bytes()
    assert revoke(certs, "agent-3") == "agent-3.r2"
    check_identity(certs, "agent-3")
    subjects = {s["id"]: s["cert_common_names"] for s in access_control(
        "R", 4, {"agent-3": "agent-3.r2"})["subjects"]}
    assert subjects["agent-3"] == ["agent-3.r2"] and subjects["agent-2"] == ["agent-2"]
    back = tmp_path / "back"
    back.mkdir()
    for f in ("ca.pem", "names.json"):
        (back / f).write_bytes((certs / f).read_bytes())
    (back / "agent-3.pem").write_bytes(old[0])
    (back / "agent-3.key").write_bytes(old[1])
    with pytest.raises(SecureError, match=r"agent-3.pem is a revoked certificate of agent-3 "
                                          r"\(its current one has common name agent-3.r2"):
        check_identity(back, "agent-3")
    (certs / "names.json").rename(tmp_path / "names.json")
    with pytest.raises(SecureError, match=r"common name agent-3.r2, which this folder's "
                                          r"names.json does not give agent-3"):
        check_identity(certs, "agent-3")
    (tmp_path / "names.json").rename(certs / "names.json")
    assert revoke(certs, "agent-3") == "agent-3.r3"
    for args, says in ((["--revoke", "agent-9"], "holds no agent-9.pem"),
                       ([], "--scenario is needed")):
        r = subprocess.run([sys.executable, "-m", "auvhunt", "certs", str(certs), *args],
                           cwd=ROOT, capture_output=True, text=True, timeout=60)
        assert r.returncode == 2 and says in r.stderr and r.stderr.count("\n") == 1, r.stderr
