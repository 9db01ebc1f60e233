"""A node's Zenoh session, the Bus: publishers, subscribers into one queue,
liveliness, and the start and end of a node's part in a run.

Callbacks only put samples on a queue: no Zenoh call and no blocking inside a
callback. Every wait is bounded: a stall beyond ``stall_timeout_s`` aborts the
node with an error (it is failure detection, never a decision). What a node
needs besides its session lives beside it: ``options`` (how it joins),
``keys`` (key expressions, the signed 'ctl'), ``watch`` (is the world still
there), ``counters`` (what it refused), ``endpoints`` (hosts and addresses),
``names`` (its name), ``log`` (its stderr); the names nodes and the command
line use are importable from here too.
"""

from __future__ import annotations

import contextlib
import os
import queue
import secrets
import time
import zlib
from collections import deque
from collections.abc import Iterator
from pathlib import Path

import zenoh

from auvhunt.fleet.auth import CommandAuth
from auvhunt.fleet.batching import Group, gathered, split
from auvhunt.fleet.counters import Counters
from auvhunt.fleet.endpoints import (
    default_listen,
    exposed,
    host_towards,
    no_world_reason,
    parse_endpoint,
    probe,
    reach,
)
from auvhunt.fleet.expiry import CertClock, expiry_note
from auvhunt.fleet.intake import AHEAD
from auvhunt.fleet.keys import RUN_KEY_ENV, Keys, ctl_mac, signed
from auvhunt.fleet.log import NodeError, say
from auvhunt.fleet.machine import Put
from auvhunt.fleet.names import ROLES, NodeName, key_index, key_range, parse_alive
from auvhunt.fleet.netfaults import NetFaults
from auvhunt.fleet.options import (
    STALL_TIMEOUT_S,
    NodeOptions,
    OptionError,
    check_endpoint,
    check_options,
    open_failure,
    zenoh_config,
    zenoh_runtime_node,
)
from auvhunt.fleet.trace import mark as trace
from auvhunt.fleet.watch import WORLD_AWAY_S, WORLD_GONE_GRACE_S, Sample, WorldWatch
from auvhunt.fleet.zenoh_log import init_zenoh_log
from auvhunt.messages import Abort, Control, Event, MessageError, NetFault, Ready, Stats
from auvhunt.messages.batch import MIXED
from auvhunt.messages.control import control_kind
from auvhunt.messages.maps import unpack

__all__ = ["AHEAD", "RUN_KEY_ENV", "ROLES", "STALL_TIMEOUT_S", "WORLD_GONE_GRACE_S", "Bus",
           "NodeError", "NodeOptions", "OptionError", "check_endpoint", "check_options",
           "default_listen", "exposed", "key_index", "open_bus",
           "parse_alive", "parse_endpoint", "probe", "say"]


