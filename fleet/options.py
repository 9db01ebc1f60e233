"""How a node joins Zenoh: its options, layered as file, then flags, then
``--cfg`` pairs, checked before any session opens, and the Zenoh config
they make.
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import zenoh

from auvhunt.fleet.endpoints import default_listen, parse_endpoint
from auvhunt.messages import JsonMap

STALL_TIMEOUT_S = 60.0


@dataclass
class NodeOptions:
    """How a node joins Zenoh: layered as file, then flags, then --cfg pairs."""

    run_id: str
    connect: list[str] = field(default_factory=list)
    listen: list[str] = field(default_factory=list)
    zenoh_config: str | None = None
    cfg: list[str] = field(default_factory=list)
    start_timeout_s: float = 20.0
    stall_timeout_s: float = STALL_TIMEOUT_S
    scenario_digest: str = ""  # of the scenario this node runs (``scenario_digest``)
    scenario_values: JsonMap = field(default_factory=dict)  # its to_dict
    secure: str | None = None  # secure mode: the certificate folder (auvhunt.fleet.secure)
    fleet_count: int = 0  # agents of the fleet, for secure mode's access rules


# How often a node tries an endpoint it could not reach: 50 ms at first,
# doubling up to 1 s (Zenoh's defaults: 1 s, up to 4 s).
CONNECT_RETRY = {"period_init_ms": 50, "period_max_ms": 1000, "period_increase_factor": 2}


class OptionError(ValueError):
    """A node option (endpoint, Zenoh setting) that cannot be used; the message
    names the option and its value."""


def zenoh_message(exc: Exception) -> str:
    """Zenoh's error text in one line: a JSON5 parse error as what the parser
    expected, anything else without the Rust source location it appends."""
    text = str(exc)
    parse = re.search(r"= (expected [^\\\"]*)", text)
    if parse:
        return f"not JSON5 ({parse.group(1).strip()})"
    inner = re.search(r'(?:msg: |Str\()"([^"]*)"', text)  # Json5Err(Message { msg: "..."
    if inner:
        return inner.group(1)
    return text.split(" at /")[0].splitlines()[0]


def check_endpoint(flag: str, endpoint: str) -> None:
    """``proto/host:port`` for the IP protocols (port 0: any), as Zenoh wants it."""
    e = parse_endpoint(endpoint)
    proto, addr = e.proto, e.address
    if not proto or not addr:
        raise OptionError(f"{flag} {endpoint!r}: expected PROTOCOL/ADDRESS, "
                          "e.g. tcp/192.0.2.1:7447")
    if proto in ("tcp", "udp", "tls", "quic", "ws"):
        host, port = e.host, e.port
        if not host or not port.isdigit() or not 0 <= int(port) <= 65535:
            raise OptionError(f"{flag} {endpoint!r}: expected {proto}/HOST:PORT "
                              "(port 0-65535)")


def check_listen_address(endpoint: str) -> None:
    """A ``--listen`` on an IP address this machine does not have: said now,
    as bad input, rather than by the world's session at the start."""
    import errno
    import ipaddress
    import socket

    e = parse_endpoint(endpoint)
    try:
        ip = ipaddress.ip_address(e.bare_host)
    except ValueError:
        return  # a host name, or no IP endpoint: Zenoh resolves it
    if ip.is_unspecified:
        return
    with socket.socket(socket.AF_INET6 if ip.version == 6 else socket.AF_INET) as s:
        try:
            s.bind((str(ip), 0))
        except OSError as exc:
            if exc.errno == errno.EADDRNOTAVAIL:
                raise OptionError(f"--listen {endpoint!r}: this machine has no address "
                                  f"{ip}; give one of its own, or 0.0.0.0") from None


def check_start_timeout(seconds: float) -> None:
    """``--start-timeout``: a number of seconds above 0 (OptionError)."""
    if not 0 < seconds < math.inf:
        raise OptionError(f"--start-timeout {seconds:g}: give the seconds to wait, above 0")


def check_options(opts: NodeOptions) -> None:
    """Everything in ``opts`` that a session would refuse, named before any
    session opens (OptionError)."""
    check_start_timeout(opts.start_timeout_s)
    for flag, endpoints in (("--connect", opts.connect), ("--listen", opts.listen)):
        for e in endpoints:
            check_endpoint(flag, e)
            if flag == "--listen":
                check_listen_address(e)
            if opts.secure and not e.startswith("tls/"):
                raise OptionError(f"{flag} {e!r}: secure mode speaks TLS only; give "
                                  f"tls/{e.partition('/')[2] or 'HOST:PORT'}")
    if opts.zenoh_config:
        try:
            zenoh.Config.from_file(opts.zenoh_config)
        except zenoh.ZError as exc:
            raise OptionError(f"--zenoh-config {opts.zenoh_config}: "
                              f"{zenoh_message(exc)}") from None
    for item in opts.cfg:
        key, sep, value = item.partition(":")
        if not sep or not key:
            raise OptionError(f"--cfg {item!r}: expected KEY:VALUE (VALUE in JSON5)")
        try:
            zenoh.Config().insert_json5(key, value)
        except zenoh.ZError as exc:
            raise OptionError(f"--cfg {item!r}: {zenoh_message(exc)}") from None


