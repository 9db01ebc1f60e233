"""Zenoh plumbing shared by every node: options, key expressions, the Bus.

Key expressions, all under ``auvhunt/<run>/``: ``obs/<i>``, ``inbox/<i>``,
``cmd/<i>``, ``tx/<i>`` (per agent), ``truth`` and ``rec`` (world), ``chan``
(channel), ``ctl`` (control: start, end, abort), ``stats/<role>/<i>`` (each
node's count of dropped payloads) and liveliness tokens ``alive/<role>/<i>``.

Callbacks only put samples on a queue: no Zenoh call and no blocking inside a
callback. Every wait is bounded: a stall beyond ``stall_timeout_s`` aborts the
node with an error (it is failure detection, never a decision).
"""

from __future__ import annotations

import contextlib
import hashlib
import hmac
import json
import math
import os
import queue
import re
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import msgpack
import zenoh

from auvhunt.fleet.counters import Counters
from auvhunt.fleet.endpoints import (
    default_listen,
    exposed,
    host_towards,
    parse_endpoint,
    probe,
)
from auvhunt.fleet.intake import AHEAD
from auvhunt.fleet.names import ROLES, NodeName, key_index, parse_alive
from auvhunt.messages import MessageError

__all__ = ["AHEAD", "ROLES", "Bus", "NodeError", "NodeOptions", "OptionError", "check_endpoint",
           "check_options", "decode_map", "default_listen", "exposed", "key_index",
           "open_bus", "parse_alive", "probe", "say"]

STALL_TIMEOUT_S = 60.0
# How long a node waits for the world's 'end' once the world's liveliness
# token has vanished before it.
WORLD_GONE_GRACE_S = 2.0


# A secret of the run shared by its nodes out of band (the launcher passes its
# own to the nodes it starts; nodes started by hand take it from here): the
# world signs every 'ctl' with it, and the others drop a 'ctl' it did not sign.
RUN_KEY_ENV = "AUVHUNT_RUN_KEY"


def ctl_mac(key: bytes, payload: bytes) -> bytes:
    """The world's signature of a 'ctl' payload (HMAC-SHA256 under the run key)."""
    return hmac.new(key, payload, hashlib.sha256).digest()


def say(role: str, index: int, level: str, msg: str) -> None:
    """One line on the node's stderr (its log), stamped with UTC wall time."""
    stamp = time.strftime("%Y-%m-%dT%H:%M:%S", time.gmtime())
    ms = int(time.time() * 1000) % 1000
    print(f"{stamp}.{ms:03d}Z auvhunt node {NodeName(role, index).tag}: {level}: {msg}",
          file=sys.stderr, flush=True)


class NodeError(RuntimeError):
    """A node cannot go on (missing peers, stalled run)."""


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
    scenario_values: dict[str, Any] = field(default_factory=dict)  # its to_dict
    secure: str | None = None  # secure mode: the certificate folder (auvhunt.fleet.secure)
    fleet_count: int = 0  # agents of the fleet, for secure mode's access rules


class OptionError(ValueError):
    """A node option (endpoint, Zenoh setting) that cannot be used; the message
    names the option and its value."""


def _zenoh_message(exc: Exception) -> str:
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


def check_options(opts: NodeOptions) -> None:
    """Everything in ``opts`` that a session would refuse, named before any
    session opens (OptionError)."""
    for flag, endpoints in (("--connect", opts.connect), ("--listen", opts.listen)):
        for e in endpoints:
            check_endpoint(flag, e)
            if opts.secure and not e.startswith("tls/"):
                raise OptionError(f"{flag} {e!r}: secure mode speaks TLS only; give "
                                  f"tls/{e.partition('/')[2] or 'HOST:PORT'}")
    if opts.zenoh_config:
        try:
            zenoh.Config.from_file(opts.zenoh_config)
        except zenoh.ZError as exc:
            raise OptionError(f"--zenoh-config {opts.zenoh_config}: "
                              f"{_zenoh_message(exc)}") from None
    for item in opts.cfg:
        key, sep, value = item.partition(":")
        if not sep or not key:
            raise OptionError(f"--cfg {item!r}: expected KEY:VALUE (VALUE in JSON5)")
        try:
            zenoh.Config().insert_json5(key, value)
        except zenoh.ZError as exc:
            raise OptionError(f"--cfg {item!r}: {_zenoh_message(exc)}") from None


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


class Keys:
    def __init__(self, run_id: str) -> None:
        self.base = f"auvhunt/{run_id}"

    def __call__(self, *parts: object) -> str:
        return "/".join([self.base, *map(str, parts)])

    def alive(self, role: str, index: int = 0) -> str:
        return self(f"alive/{NodeName(role, index).key}")