class Bus:
    """One node's Zenoh session: publishers, subscribers into one queue, liveliness."""

    def __init__(self, session: zenoh.Session, opts: NodeOptions, role: str,
                 index: int = 0) -> None:
        self.s = session
        self.opts = opts
        self.keys = Keys(opts.run_id)
        self.role, self.index = role, index
        # a SimpleQueue: a callback's put and the node's wait for the next
        # sample are C calls, not a Python lock and condition per sample
        self.q: queue.SimpleQueue[Sample] = queue.SimpleQueue()
        self._parts: deque[Sample] = deque()  # the rest of a batch taken from q
        self._subs: list[zenoh.Subscriber[None]] = []
        self._pubs: dict[str, zenoh.Publisher] = {}
        self.name = NodeName(role, index)
        # secure mode: the node leaves once its certificate or the CA expires
        self.certs = CertClock(opts.secure, self.name.identity)
        self.counts = Counters()  # what it refused, reported at the end
        self._token: zenoh.LivelinessToken | None = None
        self.run_key = os.environ.get(RUN_KEY_ENV, "").encode()
        self.watch = WorldWatch(role == "world", self._count_foreign,
                                away_s=WORLD_AWAY_S if role == "agent" else 0.0,
                                may_return=self._world_may_return, why=self.expiry_note)
        # scripted network faults in force here (fleet/netfaults.py)
        self.net = NetFaults(self.name.label, zlib.crc32(opts.run_id.encode()))
        # An agent signs each command with a key of its own, made now and
        # told to the world in its 'ready' (which only the world may read in
        # secure mode); the world pins the first key of each agent and drops
        # a command that is not signed with it (CommandAuth).
        self.cmd_key = secrets.token_bytes(16) if role == "agent" else b""
        self.auth = CommandAuth(opts.secure is not None, pins=role == "world")
        # the agents this process hosts (one, or several with
        # --agents-per-process): index -> its command key, and the full cmd
        # key of each -> the key that signs it
        self.agents: dict[int, bytes] = {}
        self._signs: dict[str, bytes] = {}
        self.group: list[Group] = []  # [(first, last)] when it hosts several agents
        # the samples being taken came as one ``in`` message (a world with
        # the hub): the answers they complete go as one ``out`` message too.
        # Per message, so that a stray ``in`` that completes nothing changes
        # nothing.
        self.mixed_in = False
        self._tokens: list[zenoh.LivelinessToken] = []
        # the run ids of the worlds this node has seen, its own or others (a
        # part started with another --run-id; that world may be gone by the
        # time this node gives up waiting for its own)
        self.other_worlds: set[str] = set()
        if role == "agent":
            self.host_agents([index])

    def host_agents(self, indices: list[int]) -> None:
        """Host these agents in this process (the first is this node's own):
        a command key, a liveliness token and a 'ready' each."""
        self.agents = {i: self.cmd_key if i == self.index else secrets.token_bytes(16)
                       for i in indices}
        self._signs = {self.keys(f"cmd/{i}"): key for i, key in self.agents.items()}
        self.group = [(min(indices), max(indices))] if len(indices) > 1 else []

    def subscribe(self, key: str, tag: str) -> None:
        def cb(sample: zenoh.Sample, tag: str = tag) -> None:
            trace("cb_" + tag)  # in Zenoh's callback thread
            payload = sample.payload.to_bytes()
            if tag == "ctl" and self.run_key:
                mark = sample.attachment
                if not signed(self.run_key, payload,
                              None if mark is None else mark.to_bytes()):
                    self._count_foreign()  # not signed with the run key: not the world's
                    return
                tag = "ctl_signed"
            if tag in ("ctl", "ctl_signed") and self._net_fault(payload):
                return  # for the bus, not the node
            where = str(sample.key_expr)
            if (tag == "cmd" and key_range(where) is None
                    and not self.auth.admits(where, payload, sample.attachment)):
                return  # not signed by the agent the world admitted (a batch: its parts)
            hold = self.net.judge(where[len(self.keys.base) + 1:]) if self.net.active else 0.0
            if hold is None:
                return  # a scripted loss or partition
            item = (tag, where, payload, sample.kind == zenoh.SampleKind.DELETE)
            if hold:
                self.net.hold(hold, lambda: self.q.put(item))
            else:
                self.q.put(item)
        self._subs.append(self.s.declare_subscriber(key, cb))

    def _net_fault(self, payload: bytes) -> bool:
        """Whether a ``ctl`` is the world's start of a network fault (then
        taken into force here)."""
        try:
            if control_kind(unpack(payload, "ctl")) != NetFault.TYPE:
                return False
            self.net.start(NetFault.from_wire(payload))
        except MessageError:
            self.counts.drop()
        return True

    def listen(self, *keys: str, liveliness: bool = False) -> None:
        """Subscribe to each of this run's ``keys`` ("truth", "tx/*"), tagged by
        its first part; with ``liveliness`` also watch every node's token."""
        for key in keys:
            self.subscribe(self.keys(key), key.split("/")[0])
        if liveliness:
            self.watch_liveliness()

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
            self.watch.expect(time.monotonic() + self.opts.start_timeout_s)
            self._subs.append(self.s.liveliness().declare_subscriber(
                self.keys.alive("world"), world, history=True))

            def any_world(sample: zenoh.Sample) -> None:  # of any run: for _no_world
                self.other_worlds.add(str(sample.key_expr).split("/")[1])
            self._subs.append(self.s.liveliness().declare_subscriber(
                "auvhunt/*/alive/world/0", any_world, history=True))
        if token:
            self._token = self.s.liveliness().declare_token(
                self.keys.alive(self.role, self.index))
            self._tokens = [self.s.liveliness().declare_token(self.keys.alive("agent", i))
                            for i in self.agents if i != self.index]

    def put(self, key: str, payload: bytes) -> None:
        # Lockstep cannot lose a message: publishers block rather than drop
        # when a queue is full, and ask for reliable delivery.
        sign = self._signs.get(key)
        if sign:
            self.put_publisher(key).put(payload, attachment=ctl_mac(sign, payload))
        else:
            self.put_publisher(key).put(payload)

    def publish(self, puts: list[Put], groups: list[Group] | None = None,
                mixed: str | None = None) -> None:
        """Publish each (key under the run's base, message or its bytes), in order, the
        messages of the agents of each of ``groups`` (processes hosting
        several; default: this one's own) as one batch per kind, or with
        ``mixed`` as one message per group (fleet/batching.py); this
        process's own answer is one ``out`` when the samples that completed
        it came as one ``in``."""
        if groups is None and self.mixed_in:
            mixed = "out"
        def sign(key: str, payload: bytes) -> bytes | None:
            mine = self._signs.get(self.keys(key))
            return None if mine is None else ctl_mac(mine, payload)
        for key, payload in gathered(puts, self.group if groups is None else groups, sign,
                                     mixed):
            self.put(self.keys(key), payload)

    def more(self) -> bool:
        """Whether the next sample is the next part of the batch the last one
        came in (a node may hold its answers until the batch is through)."""
        return bool(self._parts)

    def put_ctl(self, msg: Control | NetFault) -> None:
        """The world's 'ctl', signed when the run has a key (its bytes)."""
        payload = msg.to_wire()
        pub = self.put_publisher(self.keys("ctl"))
        if self.run_key:
            pub.put(payload, attachment=ctl_mac(self.run_key, payload))
        else:
            pub.put(payload)

    def declare(self, *keys: str) -> None:
        """Declare publishers ahead of use (their matching takes a moment)."""
        for key in keys:
            self.put_publisher(key)

    def put_publisher(self, key: str) -> zenoh.Publisher:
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
        # zenoh's stubs say matching_status is a bool; it is a MatchingStatus
        return all(self.put_publisher(k).matching_status.matching  # type: ignore[attr-defined]
                   for k in keys)

    def ready(self, must_reach: list[str], agent: int | None = None) -> None:
        """Answer the world's start call, once this node's own publishers reach
        their subscribers (a first message on an unmatched publisher is lost).
        The world repeats the call, so a 'not yet' costs one round. ``agent``:
        the answer of that one of the agents this process hosts."""
        name = self.name if agent is None else NodeName("agent", agent)
        key = self.keys(f"ready/{name.key}")
        cmd_key = self.agents.get(name.index, b"") if name.kind == "agent" else b""
        if self.matched([*must_reach, key]):
            self.put(key, Ready(self.opts.scenario_digest, self.opts.scenario_values,
                                cmd_key.hex(), self.host(),
                                list(self.group[0]) if self.group else []).to_wire())

    def get(self, timeout_s: float | None = None) -> Sample:
        """The next sample. A world that vanishes before its 'end' or 'abort'
        ends this node at once (NodeError), not at the stall timeout; after
        them it is the normal end and is skipped."""
        item = self._next(timeout_s or self.opts.stall_timeout_s, None)
        assert item is not None  # without ``until`` it returns or raises
        return item

    def get_before(self, until: float) -> Sample | None:
        """The next sample, or None once ``time.monotonic()`` reaches ``until``
        (the real-time clock's end of a tick)."""
        return self._next(self.opts.stall_timeout_s, until)

    def _next(self, wait: float, until: float | None) -> Sample | None:
        """The next sample the node should see (``WorldWatch``), None once
        ``until`` has come; NodeError after ``wait`` of silence."""
        deadline = time.monotonic() + wait
        while True:
            now = time.monotonic()
            if until is not None and now >= until:
                return None
            if now >= self.certs.at:
                raise NodeError(self.certs.error())
            due = min(self.watch.wait_until(now, deadline, until), self.certs.at)
            try:
                if self._parts:
                    item = self._parts.popleft()
                else:
                    item = self.q.get(timeout=max(0.0, due - time.monotonic()))
                    self.mixed_in = item[0] == "in"
                    if key_range(item[1]) is not None:  # a batch: its parts one by one
                        self._parts.extend(split(item, self.counts, self.auth.admits,
                                                 self.opts.fleet_count or None))
                        continue
                    if item[0] in MIXED:  # 'in' or 'out' of no agents' range: not ours
                        self.counts.drop()
                        continue
            except queue.Empty:
                if time.monotonic() >= self.certs.at:
                    continue  # said at the top
                if self.watch.on_silence(time.monotonic(), until, self._no_world,
                                         f"{self.name.tag}: nothing heard for {wait:g} s"):
                    return None
                continue
            seen = self.watch.on_sample(item, time.monotonic())
            if seen is not None:
                return seen

    def _no_world(self) -> str:
        """Why no world came (``endpoints.no_world_reason``)."""
        o = self.opts
        return no_world_reason(o.connect, o.run_id, o.start_timeout_s, bool(o.secure),
                               self.other_worlds)

    def expiry_note(self) -> str:
        """Secure mode: a clause naming a certificate of the folder that has
        expired (its links closed), '' if none has."""
        return expiry_note(Path(self.opts.secure)) if self.opts.secure else ""

    def _world_may_return(self) -> bool:
        """Whether a world that vanished may come back: some endpoint this
        node connects to is unreachable (a link cut) or still listening, not
        refused by its host (the world's process is gone)."""
        ends = [e for e in self.opts.connect if e.startswith(("tcp/", "tls/"))]
        seen = {e: reach(e) for e in ends}
        back = any(r != "refused" for r in seen.values())
        if back:
            say(self.role, self.index, "warning", "the world vanished and "
                f"{', '.join(f'{e} is {r}' for e, r in seen.items())}: a link cut? "
                f"waiting up to {WORLD_AWAY_S:g} s for the world to call this node back")
        return back

    def _count_foreign(self) -> None:
        if self.counts.foreign():
            why = ("not signed with the run key" if self.run_key
                   else "its node is still there")
            say(self.role, self.index, "warning", f"ignored a 'ctl' that the world did not "
                f"send ({why}; {self.counts.foreign_ctl} so far)")

    def poll(self, timeout_s: float) -> Sample | None:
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

    def aborted(self, msg: Abort) -> int:
        """The world's 'abort': say why on stderr; exit code 1, so that a
        machine running only part of the fleet reports the failure too."""
        say(self.role, self.index, "error",
            f"the world aborted the run: {msg.reason or 'no reason given'}")
        return 1

    def publish_stats(self, events: list[Event] | None = None) -> None:
        """This node's counts at the end (and its telemetry events: the channel);
        the other agents this process hosts report none of their own."""
        self.put(self.keys(f"stats/{self.name.key}"), self.stats(events).to_wire())
        for i in self.agents:
            if i != self.index:
                self.put(self.keys(f"stats/agent/{i}"),
                         Stats("agent", i, 0, 0, 0, self.host(), []).to_wire())

    def stats(self, events: list[Event] | None = None) -> Stats:
        """This node's counts (and its telemetry events), as ``stats`` says them."""
        c = self.counts
        return Stats(self.role, self.index, c.dropped, c.duplicates, c.foreign_ctl,
                     self.host(), [*(events or []), *self.net.events()])

    def host(self) -> str:
        """This node's host as the others see it (``endpoints.host_towards``)."""
        return host_towards(self.opts.connect or self.opts.listen)