def zenoh_config(opts: NodeOptions, identity: str = "") -> zenoh.Config:
    """Peer mode with multicast scouting off, listening per ``default_listen``
    unless told otherwise; in secure mode, mTLS with ``identity``'s
    certificate and the fleet's access rules (auvhunt.fleet.secure)."""
    conf = zenoh.Config.from_file(opts.zenoh_config) if opts.zenoh_config else zenoh.Config()
    if not opts.zenoh_config:
        conf.insert_json5("mode", json.dumps("peer"))
        conf.insert_json5("scouting/multicast/enabled", "false")
        conf.insert_json5("listen/endpoints",
                          json.dumps(opts.listen or default_listen(opts.connect,
                                                                   bool(opts.secure))))
        # A client (--cfg mode:"client", behind a router) gives up at once by
        # default when its router is not up yet: let it wait as long as the
        # start timeout, like the rest of the start (peers retry anyway).
        conf.insert_json5("connect/timeout_ms", json.dumps(
            {"router": -1, "peer": -1, "client": int(opts.start_timeout_s * 1000)}))
        # Nodes start together, and one that tries the world's endpoint before
        # the world listens tries again after Zenoh's first retry period (1 s
        # by default): that second came to half the start of a local fleet.
        conf.insert_json5("connect/retry", json.dumps(CONNECT_RETRY))
    elif opts.listen:
        conf.insert_json5("listen/endpoints", json.dumps(opts.listen))
    if opts.connect:
        conf.insert_json5("connect/endpoints", json.dumps(opts.connect))
    if opts.secure:
        from auvhunt.fleet.secure import insert_secure

        insert_secure(conf, Path(opts.secure), identity, opts.run_id, opts.fleet_count)
    for item in opts.cfg:
        key, _, value = item.partition(":")
        conf.insert_json5(key, value)
    return conf


# Zenoh's runtime pools for a node started on its own (`auvhunt node`; the
# launcher sets its own, see launcher.ZENOH_RUNTIME_SMALL). Zenoh gives its
# TCP sockets a 10 s SO_LINGER, and a link whose host has vanished closes
# with unsent data: the close holds a rx worker for those 10 s, or until the
# link returns. A peer-mode session has a link to every other node, and a
# lost link was seen to hold two workers: with Zenoh's default of 2 the
# fleet dropped a lost host's links one or two per linger; with 8, a healthy
# agent's 8 workers were all held by the closes of its links to a cut-off
# host's four agents, and it heard nothing until the link came back
# (tests/test_host_outages.py). Two workers per other node of the fleet, plus some,
# keep one free whatever host is lost. One worker each elsewhere, as in the
# launcher; idle workers cost nothing per tick (docs/benchmarks.md). A user's
# ZENOH_RUNTIME wins.
def zenoh_runtime_node(fleet_count: int) -> str:
    rx = min(256, 2 * (fleet_count + 4) + 4)
    return ("(app: (worker_threads: 1), acc: (worker_threads: 1), "
            f"tx: (worker_threads: 1), rx: (worker_threads: {rx}), "
            "net: (worker_threads: 1))")


_LISTEN_HINTS = {"99": "this machine has no such address",
                 "98": "another process listens there already"}


def open_failure(text: str) -> str:
    """Why a session did not open, in one line: a listener that cannot bind
    names its endpoint and the reason, without Zenoh's source locations."""
    found = _bind_failure(text)
    if found:
        endpoint, reason, errno = found
        hint = _LISTEN_HINTS.get(errno)
        return (f"cannot listen on {endpoint}: {reason}" + (f" ({hint})" if hint else ""))
    return f"cannot open the Zenoh session: {zenoh_message(Exception(text))}"


def _bind_failure(text: str) -> tuple[str, str, str] | None:
    """(endpoint, reason, errno) of a listener that could not bind: TCP says
    "bound to ENDPOINT: [...: why (os error N)", TLS and QUIC "new TLS
    listener on ADDRESS: ADDRESS: why (os error N)"."""
    tcp = re.search(r"bound to (\S+?): \[.*?: (.*?) \(os error (\d+)\)", text)
    if tcp:
        return tcp.group(1), tcp.group(2), tcp.group(3)
    other = re.search(r"new (TLS|QUIC) listener on (\S+?): (?:\S+: )?(.*?) \(os error (\d+)\)",
                      text)
    if other:
        return f"{other.group(1).lower()}/{other.group(2)}", other.group(3), other.group(4)
    return None
