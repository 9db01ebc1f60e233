"""Every message that crosses a boundary between world, channel and brains.

One place for all of them, each with msgpack ``to_wire``/``from_wire``. The
packet is what an AUV sends over the acoustic channel; its fields are the
quantised integers that go on the wire (centimetres, milliseconds), so the
in-process runtime uses exactly the values a distributed run decodes.

Messages are values: never change one after it is made. In-process, one
packet object reaches every receiver and one target fix every AUV that sees
the target. The per-tick ones (packet, fix, observation, command) are not
``frozen`` all the same: a frozen dataclass costs several times as much to
build, and these are built every tick (docs/benchmarks.md). The
distributed runtime decodes one copy per process (an agent process: the
same bytes, the same packet), so its equivalence tests
(tests/test_distributed.py) would show any change made to a shared one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, ClassVar

import msgpack
import numpy as np

CM_PER_M = 100.0
MS_PER_S = 1000.0
NO_TARGET = -1  # target_ms value of a packet that carries no target fix


def m_to_cm(x: float) -> int:
    return int(round(x * CM_PER_M))


def s_to_ms(t: float) -> int:
    return int(round(t * MS_PER_S))


class MessageError(ValueError):
    """A payload that does not decode to a valid message."""


def _ints(values: Any, n: int, what: str) -> tuple[int, ...]:
    if type(values) not in (list, tuple) or len(values) != n:
        raise MessageError(f"{what}: expected {n} fields")
    for v in values:
        if type(v) is not int:  # a bool is not one (nor is any subclass)
            raise MessageError(f"{what}: expected integers, got {v!r}")
    return tuple(values)


@dataclass(slots=True)
class Packet:
    """One AUV's broadcast state report (an acoustic frame).

    Positions in cm, velocities in cm/s, times in ms since the run start.
    ``target_ms`` is when the reported target fix was taken (NO_TARGET if the
    sender has none); ``target_sigma_cm``, its quality, is the standard
    deviation of the fix's position error per axis.
    """

    sender: int
    seq: int
    sent_ms: int
    pos_cm: tuple[int, int]
    vel_cmps: tuple[int, int]
    target_cm: tuple[int, int]
    target_vel_cmps: tuple[int, int]
    target_ms: int
    target_sigma_cm: int

    def to_wire(self) -> bytes:
        return msgpack.packb([self.sender, self.seq, self.sent_ms, *self.pos_cm,
                              *self.vel_cmps, *self.target_cm, *self.target_vel_cmps,
                              self.target_ms, self.target_sigma_cm])

    @classmethod
    def from_wire(cls, data: bytes, known: dict[bytes, Packet] | None = None) -> Packet:
        """The packet of these bytes; with ``known`` (bytes -> packet, filled
        here), the same bytes again give the same packet: one sender's packet
        in the inboxes of several agents of a process is decoded once."""
        if known is None or type(data) is not bytes:
            return cls._decode(data)
        packet = known.get(data)
        if packet is None:
            packet = known[data] = cls._decode(data)
        return packet

    @classmethod
    def _decode(cls, data: bytes) -> Packet:
        try:
            raw = msgpack.unpackb(data)
        except Exception as exc:  # msgpack raises several unrelated types
            raise MessageError(f"packet: not msgpack: {exc}") from None
        f = _ints(raw, 13, "packet")
        if f[0] < 0 or f[1] < 0 or f[12] < 0:
            raise MessageError("packet: negative sender, sequence number or sigma")
        return cls(f[0], f[1], f[2], (f[3], f[4]), (f[5], f[6]), (f[7], f[8]),
                   (f[9], f[10]), f[11], f[12])

    @property
    def sent_s(self) -> float:
        return self.sent_ms / MS_PER_S

    @property
    def has_target(self) -> bool:
        return self.target_ms != NO_TARGET

    @property
    def size_bytes(self) -> int:
        return len(self.to_wire())


def make_packet(sender: int, seq: int, t_s: float, pos_m: np.ndarray, vel_mps: np.ndarray,
                target: TargetFix | None) -> Packet:
    """Quantise a state report into a packet (round half to even). Written out
    value by value: every AUV makes one every tick, and this is half the cost
    of a loop over the values."""
    c = CM_PER_M
    (px, py), (vx, vy) = pos_m.tolist(), vel_mps.tolist()
    if target is None:
        tc, tv, tms, sigma = (0, 0), (0, 0), NO_TARGET, 0
    else:
        (tx, ty), (tvx, tvy) = target.pos_m.tolist(), target.vel_mps.tolist()
        tc, tv = (round(tx * c), round(ty * c)), (round(tvx * c), round(tvy * c))
        tms, sigma = s_to_ms(target.t_s), m_to_cm(target.sigma_m)
    return Packet(sender, seq, s_to_ms(t_s), (round(px * c), round(py * c)),
                  (round(vx * c), round(vy * c)), tc, tv, tms, sigma)


@dataclass(slots=True)
class TargetFix:
    """A target position and velocity known at time ``t_s``; ``sigma_m`` is the
    standard deviation of its position error per axis (its quality)."""

    pos_m: np.ndarray
    vel_mps: np.ndarray
    t_s: float
    sigma_m: float = 0.0


Contact = tuple[float, float, float, float, float]  # x, y (m), vx, vy (m/s), radius (m)


@dataclass(slots=True)
class Contacts:
    """Bodies one AUV's sonar senses this tick, nearest first and with no
    identity: per body its position and velocity in the AUV's own
    navigation frame (its believed position plus the sensed offset) and its
    radius, as plain floats (the safety layer reads them one by one)."""

    rows: list[Contact]

    def __len__(self) -> int:
        return len(self.rows)

    @property
    def pos_m(self) -> np.ndarray:
        return np.array([r[:2] for r in self.rows], dtype=float).reshape(-1, 2)

    @property
    def vel_mps(self) -> np.ndarray:
        return np.array([r[2:4] for r in self.rows], dtype=float).reshape(-1, 2)

    @property
    def radius_m(self) -> np.ndarray:
        return np.array([r[4] for r in self.rows], dtype=float)


@dataclass(slots=True)
class Observation:
    """What the world tells AUV ``agent`` at tick ``tick`` (its own sensors).

    ``obstacles_m`` and ``obstacle_vel_mps`` are (m, 2) arrays of the obstacles
    within sensing range; ``target`` is a detection if the target is in range.
    ``contacts`` are the bodies the AUV's own sonar senses (other hulls and
    obstacles, with no identity; empty unless ``fleet.safety_barrier``).
    """

    agent: int
    tick: int
    t_s: float
    pos_m: np.ndarray
    vel_mps: np.ndarray
    obstacles_m: np.ndarray
    obstacle_vel_mps: np.ndarray
    target: TargetFix | None
    contacts: Contacts | None = None

    KEY: ClassVar[str] = "obs/<i>"
    FIELDS: ClassVar[str] = (
        "agent, tick, t (s), own position [x, y] (m), own velocity (m/s), obstacles in "
        "range (2k floats, m), their velocities (2k floats, m/s), target fix or nil: [x, y, "
        "vx, vy, time of the fix (s), sigma (m)], contacts or nil (5 floats a body: x, y "
        "(m), vx, vy (m/s), radius (m))")

    def __eq__(self, other: object) -> bool:
        # Field by field would compare numpy arrays, whose == is not a bool:
        # two observations are equal when they say the same on the wire.
        if not isinstance(other, Observation):
            return NotImplemented
        return self.to_wire() == other.to_wire()

    def to_wire(self) -> bytes:
        tgt = None if self.target is None else [
            *map(float, self.target.pos_m), *map(float, self.target.vel_mps),
            float(self.target.t_s), float(self.target.sigma_m)]
        c = self.contacts
        con = None if c is None else [float(v) for row in c.rows for v in row]
        return msgpack.packb([self.agent, self.tick, float(self.t_s),
                              [float(v) for v in self.pos_m], [float(v) for v in self.vel_mps],
                              self.obstacles_m.ravel().tolist(),
                              self.obstacle_vel_mps.ravel().tolist(), tgt, con])

    @classmethod
    def from_wire(cls, data: bytes) -> Observation:
        try:
            raw = msgpack.unpackb(data)
            agent, tick, t_s, pos, vel, obs, obv, tgt, con = raw
            pos_a = finite_numbers(pos, 2, "observation.pos")
            vel_a = finite_numbers(vel, 2, "observation.vel")
            obs_a = finite_numbers(obs, len(obs), "observation.obstacles").reshape(-1, 2)
            obv_a = finite_numbers(obv, len(obv), "observation.obstacle_vel").reshape(-1, 2)
            if obs_a.shape != obv_a.shape:
                raise MessageError("observation: obstacle arrays differ in size")
            fix = None
            if tgt is not None:
                ta = finite_numbers(tgt, 6, "observation.target")
                fix = TargetFix(ta[:2], ta[2:4], float(ta[4]), float(ta[5]))
            contacts = None
            if con is not None:
                if not isinstance(con, list) or len(con) % 5:
                    raise MessageError("observation.contacts: expected 5 numbers a body")
                ca = finite_numbers(con, len(con), "observation.contacts").reshape(-1, 5)
                if np.any(ca[:, 4] < 0):
                    raise MessageError("observation: a negative contact radius")
                contacts = Contacts([tuple(r) for r in ca.tolist()])
            if isinstance(agent, bool) or not isinstance(agent, int) or not isinstance(
                    tick, int):
                raise MessageError("observation: agent and tick must be integers")
            return cls(agent, tick, float(t_s), pos_a, vel_a, obs_a, obv_a, fix, contacts)
        except MessageError:
            raise
        except Exception as exc:
            raise MessageError(f"observation: {exc}") from None


def finite_numbers(values: object, n: int, what: str) -> np.ndarray:
    """``n`` finite numbers as a float array, or MessageError naming ``what``."""
    if not isinstance(values, (list, tuple)) or len(values) != n or n % 1:
        raise MessageError(f"{what}: expected {n} numbers")
    # The sum is finite only when every value is a finite number (a NaN or an
    # infinity carries into it, anything else fails to add): a tenth of the
    # cost of numpy's isfinite on a short list, and every tick decodes many.
    try:
        finite = math.isfinite(sum(values))
    except (TypeError, OverflowError):
        finite = False
    if not finite:
        raise MessageError(f"{what}: expected {n} finite numbers")
    arr = np.array(values, dtype=float)
    if arr.shape != (n,):
        raise MessageError(f"{what}: expected {n} finite numbers")
    return arr


@dataclass(slots=True)
class Command:
    """An AUV's acceleration command for the coming step.

    ``compute_s`` (time in the brain) and ``belief`` (what its controller used:
    [[[neighbour id, x, y], ...], [target x, y]]) travel with it for the record.
    """

    agent: int
    tick: int
    accel_mps2: tuple[float, float]
    compute_s: float = 0.0
    belief: BeliefRow = field(default_factory=lambda: [[], []])  # none: no neighbour, no target

    KEY: ClassVar[str] = "cmd/<i>"
    FIELDS: ClassVar[str] = ("agent, tick, ax, ay (m/s^2), compute time (s), belief "
                             "[[[neighbour id, x, y], ...], [] or [target x, y]] (m)")

    def to_wire(self) -> bytes:
        return msgpack.packb([self.agent, self.tick, *self.accel_mps2, self.compute_s,
                              self.belief])

    @classmethod
    def from_wire(cls, data: bytes, n_agents: int | None = None) -> Command:
        """Decode and check every field; with ``n_agents`` the agent and the
        neighbour ids of the belief must be ids of that fleet."""
        try:
            agent, tick, ax, ay, compute_s, belief = msgpack.unpackb(data)
        except Exception as exc:
            raise MessageError(f"command: {exc}") from None
        if not (_id(agent, n_agents) and _id(tick, None)):
            raise MessageError("command: agent and tick must be non-negative integers"
                               + ("" if n_agents is None else f", agent below {n_agents}"))
        if not all(isinstance(v, float) and math.isfinite(v) for v in (ax, ay, compute_s)) \
                or compute_s < 0:
            raise MessageError("command: acceleration and time must be finite floats, "
                               "the time not negative")
        if not valid_belief(belief, n_agents):
            raise MessageError("command: malformed belief")
        return cls(agent, tick, (ax, ay), compute_s, belief)


# What a controller used, as the record keeps it: [[[neighbour id, x, y], ...],
# [] or [target x, y]] (``valid_belief``).
BeliefRow = list[list[list[float]] | list[float]]


def _id(v: Any, n: int | None) -> bool:
    return (isinstance(v, int) and not isinstance(v, bool) and v >= 0
            and (n is None or v < n))


def valid_belief(b: Any, n_agents: int | None = None) -> bool:
    """Whether ``b`` is a controller's belief as the record keeps it:
    [[[neighbour id, x, y], ...], [] or [target x, y]], finite floats, ids
    of a fleet of ``n_agents`` when given."""
    if not (isinstance(b, list) and len(b) == 2 and isinstance(b[0], list)
            and isinstance(b[1], list)):
        return False
    # written out row by row: the world checks every AUV's belief every tick
    finite, n = math.isfinite, n_agents
    for row in b[0]:
        if not (isinstance(row, list) and len(row) == 3):
            return False
        i, x, y = row
        if (not isinstance(i, int) or isinstance(i, bool) or i < 0
                or (n is not None and i >= n)):
            return False
        if not (isinstance(x, float) and isinstance(y, float) and finite(x) and finite(y)):
            return False
    return len(b[1]) in (0, 2) and all(isinstance(v, float) and finite(v) for v in b[1])


def _packets_wire(agent: int, tick: int, packets: list[Packet],
                  packed: dict[int, bytes] | None = None) -> bytes:
    if packed is None:
        return msgpack.packb([agent, tick, [p.to_wire() for p in packets]])
    wires = []
    for p in packets:
        w = packed.get(id(p))
        if w is None:
            w = packed[id(p)] = p.to_wire()
        wires.append(w)
    return msgpack.packb([agent, tick, wires])


def _packets_from_wire(data: bytes, what: str, known: dict[bytes, Packet] | None = None
                       ) -> tuple[int, int, list[Packet]]:
    try:
        agent, tick, raw = msgpack.unpackb(data)
    except Exception as exc:
        raise MessageError(f"{what}: {exc}") from None
    if not (isinstance(agent, int) and isinstance(tick, int) and isinstance(raw, list)) \
            or isinstance(agent, bool) or agent < 0 or tick < 0:
        raise MessageError(f"{what}: expected [agent, tick, [packets]]")
    packets = []
    for r in raw:
        if not isinstance(r, bytes):
            raise MessageError(f"{what}: a packet is not bytes")
        packets.append(Packet.from_wire(r, known))
    return agent, tick, packets


@dataclass(frozen=True, slots=True)
class PacketBatch:
    """Packets of one agent at one tick, as one message."""

    agent: int
    tick: int
    packets: list[Packet]

    KEY: ClassVar[str]
    FIELDS: ClassVar[str] = (
        "agent, tick, [packet bytes, ...]; a packet is an array of 13 integers: sender, "
        "seq, sent (ms), x, y (cm), vx, vy (cm/s), target x, y (cm), target vx, vy (cm/s), "
        "time of the target fix (ms, -1: none), its sigma (cm)")

    def to_wire(self) -> bytes:
        return _packets_wire(self.agent, self.tick, self.packets)

    @classmethod
    def from_wire(cls, data: bytes, known: dict[bytes, Packet] | None = None) -> Any:
        """Decoded and checked; ``known`` as for ``Packet.from_wire``."""
        return cls(*_packets_from_wire(data, cls.__name__.lower(), known))


class Inbox(PacketBatch):
    """What the channel delivered to ``agent`` for ``tick`` (maybe nothing)."""

    __slots__ = ()
    KEY = "inbox/<i>"


class Outbox(PacketBatch):
    """What ``agent`` hands to the channel at ``tick``."""

    __slots__ = ()
    KEY = "tx/<i>"


def inbox_wire(agent: int, tick: int, packets: list[Packet],
               packed: dict[int, bytes] | None = None) -> bytes:
    """An inbox's message; ``packed`` (id of a packet -> its bytes, filled
    here) packs a packet once for all the inboxes it goes into: the caller
    keeps it no longer than the packets (an id is another's after that)."""
    return _packets_wire(agent, tick, packets, packed)