@contextlib.contextmanager
def open_bus(opts: NodeOptions, role: str, index: int = 0,
             make: type[Bus] = Bus) -> Iterator[Bus]:
    """A node's Zenoh session and its Bus (``make``: a subclass), for a
    ``with`` block.

    Opened here, after the process started (a forked session is dead), and
    closed on the way out. A session that cannot open is a NodeError; one that
    cannot close in time (a link to a vanished host) says so on stderr and
    leaves the node's own result as it is.
    """
    # read at the session's first use
    os.environ.setdefault("ZENOH_RUNTIME", zenoh_runtime_node(opts.fleet_count))
    # Zenoh's own log, to this node's stderr (its log file), when RUST_LOG
    # asks for it, and in a secure node the TLS handshakes it refused: what
    # Zenoh refused is reported there and nowhere else (fleet/zenoh_log.py)
    init_zenoh_log(bool(opts.secure) and role != "launcher")
    try:
        session = zenoh.open(zenoh_config(opts, NodeName(role, index).identity))
    except zenoh.ZError as exc:
        raise NodeError(open_failure(str(exc))) from None
    # a line at each end, so that a clean run's logs say when each node was
    # in it; not for the launcher's own session (its stderr is the user's
    # terminal)
    node = role != "launcher"
    if node:
        say(role, index, "info", f"joined run {opts.run_id} as Zenoh session "
            f"{session.info.zid()}")
    try:
        yield make(session, opts, role, index)
    finally:
        if node:
            say(role, index, "info", f"leaving run {opts.run_id}")
        try:
            session.close()
        except zenoh.ZError as exc:
            say(role, index, "warning", f"closing the Zenoh session: {exc}")
