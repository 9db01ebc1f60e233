"""Zenoh endpoints (``tcp/HOST:PORT``, maybe ``?...`` or ``#...`` after it)
and what a node finds out from them: whether they stay on this machine,
where to listen, what answers at one, and this node's host as the world sees
it. No Zenoh here: the launcher uses it before any session exists.
"""

from __future__ import annotations

import ipaddress
import random
import socket
from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True)
class Endpoint:
    """An endpoint's protocol and address (``HOST:PORT``, without what
    follows ``?`` or ``#``); the host as written (``[::1]`` keeps its brackets)."""

    proto: str
    address: str

    @property
    def host(self) -> str:
        return self.address.rpartition(":")[0]

    @property
    def port(self) -> str:
        return self.address.rpartition(":")[2]

    @property
    def bare_host(self) -> str:
        """The host without IPv6 brackets."""
        return self.host.strip("[]")


def parse_endpoint(endpoint: str) -> Endpoint:
    """``proto/address?query#config`` -> Endpoint(proto, address); never fails
    (an empty part stays empty: ``check_endpoint`` judges)."""
    proto, _, rest = endpoint.partition("/")
    return Endpoint(proto, rest.split("?")[0].split("#")[0])


def on_loopback(endpoint: str) -> bool:
    """Whether a Zenoh endpoint names this machine's loopback."""
    host = parse_endpoint(endpoint).bare_host
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def default_listen(connect: list[str], secure: bool = False) -> list[str]:
    """Where a node listens when not told: loopback for a fleet on one
    machine; every interface once it connects to another machine, since peers
    talk to each other directly (the world does not forward between them), so
    the nodes on other hosts must be able to reach this one. TLS in secure
    mode."""
    proto = "tls" if secure else "tcp"
    if all(on_loopback(e) for e in connect):
        return [f"{proto}/127.0.0.1:0"]
    return [f"{proto}/0.0.0.0:0"]


def exposed(endpoints: list[str]) -> list[str]:
    """The endpoints that listen beyond this machine's loopback."""
    return [e for e in endpoints if not on_loopback(e)]


def probe(endpoint: str, timeout_s: float = 1.0) -> str:
    """What is at a tcp/tls endpoint: 'nothing' (refused or unreachable) or
    'something' (a listener accepted a connection)."""
    e = parse_endpoint(endpoint)
    try:
        with socket.create_connection((e.bare_host, int(e.port)), timeout=timeout_s):
            return "something"
    except (OSError, ValueError):
        return "nothing"


def reach(endpoint: str, timeout_s: float = 1.0) -> str:
    """Whether a tcp/tls endpoint's host can be reached: 'listening' (a
    listener accepted), 'refused' (the host answered: nothing listens) or
    'unreachable' (no route, or no answer within ``timeout_s``: a link down)."""
    e = parse_endpoint(endpoint)
    try:
        with socket.create_connection((e.bare_host, int(e.port)), timeout=timeout_s):
            return "listening"
    except ConnectionRefusedError:
        return "refused"
    except (OSError, ValueError):
        return "unreachable"


def host_towards(ends: list[str]) -> str:
    """This node's host as the others see it: its address on the way to the
    first of ``ends`` (where it connects, or else listens), so that the nodes
    of one machine of a fleet over several share it; the host name if that
    says nothing (no endpoint, every interface, or loopback: a world that
    listens on every interface and the nodes of its machine that reach it
    on 127.0.0.1 are then one host)."""
    e = parse_endpoint(ends[0]) if ends else Endpoint("", "")
    hostname = e.bare_host
    if not hostname or hostname in ("0.0.0.0", "::"):
        return socket.gethostname()
    try:
        with socket.socket(socket.AF_INET6 if ":" in hostname else socket.AF_INET,
                           socket.SOCK_DGRAM) as s:
            s.connect((hostname, int(e.port or 9)))  # picks a route, sends nothing
            mine = str(s.getsockname()[0])
    except (OSError, ValueError):
        return socket.gethostname()
    return socket.gethostname() if ipaddress.ip_address(mine).is_loopback else mine


def ephemeral_low() -> int:
    """Lowest port the kernel hands out on its own (outgoing connections, port 0)."""
    try:
        return int(Path("/proc/sys/net/ipv4/ip_local_port_range").read_text().split()[0])
    except (OSError, ValueError, IndexError):
        return 32768


def free_port(rng: random.Random | None = None, attempts: int = 64) -> int:
    """A loopback port that is free now, below the kernel's ephemeral range.

    The world binds it a moment later, in its own process. A port the kernel
    itself picked (bind to 0) can meanwhile become the local end of another
    session's outgoing connection ("Address already in use", seen once in
    the test suite); ports below the ephemeral range are never handed out so.
    """
    rng = rng or random.Random()
    low = max(ephemeral_low(), 10001)
    for _ in range(attempts):
        port = rng.randrange(10000, low)
        with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
            try:
                s.bind(("127.0.0.1", port))
            except OSError:
                continue
            return port
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def interface_addresses() -> list[str]:
    """This machine's IPv4 addresses, one per interface that has one (Linux)."""
    import fcntl
    import struct

    out = []
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        for _, name in socket.if_nameindex():
            try:
                raw = fcntl.ioctl(s.fileno(), 0x8915,  # SIOCGIFADDR
                                  struct.pack("256s", name[:15].encode()))
            except OSError:
                continue
            out.append(socket.inet_ntoa(raw[20:24]))
    return out


def no_world_reason(connect: list[str], run_id: str, start_timeout_s: float, secure: bool,
                    other_worlds: set[str]) -> str:
    """Why no world of run ``run_id`` came to a node that connects to
    ``connect``: a world of another run did (``other_worlds``), nothing
    listens at the endpoint, or something does but it is not a world of this
    run (another run id; in ``secure`` mode, a peer that refused this node's
    certificate)."""
    wait = f"within {start_timeout_s:g} s"
    ends = [e for e in connect if e.startswith(("tcp/", "tls/"))]
    others = sorted(other_worlds - {run_id})
    if others:
        return (f"no world node of run {run_id!r} appeared {wait}, but one of "
                f"run {', '.join(map(repr, others))} did: another --run-id?")
    if not ends:
        return f"no world node of run {run_id!r} appeared {wait}"
    idle = [e for e in ends if probe(e) == "nothing"]
    if idle:
        # a world that gave up its own start (its timeout, or a node it
        # refused) has closed its listener by the time this one gives up
        return (f"nothing listens at {', '.join(idle)} ({wait}): is the world "
                "running there, and reachable from this machine? (A world that gave "
                "up its start before this node did listens no more: its log says "
                "why; give the world's part the longest --start-timeout)")
    extra = (", or a peer that refused this node's certificate (one of another "
             "CA, or expired) or whose names.json does not name it" if secure else "")
    return (f"something listens at {', '.join(ends)}, but no world node of run "
            f"{run_id!r} appeared there {wait}: another --run-id{extra}?")