class Bus:
    """One node's Zenoh session: publishers, subscribers into one queue, liveliness."""

    def __init__(self, session: zenoh.Session, opts: NodeOptions, role: str,
                 index: int = 0) -> None:
        self.s = session
        self.opts = opts
        self.keys = Keys(opts.run_id)
        self.role, self.index = role, index
        self.q: queue.Queue[tuple[str, str, bytes, bool]] = queue.Queue()
        self._subs: list[Any] = []
        self._pubs: dict[str, Any] = {}
        self.name = NodeName(role, index)
        self.counts = Counters()  # what it refused, reported at the end
        self._token: Any = None
        self._ended = False  # the world has said 'end' or 'abort' (and left)
        self._ending: tuple[tuple[str, str, bytes, bool], float] | None = None
        self.run_key = os.environ.get(RUN_KEY_ENV, "").encode()
        self._world_seen = role == "world"  # its liveliness token, once
        self._world_due = math.inf  # when a node gives up waiting for the world
        self._world_gone_at: float | None = None  # its token vanished (before 'end'?)

    def subscribe(self, key: str, tag: str) -> None:
        def cb(sample: zenoh.Sample, tag: str = tag) -> None:
            payload = sample.payload.to_bytes()
            if tag == "ctl" and self.run_key:
                mark = sample.attachment
                if mark is None or not hmac.compare_digest(
                        mark.to_bytes(), ctl_mac(self.run_key, payload)):
                    self._count_foreign()  # not signed with the run key: not the world's
                    return
                tag = "ctl_signed"
            self.q.put((tag, str(sample.key_expr), payload,
                        sample.kind == zenoh.SampleKind.DELETE))
        self._subs.append(self.s.declare_subscriber(key, cb))

    def watch_liveliness(self) -> None:
        """Liveliness of every node of the run, with the ones already there."""
        def cb(sample: zenoh.Sample) -> None:
            self.q.put(("alive", str(sample.key_expr), b"",
                        sample.kind == zenoh.SampleKind.DELETE))
        self._subs.append(self.s.liveliness().declare_subscriber(
            self.keys("alive/**"), cb, history=True))

    def announce(self, token: bool = True) -> None:
        """Declare this node's liveliness token (after its subscribers); every
        node but the world also watches the world's token (see ``get``): it
        must appear within the start timeout, and vanishes only after the
        world's 'end' or 'abort'. A viewer watches without a token of its own."""
        if self.role != "world":
            def world(sample: zenoh.Sample) -> None:
                gone = sample.kind == zenoh.SampleKind.DELETE
                self.q.put(("world_gone" if gone else "world_here", str(sample.key_expr),
                            b"", gone))
            self._world_due = time.monotonic() + self.opts.start_timeout_s
            self._subs.append(self.s.liveliness().declare_subscriber(
                self.keys.alive("world"), world, history=True))
        if token:
            self._token = self.s.liveliness().declare_token(
                self.keys.alive(self.role, self.index))

    def put(self, key: str, payload: bytes) -> None:
        # Lockstep cannot lose a message: publishers block rather than drop
        # when a queue is full, and ask for reliable delivery.
        self.put_publisher(key).put(payload)

    def publish(self, puts: list[tuple[str, bytes]]) -> None:
        """Publish each (key under the run's base, payload), in order."""
        for key, payload in puts:
            self.put(self.keys(key), payload)

    def put_ctl(self, msg: dict[str, Any]) -> None:
        """The world's 'ctl', signed when the run has a key."""
        payload = msgpack.packb(msg)
        pub = self.put_publisher(self.keys("ctl"))
        if self.run_key:
            pub.put(payload, attachment=ctl_mac(self.run_key, payload))
        else:
            pub.put(payload)

    def declare(self, *keys: str) -> None:
        """Declare publishers ahead of use (their matching takes a moment)."""
        for key in keys:
            self.put_publisher(key)

    def put_publisher(self, key: str) -> Any:
        pub = self._pubs.get(key)
        if pub is None:
            # express: send at once rather than batch; the lockstep tick is
            # a chain of small messages, so latency is what counts.
            pub = self._pubs[key] = self.s.declare_publisher(
                key, congestion_control=zenoh.CongestionControl.BLOCK,
                reliability=zenoh.Reliability.RELIABLE, express=True)
        return pub

    def matched(self, keys: list[str]) -> bool:
        """Whether every one of these publishers reaches a subscriber."""
        return all(self.put_publisher(k).matching_status.matching for k in keys)

    def ready(self, must_reach: list[str]) -> None:
        """Answer the world's start call, once this node's own publishers reach
        their subscribers (a first message on an unmatched publisher is lost).
        The world repeats the call, so a 'not yet' costs one round."""
        key = self.keys(f"ready/{self.name.key}")
        if self.matched([*must_reach, key]):
            self.put(key, msgpack.packb({"digest": self.opts.scenario_digest,
                                         "values": self.opts.scenario_values}))

    def get(self, timeout_s: float | None = None) -> tuple[str, str, bytes, bool]:
        """The next sample. A world that vanishes before its 'end' or 'abort'
        ends this node at once (NodeError), not at the stall timeout; after
        them it is the normal end and is skipped."""
        item = self._next(timeout_s or self.opts.stall_timeout_s, None)
        assert item is not None  # without ``until`` it returns or raises
        return item

    def get_before(self, until: float) -> tuple[str, str, bytes, bool] | None:
        """The next sample, or None once ``time.monotonic()`` reaches ``until``
        (the real-time clock's end of a tick)."""
        return self._next(self.opts.stall_timeout_s, until)

    def _next(self, wait: float, until: float | None) -> tuple[str, str, bytes, bool] | None:
        deadline = time.monotonic() + wait
        while True:
            now = time.monotonic()
            due = deadline if self._world_seen else min(deadline, self._world_due)
            if until is not None:
                if now >= until:
                    return None
                due = min(due, until)
            if self._ending is not None:  # an 'end' or 'abort' waiting for the world to go
                if now >= self._ending[1] + WORLD_GONE_GRACE_S:
                    self._foreign()
                else:
                    due = min(due, self._ending[1] + WORLD_GONE_GRACE_S)
            gone_at = None if self._ended else self._world_gone_at
            if gone_at is not None:
                due = min(due, gone_at + WORLD_GONE_GRACE_S)
                if now >= due:
                    raise NodeError("the world node vanished before the end of the run")
            try:
                item = self.q.get(timeout=max(0.0, due - time.monotonic()))
            except queue.Empty:
                if until is not None and time.monotonic() >= until:
                    return None
                if self._ending is not None or (
                        not self._ended and self._world_gone_at is not None
                        and time.monotonic() < self._world_gone_at + WORLD_GONE_GRACE_S):
                    continue  # the checks above decide
                if gone_at is not None:
                    raise NodeError("the world node vanished before the end of the run"
                                    ) from None
                if not self._world_seen:
                    raise NodeError(self._no_world()) from None
                raise NodeError(f"{self.name.tag}: nothing heard for "
                                f"{wait:g} s") from None
            if item[0] == "world_here":
                self._world_seen = True
                continue
            if item[0] == "ctl_signed":  # the world's for sure: no need to wait
                item = ("ctl", *item[1:])
                self._ended = self._ended or _final(item[2])
                return item
            if item[0] == "ctl" and not self._ended and self.role != "world":
                if _final(item[2]):
                    # Zenoh in plain mode does not say who published a sample,
                    # but the world sends 'end' and 'abort' only as it leaves,
                    # withdrawing its liveliness token at once: one is the
                    # world's if the token goes within WORLD_GONE_GRACE_S. Till
                    # then the node goes on (a forgery costs it nothing); the
                    # latest one is taken, the others count as foreign.
                    if self._world_gone_at is not None:
                        self._ended = True
                        return item
                    if self._ending is not None:
                        self._foreign()
                    self._ending = (item, time.monotonic())
                    continue
            elif item[0] == "world_gone":
                if self._ending is not None:
                    item, self._ending, self._ended = self._ending[0], None, True
                    return item
                # Liveliness travels apart from data: the world's last 'end'
                # may still be on its way (seen across hosts). Wait for it a
                # moment; without it the world really vanished.
                if not self._ended and self._world_gone_at is None:
                    self._world_gone_at = time.monotonic()
                continue
            return item

    def _no_world(self) -> str:
        """Why no world came: nothing listens at the endpoint, or something
        does but it is not a world of this run (another run id; in secure
        mode, a peer that refused this node's certificate)."""
        wait = f"within {self.opts.start_timeout_s:g} s"
        ends = [e for e in self.opts.connect if e.startswith(("tcp/", "tls/"))]
        if not ends:
            return f"no world node of run {self.opts.run_id!r} appeared {wait}"
        idle = [e for e in ends if probe(e) == "nothing"]
        if idle:
            return (f"nothing listens at {', '.join(idle)} ({wait}): is the world "
                    "running there, and reachable from this machine?")
        extra = (" or refused this node's certificate (is it of the fleet's CA, "
                 "and still valid?)" if self.opts.secure else "")
        return (f"something listens at {', '.join(ends)}, but no world node of run "
                f"{self.opts.run_id!r} appeared there {wait}: another --run-id{extra}?")

    def _foreign(self) -> None:
        """Drop the 'end' or 'abort' the world did not send."""
        self._ending = None
        self._count_foreign()

    def _count_foreign(self) -> None:
        if self.counts.foreign():
            why = ("not signed with the run key" if self.run_key
                   else "its node is still there")
            say(self.role, self.index, "warning", f"ignored a 'ctl' that the world did not "
                f"send ({why}; {self.counts.foreign_ctl} so far)")

    def poll(self, timeout_s: float) -> tuple[str, str, bytes, bool] | None:
        """The next sample within ``timeout_s``, None if none came; no world
        checks (for the start handshake and the end's last counts)."""
        try:
            return self.q.get(timeout=max(0.0, timeout_s))
        except queue.Empty:
            return None

    def withdraw(self) -> None:
        """Undeclare this node's liveliness token (the world, as it ends)."""
        if self._token is not None:
            self._token.undeclare()
            self._token = None

    def aborted(self, msg: dict[str, Any]) -> int:
        """The world's 'abort': say why on stderr; exit code 1, so that a
        machine running only part of the fleet reports the failure too."""
        say(self.role, self.index, "error",
            f"the world aborted the run: {msg.get('reason', 'no reason given')}")
        return 1

    def publish_stats(self, events: list[dict[str, Any]] | None = None) -> None:
        """This node's counts at the end (and its telemetry events: the channel)."""
        self.put(self.keys(f"stats/{self.name.key}"),
                 msgpack.packb({"role": self.role, "index": self.index,
                                **self.counts.as_dict(), "host": self.host(),
                                "events": events or []}))

    def host(self) -> str:
        """This node's host as the others see it (``endpoints.host_towards``)."""
        return host_towards(self.opts.connect or self.opts.listen)


