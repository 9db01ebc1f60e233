"""Secure mode: a fleet CA, one certificate per node, mutual TLS and the
access-control rules that let each node put and read only its own keys.

``auvhunt certs DIR --scenario S`` writes ``DIR/ca.pem`` (and ``ca.key``,
to keep offline) and ``DIR/NAME.pem`` + ``DIR/NAME.key`` for every node of
the fleet (common name: its identity): ``world``, ``channel``, ``recorder``,
``agent-0`` .. ``agent-(n-1)``, ``viewer`` (reads only) and ``launcher``
(follows the ticks to carry out faults). ``--add`` signs, with the CA
there, those of a larger fleet that have none.

With ``--secure DIR`` every session speaks TLS only (``tls/`` endpoints),
presents its own certificate and requires one from each peer signed by the
fleet CA (mTLS), and carries the same generated ``access_control`` block:
default deny; for each common name, what it may put (ingress), what may be
sent to it (egress), what it may subscribe to, and its liveliness token.
Each session enforces the rules on what crosses its own links, so a peer
holding agent 2's certificate can put ``cmd/2`` and ``tx/2`` and nothing
else, whoever it talks to. A peer without a certificate of this CA does not
get a link at all.

``auvhunt certs DIR --revoke NAME`` (a stolen or lost certificate) signs a
new key pair for NAME under a new common name (``agent-3.r2``) and records
it in ``DIR/names.json``; the access rules bind each identity to its current
common name only, so the old certificate completes TLS but may do nothing.
Copy the new ``NAME.pem``/``.key`` to NAME's host, ``names.json`` to all.
"""

from __future__ import annotations

import datetime as dt
import ipaddress
import json
from pathlib import Path
from typing import TYPE_CHECKING, TypedDict

from auvhunt.fleet.expiry import renew_advice
from auvhunt.fleet.names import NodeName

if TYPE_CHECKING:
    import zenoh
    from cryptography import x509
    from cryptography.hazmat.primitives.asymmetric import ec

ROLE_NAMES = ("world", "channel", "recorder")
# Every data key of a run but ready/** (the agents' command keys): what the
# launcher may read, to carry out faults and to record the raw bus.
BUS_KEYS = ("truth", "ctl", "obs/*", "inbox/*", "cmd/*", "tx/*", "in/*", "out/*", "rec", "chan",
            "stats/**")
EXTRA_NAMES = ("viewer", "launcher")


class SecureError(ValueError):
    """A secure-mode directory or certificate that cannot be used; the message
    names the file and what is wrong with it."""


def identity(role: str, index: int = 0) -> str:
    """The common name of a node: 'world', 'agent-3', 'viewer'."""
    return NodeName(role, index).identity


def fleet_names(count: int) -> list[str]:
    return [*ROLE_NAMES, *(NodeName("agent", i).identity for i in range(count)),
            *EXTRA_NAMES]


NAMES_FILE = "names.json"  # which common name each identity's certificate now has


def common_names(folder: Path) -> dict[str, str]:
    """Per node identity, the common name of its current certificate where a
    revocation gave it a new one (``names.json``; empty when none was)."""
    path = folder / NAMES_FILE
    if not path.is_file():
        return {}
    try:
        names = json.loads(path.read_text())["common_names"]
    except (ValueError, KeyError, TypeError) as exc:
        raise SecureError(f"--secure {folder}: {NAMES_FILE} is not what auvhunt certs "
                          f"writes ({exc})") from None
    return {str(k): str(v) for k, v in names.items()}


def _fleet_name(cn: str) -> x509.Name:
    from cryptography import x509
    from cryptography.x509.oid import NameOID

    return x509.Name([x509.NameAttribute(NameOID.ORGANIZATION_NAME, "auvhunt fleet"),
                      x509.NameAttribute(NameOID.COMMON_NAME, cn)])


def _write_key(key: ec.EllipticCurvePrivateKey, path: Path) -> None:
    from cryptography.hazmat.primitives import serialization

    path.write_bytes(key.private_bytes(serialization.Encoding.PEM,
                                       serialization.PrivateFormat.PKCS8,
                                       serialization.NoEncryption()))
    path.chmod(0o600)


def _issue(folder: Path, stem: str, cn: str, ca: x509.Certificate,
           ca_key: ec.EllipticCurvePrivateKey, days: float) -> None:
    """``folder/stem.pem`` and ``.key``: a new key pair for common name ``cn``,
    signed by the CA; it serves both ends of a link (server and client
    authentication)."""
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes, serialization
    from cryptography.hazmat.primitives.asymmetric import ec
    from cryptography.x509.oid import ExtendedKeyUsageOID

    now = dt.datetime.now(dt.UTC)
    key = ec.generate_private_key(ec.SECP256R1())
    cert = (x509.CertificateBuilder().subject_name(_fleet_name(cn)).issuer_name(ca.subject)
            .public_key(key.public_key()).serial_number(x509.random_serial_number())
            .not_valid_before(now - dt.timedelta(minutes=5))
            .not_valid_after(min(now + dt.timedelta(days=days), ca.not_valid_after_utc))
            .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
            .add_extension(x509.KeyUsage(True, False, False, False, False, False, False,
                                         False, False), critical=True)
            .add_extension(x509.ExtendedKeyUsage([ExtendedKeyUsageOID.SERVER_AUTH,
                                                  ExtendedKeyUsageOID.CLIENT_AUTH]),
                           critical=False)
            # Peers connect by address; names are not checked on connect
            # (verify_name_on_connect off), the CA and the common name are.
            .add_extension(x509.SubjectAlternativeName([
                x509.DNSName(cn), x509.IPAddress(ipaddress.ip_address("127.0.0.1"))]),
                critical=False)
            .add_extension(x509.AuthorityKeyIdentifier.from_issuer_public_key(
                ca_key.public_key()), critical=False)
            .sign(ca_key, hashes.SHA256()))
    (folder / f"{stem}.pem").write_bytes(cert.public_bytes(serialization.Encoding.PEM))
    _write_key(key, folder / f"{stem}.key")


def make_certs(folder: Path, count: int, days: float = 365.0,
               names: list[str] | None = None, add: bool = False) -> list[str]:
    """A fleet CA and a key pair per node in ``folder`` (ECDSA P-256); the
    names written. A new CA forgets every revocation (``names.json``). With
    ``add``, the CA there signs those of the nodes that have none, only."""
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes, serialization
    from cryptography.hazmat.primitives.asymmetric import ec

    if add:  # a node without its certificate or key; each under its current name
        ca_cert, held_key, now_cn = *_fleet_ca(folder, "--add"), common_names(folder)
        missing = [n for n in names or fleet_names(count)
                   if not ((folder / f"{n}.pem").is_file() and (folder / f"{n}.key").is_file())]
        for n in missing:  # the CA, its other certificates and names.json as they are
            _issue(folder, n, now_cn.get(n, n), ca_cert, held_key, days)
        return missing
    folder.mkdir(parents=True, exist_ok=True)
    now = dt.datetime.now(dt.UTC)
    ca_key = ec.generate_private_key(ec.SECP256R1())
    ca = (x509.CertificateBuilder().subject_name(_fleet_name("auvhunt fleet CA"))
          .issuer_name(_fleet_name("auvhunt fleet CA")).public_key(ca_key.public_key())
          .serial_number(x509.random_serial_number())
          .not_valid_before(now - dt.timedelta(minutes=5))
          .not_valid_after(now + dt.timedelta(days=days))
          .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
          .add_extension(x509.KeyUsage(False, False, False, False, False, True, True, False,
                                       False), critical=True)
          .add_extension(x509.SubjectKeyIdentifier.from_public_key(ca_key.public_key()),
                         critical=False)
          .sign(ca_key, hashes.SHA256()))
    (folder / "ca.pem").write_bytes(ca.public_bytes(serialization.Encoding.PEM))
    _write_key(ca_key, folder / "ca.key")
    (folder / NAMES_FILE).unlink(missing_ok=True)
    chosen = names or fleet_names(count)
    for cn in chosen:
        _issue(folder, cn, cn, ca, ca_key, days)
    return chosen


def _revocable(folder: Path, name: str) -> None:
    """That ``name`` is a node's name of ``folder`` (not the CA, not a path)."""
    known = sorted(p.stem for p in folder.glob("*.pem") if p.stem != "ca")
    hint = f" (the nodes here: {', '.join(known)})"
    if name == "ca":
        raise SecureError(f"--revoke ca: the fleet CA cannot be revoked; make a new CA and "
                          f"new certificates for every node with auvhunt certs {folder} "
                          "--force")
    if name not in known:
        raise SecureError(f"--revoke {name}: {folder} holds no {name}.pem, a certificate "
                          f"named {name}{hint}")