def _final(payload: bytes) -> bool:
    """Whether a 'ctl' payload is an 'end' or an 'abort' (a malformed one is
    the node's own decoding to count)."""
    try:
        return decode_map(payload, ("type",))["type"] in ("end", "abort")
    except MessageError:
        return False


def decode_map(payload: bytes, required: tuple[str, ...]) -> dict[str, Any]:
    """A msgpack map with the given keys, or MessageError."""
    try:
        obj = msgpack.unpackb(payload, raw=False)
    except Exception as exc:
        raise MessageError(f"not msgpack: {exc}") from None
    if not isinstance(obj, dict) or any(k not in obj for k in required):
        raise MessageError(f"expected a map with {', '.join(required)}")
    return obj


# Zenoh's runtime pools for a node started on its own (`auvhunt node`; the
# launcher sets its own, see launcher.ZENOH_RUNTIME_SMALL). Zenoh gives its
# TCP sockets a 10 s SO_LINGER, and a link whose host has vanished closes
# with unsent data: the close holds its rx worker for those 10 s. Zenoh's
# default of 2 rx workers (the launcher's 1) then drops the links of a lost
# host one or two per linger, and the fleet waits a linger per link
# (tests/test_hosts.py cuts a host of 4 agents). With 8, up to 8 links close at once;
# one worker each elsewhere, as in the launcher. Lockstep speed is the same
# (docs/benchmarks.md). A user's ZENOH_RUNTIME wins.
ZENOH_RUNTIME_NODE = ("(app: (worker_threads: 1), acc: (worker_threads: 1), "
                      "tx: (worker_threads: 1), rx: (worker_threads: 8), "
                      "net: (worker_threads: 1))")