def _fleet_ca(folder: Path, asked: str) -> tuple[x509.Certificate, ec.EllipticCurvePrivateKey]:
    """The CA certificate and its key in ``folder``, checked to belong together
    (``asked``: the option that needs them, for the errors)."""
    from cryptography import x509
    from cryptography.hazmat.primitives import serialization
    from cryptography.hazmat.primitives.asymmetric import ec

    for f, what in (("ca.pem", "the fleet CA"),
                    ("ca.key", "the CA's private key (the one auvhunt certs kept beside it)")):
        if not (folder / f).is_file():
            raise SecureError(f"{asked}: {folder} holds no {f}, {what}")
    try:
        ca = x509.load_pem_x509_certificate((folder / "ca.pem").read_bytes())
        ca_key = serialization.load_pem_private_key((folder / "ca.key").read_bytes(), None)
    except (ValueError, TypeError) as exc:
        raise SecureError(f"{asked}: {folder}/ca.pem or ca.key cannot be read "
                          f"({exc})") from None
    if not isinstance(ca_key, ec.EllipticCurvePrivateKey):
        raise SecureError(f"{asked}: {folder}/ca.key is not an EC private key")
    if ca_key.public_key() != ca.public_key():
        raise SecureError(f"{asked}: {folder}/ca.key is not the key of "
                          f"{folder}/ca.pem (another fleet's?); nothing was changed")
    return ca, ca_key


def revoke(folder: Path, name: str, days: float = 365.0) -> str:
    """Give node ``name`` a new certificate with a new common name
    (``agent-3.r2``, ``.r3`` ...) in ``folder`` and record it in
    ``names.json``; returns the new common name. The access rules bind every
    permission to the current common name, so the old certificate still
    passes TLS (the CA signed it) but may put, read and declare nothing:
    useless to the fleet once every host has the new ``names.json``. Every
    check comes before anything is written."""
    from cryptography import x509

    _revocable(folder, name)
    ca, ca_key = _fleet_ca(folder, f"--revoke {name}")
    try:
        old = x509.load_pem_x509_certificate((folder / f"{name}.pem").read_bytes())
    except ValueError as exc:
        raise SecureError(f"--revoke {name}: {folder}/{name}.pem is not a PEM certificate "
                          f"({exc})") from None
    path = folder / NAMES_FILE
    common_names(folder)  # a names.json that is not ours: SecureError
    table = json.loads(path.read_text()) if path.is_file() else {
        "common_names": {}, "revoked": []}
    # the first certificate is generation 1; each revocation makes the next
    generation = 2 + sum(r.get("identity") == name for r in table.get("revoked", []))
    cn = f"{name}.r{generation}"
    _issue(folder, name, cn, ca, ca_key, days)
    old_cn = old.subject.get_attributes_for_oid(x509.oid.NameOID.COMMON_NAME)[0].value
    table.setdefault("revoked", []).append({
        "identity": name, "common_name": str(old_cn), "serial": f"{old.serial_number:x}",
        "revoked_at": f"{dt.datetime.now(dt.UTC):%Y-%m-%dT%H:%M:%SZ}"})
    table.setdefault("common_names", {})[name] = cn
    path.write_text(json.dumps(table, indent=1) + "\n")
    return cn


def check_identity(folder: Path, cn: str, valid_for_s: float = 0.0) -> None:
    """That ``folder`` holds a certificate for ``cn``, signed by its CA and valid
    from now until ``valid_for_s`` from now (a run's length: a certificate
    that expires mid-run drops every link); SecureError naming the file
    otherwise (said before any session opens, rather than a start timeout).
    Validity is judged by this machine's clock, which the errors name."""
    from cryptography import x509
    from cryptography.exceptions import InvalidSignature
    from cryptography.hazmat.primitives import serialization

    paths = {"CA certificate": folder / "ca.pem", "certificate": folder / f"{cn}.pem",
             "private key": folder / f"{cn}.key"}
    if not folder.is_dir():
        raise SecureError(f"--secure {folder}: no such folder (make one with: auvhunt certs "
                          f"{folder} --scenario SCENARIO, or give the folder that holds "
                          "this node's certificate)")
    for what, p in paths.items():
        if not p.is_file():
            if (folder / "ca.pem").is_file() and not (folder / "ca.key").is_file():
                how = (f"copy {cn}.pem and {cn}.key here from the folder where auvhunt certs "
                       "made them (this one holds no ca.key to sign new ones)")
            else:
                add = " --add, signed by its CA" if (folder / "ca.pem").is_file() else ""
                how = f"make them with: auvhunt certs {folder} --scenario SCENARIO{add}"
            raise SecureError(f"--secure {folder}: no {what} {p.name} for {cn} ({how})")
    try:
        ca = x509.load_pem_x509_certificate(paths["CA certificate"].read_bytes())
        cert = x509.load_pem_x509_certificate(paths["certificate"].read_bytes())
    except ValueError as exc:
        raise SecureError(f"--secure {folder}: {cn}.pem or ca.pem is not a PEM "
                          f"certificate ({exc})") from None
    try:
        cert.verify_directly_issued_by(ca)
    except (ValueError, TypeError, InvalidSignature):
        raise SecureError(f"--secure {folder}: {cn}.pem is not signed by this folder's "
                          "ca.pem (unknown CA)") from None
    now = dt.datetime.now(dt.UTC)
    clock = f"(this machine's clock says {now:%Y-%m-%d %H:%M:%S} UTC; check it if that is wrong)"
    end = now + dt.timedelta(seconds=valid_for_s)
    for what, c, f in (("certificate", cert, f"{cn}.pem"), ("CA certificate", ca, "ca.pem")):
        if now > c.not_valid_after_utc:
            raise SecureError(f"--secure {folder}: {f}: the {what} expired on "
                              f"{c.not_valid_after_utc:%Y-%m-%d %H:%M:%S} UTC {clock}")
        if now < c.not_valid_before_utc:
            raise SecureError(f"--secure {folder}: {f}: the {what} is valid only from "
                              f"{c.not_valid_before_utc:%Y-%m-%d %H:%M:%S} UTC {clock}")
        if end > c.not_valid_after_utc:
            raise SecureError(f"--secure {folder}: {f}: the {what} expires at "
                              f"{c.not_valid_after_utc:%Y-%m-%d %H:%M:%S} UTC, before the run "
                              f"can end ({valid_for_s:.0f} s from now, the launch's budget); "
                              f"{renew_advice(folder)} {clock}")
    got = [str(a.value) for a in cert.subject.get_attributes_for_oid(
        x509.oid.NameOID.COMMON_NAME)]
    expected = common_names(folder).get(cn, cn)
    if got == [cn] and expected != cn:
        raise SecureError(f"--secure {folder}: {cn}.pem is a revoked certificate of {cn} "
                          f"(its current one has common name {expected}, made by auvhunt "
                          f"certs --revoke); copy the current {cn}.pem and {cn}.key here")
    if got != [expected] and len(got) == 1 and got[0].startswith(f"{cn}.r"):
        raise SecureError(f"--secure {folder}: {cn}.pem has common name {got[0]}, which "
                          f"this folder's {NAMES_FILE} does not give {cn}; copy {NAMES_FILE} "
                          f"from the folder where auvhunt certs --revoke made it")
    if got != [expected]:
        raise SecureError(f"--secure {folder}: {cn}.pem is the certificate of {got!r}, "
                          f"not of {cn}")
    try:
        key = serialization.load_pem_private_key(paths["private key"].read_bytes(), None)
    except (ValueError, TypeError) as exc:
        raise SecureError(f"--secure {folder}: {cn}.key is not a PEM private key "
                          f"({exc})") from None
    if key.public_key() != cert.public_key():
        raise SecureError(f"--secure {folder}: {cn}.key is not the key of {cn}.pem (copy "
                          f"the two that auvhunt certs made together)")


def permissions(count: int) -> dict[str, dict[str, list[str]]]:
    """Per common name, the keys (under ``auvhunt/<run>/``) it puts, the key
    expressions it subscribes to, its liveliness token and the liveliness it
    watches: exactly what the nodes of auvhunt.fleet declare."""
    def agent(i: int) -> dict[str, list[str]]:
        return {"put": [f"cmd/{i}", f"tx/{i}", f"ready/agent/{i}", f"stats/agent/{i}"],
                "sub": [f"obs/{i}", f"inbox/{i}", "ctl"],
                "token": [f"alive/agent/{i}"], "watch": ["alive/world/0"]}
    table = {
        "world": {"put": ["truth", "obs/*", "rec", "ctl", "stats/world/0"],
                  "sub": ["cmd/*", "ready/**"], "token": ["alive/world/0"],
                  "watch": ["alive/**"]},
        "channel": {"put": ["inbox/*", "chan", "ready/channel/0", "stats/channel/0"],
                    "sub": ["truth", "tx/*", "ctl"], "token": ["alive/channel/0"],
                    "watch": ["alive/**", "alive/world/0"]},
        "recorder": {"put": ["ready/recorder/0", "stats/recorder/0"],
                     "sub": ["rec", "chan", "ctl", "stats/**"],
                     "token": ["alive/recorder/0"], "watch": ["alive/world/0"]},
        # reads what an operator watches; puts nothing, has no token
        "viewer": {"put": [], "sub": ["truth", "rec", "chan", "ctl", "obs/*", "cmd/*"],
                   "token": [], "watch": ["alive/**"]},
        # carries out faults (truth, ctl) and records the raw bus (--record-bus)
        "launcher": {"put": ["ready/launcher/0", "ready/launcher/1"],
                     "sub": list(BUS_KEYS),
                     "token": ["alive/launcher/0", "alive/launcher/1"],
                     "watch": ["alive/world/0"]},
    }
    table.update({NodeName("agent", i).identity: agent(i) for i in range(count)})
    return table