_LISTEN_HINTS = {"99": "this machine has no such address",
                 "98": "another process listens there already"}


def _open_failure(text: str) -> str:
    """Why a session did not open, in one line: a listener that cannot bind
    names its endpoint and the reason, without Zenoh's source locations."""
    bind = re.search(r"bound to (\S+?): \[.*?: (.*?) \(os error (\d+)\)", text)
    if bind:
        endpoint, reason, errno = bind.groups()
        hint = _LISTEN_HINTS.get(errno)
        return (f"cannot listen on {endpoint}: {reason}" + (f" ({hint})" if hint else ""))
    return f"cannot open the Zenoh session: {_zenoh_message(Exception(text))}"


@contextlib.contextmanager
def open_bus(opts: NodeOptions, role: str, index: int = 0) -> Iterator[Bus]:
    """A node's Zenoh session and its Bus, for a ``with`` block.

    Opened here, after the process started (a forked session is dead), and
    closed on the way out. A session that cannot open is a NodeError; one that
    cannot close in time (a link to a vanished host) says so on stderr and
    leaves the node's own result as it is.
    """
    os.environ.setdefault("ZENOH_RUNTIME", ZENOH_RUNTIME_NODE)  # read at first use
    try:
        session = zenoh.open(zenoh_config(opts, NodeName(role, index).identity))
    except zenoh.ZError as exc:
        raise NodeError(_open_failure(str(exc))) from None
    try:
        yield Bus(session, opts, role, index)
    finally:
        try:
            session.close()
        except zenoh.ZError as exc:
            say(role, index, "warning", f"closing the Zenoh session: {exc}")