class Rule(TypedDict):
    """One rule of Zenoh's access control: what flows of which messages on
    which keys it allows."""

    id: str
    permission: str
    flows: list[str]
    messages: list[str]
    key_exprs: list[str]


class Subject(TypedDict):
    id: str
    cert_common_names: list[str]


class Policy(TypedDict):
    id: str
    subjects: list[str]
    rules: list[str]  # rule ids


class AccessControl(TypedDict):
    """Zenoh's ``access_control`` configuration block."""

    enabled: bool
    default_permission: str
    rules: list[Rule]
    subjects: list[Subject]
    policies: list[Policy]


def access_control(run_id: str, count: int,
                   names: dict[str, str] | None = None) -> AccessControl:
    """The ``access_control`` block every node of run ``run_id`` carries;
    ``names`` gives the common name of an identity whose certificate was
    revoked and reissued (``names.json``): the rules bind to it alone."""
    base = f"auvhunt/{run_id}"
    perms = permissions(count)
    rules: list[Rule] = []
    subjects: list[Subject] = []
    policies: list[Policy] = []

    def rule(rid: str, flows: list[str], messages: list[str], keys: list[str]) -> str | None:
        if not keys:
            return None
        rules.append({"id": rid, "permission": "allow", "flows": flows,
                      "messages": messages, "key_exprs": [f"{base}/{k}" for k in keys]})
        return rid

    for cn, p in perms.items():
        mine = [
            rule(f"{cn} puts", ["ingress"], ["put", "delete"], p["put"]),
            rule(f"to {cn}", ["egress"], ["put", "delete"], p["sub"]),
            rule(f"{cn} subscribes", ["ingress"], ["declare_subscriber"], p["sub"]),
            rule(f"{cn} is alive", ["ingress"], ["liveliness_token"], p["token"]),
            rule(f"{cn} watches", ["ingress"], ["declare_liveliness_subscriber",
                                                "liveliness_query"], p["watch"]),
            # what a node's Zenoh session tells cn: its interests and liveliness
            # (declarations carry no data; the puts above carry the data)
            rule(f"tell {cn}", ["egress"], ["declare_subscriber", "liveliness_token",
                                            "declare_liveliness_subscriber",
                                            "liveliness_query"], ["**"]),
        ]
        subjects.append({"id": cn, "cert_common_names": [(names or {}).get(cn, cn)]})
        policies.append({"id": f"policy {cn}", "subjects": [cn],
                         "rules": [r for r in mine if r is not None]})
    return {"enabled": True, "default_permission": "deny", "rules": rules,
            "subjects": subjects, "policies": policies}


def tls_settings(folder: Path, cn: str) -> dict[str, str | bool]:
    """``transport/link/tls`` for node ``cn``: its key pair on both ends of a
    link, the fleet CA, client certificates required."""
    key, cert = str((folder / f"{cn}.key").resolve()), str((folder / f"{cn}.pem").resolve())
    return {"root_ca_certificate": str((folder / "ca.pem").resolve()),
            "listen_private_key": key, "listen_certificate": cert,
            "connect_private_key": key, "connect_certificate": cert,
            "enable_mtls": True, "verify_name_on_connect": False,
            "close_link_on_expiration": True}


def insert_secure(conf: zenoh.Config, folder: Path, cn: str, run_id: str, count: int) -> None:
    """Put secure mode into a ``zenoh.Config``."""
    conf.insert_json5("transport/link/tls", json.dumps(tls_settings(folder, cn)))
    conf.insert_json5("access_control", json.dumps(access_control(run_id, count,
                                                                  common_names(folder))))
