"""A process of agents' tick as columns: the ``in`` and ``out`` messages of a
world that hosts the channel (``launch --hub``, messages/batch.py).

``in/<a>-<b>`` holds the observations of the agents a .. b and their
inboxes: one array per field for all the observations, and each packet
once, the inboxes naming theirs by place. ``out/<a>-<b>`` holds their
packets and commands the same way, and a signature for each command with
its agent's key (as on ``cmd/<i>``) over the digest of the message's body:
one encoding and one check for the process, not one per agent, and no
per-agent message nested inside (docs/benchmarks.md, section 5, "The
floor").
Decoding checks every field as the per-agent messages' ``from_wire`` do.
"""

from __future__ import annotations

import hashlib
import math
from itertools import chain
from typing import Any

import msgpack
import numpy as np

from auvhunt.messages.maps import unpack
from auvhunt.messages.wire import (
    Command,
    Contacts,
    Inbox,
    MessageError,
    Observation,
    Outbox,
    Packet,
    TargetFix,
    finite_numbers,
    valid_belief,
)

IN_FIELDS = (
    "[observing agents, their ticks, their times (s), positions [x, y, ...] (m), "
    "velocities (m/s), obstacles in range per agent, the obstacles [x, y, ...] (m), "
    "their velocities (m/s), target fix or nil per agent (as in `obs/<i>`), contacts "
    "or nil per agent (as there), [packet, ...] (13 integers each, as in `inbox/<i>`), "
    "[[agent, tick, [place of each of its packets, ...]], ...] (the inboxes)]")
OUT_FIELDS = (
    "[body (bytes), [signature of each command (bytes) or nil, ...]]; the body: "
    "[[[agent, tick, [packet, ...]], ...] (the outboxes), commanding agents, their "
    "ticks, accelerations [ax, ay, ...] (m/s^2), compute times (s), beliefs (as in "
    "`cmd/<i>`)]; a signature is over the SHA-256 digest of the body's bytes")

In = list[tuple[str, Observation | Inbox]]
Out = list[tuple[str, Outbox | Command, bytes | None]]


def digest(body: bytes) -> bytes:
    """What an ``out``'s signatures sign: its body hashed once, so that a
    signature per command costs a short HMAC, not one over the whole body."""
    return hashlib.sha256(body).digest()


def _row(p: Packet) -> list[int]:
    return [p.sender, p.seq, p.sent_ms, *p.pos_cm, *p.vel_cmps, *p.target_cm,
            *p.target_vel_cmps, p.target_ms, p.target_sigma_cm]


def in_wire(observations: list[Observation], inboxes: list[Inbox]) -> bytes:
    """The observations and inboxes of one process of agents, in order."""
    pos: list[float] = []
    vel: list[float] = []
    obst: list[float] = []
    obv: list[float] = []
    counts, targets, contacts = [], [], []
    for o in observations:
        pos += o.pos_m.tolist()
        vel += o.vel_mps.tolist()
        counts.append(len(o.obstacles_m))
        obst += o.obstacles_m.ravel().tolist()
        obv += o.obstacle_vel_mps.ravel().tolist()
        f = o.target
        targets.append(None if f is None else [*map(float, f.pos_m), *map(float, f.vel_mps),
                                               float(f.t_s), float(f.sigma_m)])
        c = o.contacts
        contacts.append(None if c is None else [float(v) for row in c.rows for v in row])
    place: dict[int, int] = {}  # id of a packet -> its place: one in several inboxes
    packets: list[list[int]] = []
    boxes = []
    for box in inboxes:
        at = []
        for p in box.packets:
            j = place.get(id(p))
            if j is None:
                j = place[id(p)] = len(packets)
                packets.append(_row(p))
            at.append(j)
        boxes.append([box.agent, box.tick, at])
    return msgpack.packb([[o.agent for o in observations], [o.tick for o in observations],
                          [float(o.t_s) for o in observations], pos, vel, counts, obst, obv,
                          targets, contacts, packets, boxes])


def out_wire(outboxes: list[Outbox], commands: list[Command],
             sign: Any) -> bytes:
    """The packets and commands of one process of agents, in order; ``sign(agent,
    digest)`` is the signature of that agent's command over the body's digest
    (``digest``), or None."""
    body = msgpack.packb([
        [[o.agent, o.tick, [_row(p) for p in o.packets]] for o in outboxes],
        [c.agent for c in commands], [c.tick for c in commands],
        [v for c in commands for v in c.accel_mps2], [c.compute_s for c in commands],
        [c.belief for c in commands]])
    signs: dict[int, bytes | None] = {}
    mark = digest(body)
    for c in commands:
        if c.agent not in signs:
            signs[c.agent] = sign(c.agent, mark)
    return msgpack.packb([body, [signs[c.agent] for c in commands]])


def _only(values: list[Any], kind: type) -> bool:
    """Whether every value is of type ``kind`` exactly (a bool is no int), in C."""
    return set(map(type, values)) <= {kind}


def _ids(values: Any, first: int, last: int, what: str) -> list[int]:
    if type(values) is not list or not _only(values, int) or (
            values and not first <= min(values) <= max(values) <= last):
        raise MessageError(f"{what}: an agent that is not one of {first}-{last}")
    return values


def _ticks(values: Any, k: int, what: str) -> list[int]:
    if type(values) is not list or len(values) != k or not _only(values, int) or (
            values and min(values) < 0):
        raise MessageError(f"{what}: expected {k} ticks, non-negative integers")
    return values


def _packets(rows: Any) -> list[Packet]:
    """Packets of their rows of 13 integers, as ``Packet.from_wire`` checks them."""
    if type(rows) is not list or not _only(rows, list) or not set(map(len, rows)) <= {13} \
            or not _only(list(chain.from_iterable(rows)), int):
        raise MessageError("packet: expected 13 integers")
    if any(r[0] < 0 or r[1] < 0 or r[12] < 0 for r in rows):
        raise MessageError("packet: negative sender, sequence number or sigma")
    return [Packet(r[0], r[1], r[2], (r[3], r[4]), (r[5], r[6]), (r[7], r[8]), (r[9], r[10]),
                   r[11], r[12]) for r in rows]


def in_from_wire(data: bytes, first: int, last: int) -> In:
    """The (kind, message) of an ``in`` of the agents ``first`` .. ``last``: the
    observations, then the inboxes; MessageError for anything malformed."""
    raw = unpack(data, "in")
    if type(raw) is not list or len(raw) != 12:
        raise MessageError("in: expected 12 columns")
    agents, ticks, times, pos, vel, counts, obst, obv, targets, contacts, rows, boxes = raw
    k = len(_ids(agents, first, last, "in"))
    _ticks(ticks, k, "in")
    t = finite_numbers(times, k, "in: times").tolist()
    pos_a = finite_numbers(pos, 2 * k, "in: positions").reshape(-1, 2)
    vel_a = finite_numbers(vel, 2 * k, "in: velocities").reshape(-1, 2)
    if type(counts) is not list or len(counts) != k or not _only(counts, int) or (
            counts and min(counts) < 0):
        raise MessageError(f"in: expected {k} obstacle counts")
    m = sum(counts)
    obst_a = finite_numbers(obst, 2 * m, "in: obstacles").reshape(-1, 2)
    obv_a = finite_numbers(obv, 2 * m, "in: obstacle velocities").reshape(-1, 2)
    if type(targets) is not list or len(targets) != k or type(contacts) is not list \
            or len(contacts) != k:
        raise MessageError(f"in: expected {k} target fixes and {k} contact lists")
    cut = [0, *np.cumsum(counts).tolist()] if k else [0]
    out: In = []
    for j in range(k):
        out.append(("obs", Observation(agents[j], ticks[j], t[j], pos_a[j], vel_a[j],
                                       obst_a[cut[j]:cut[j + 1]], obv_a[cut[j]:cut[j + 1]],
                                       _fix(targets[j]), _contacts(contacts[j]))))
    packets = _packets(rows)
    who, when, places = _boxes(boxes, first, last, "in")
    at = list(chain.from_iterable(places))
    if at and not (_only(at, int) and 0 <= min(at) and max(at) < len(packets)):
        raise MessageError("in: an inbox names a packet the message does not hold")
    out += [("inbox", Inbox(a, tick, [packets[i] for i in p]))
            for a, tick, p in zip(who, when, places, strict=True)]
    return out


def _boxes(boxes: Any, first: int, last: int,
           what: str) -> tuple[list[int], list[int], list[list[Any]]]:
    """The agents, ticks and contents of rows [agent, tick, [...]], all checked at once."""
    if type(boxes) is not list or not _only(boxes, list) or not set(map(len, boxes)) <= {3}:
        raise MessageError(f"{what}: a box is not [agent, tick, [...]]")
    who, when, inner = [b[0] for b in boxes], [b[1] for b in boxes], [b[2] for b in boxes]
    _ids(who, first, last, what)
    _ticks(when, len(boxes), what)
    if not _only(inner, list):
        raise MessageError(f"{what}: a box is not [agent, tick, [...]]")
    return who, when, inner


def _fix(tgt: Any) -> TargetFix | None:
    if tgt is None:
        return None
    ta = finite_numbers(tgt, 6, "in: a target fix")
    return TargetFix(ta[:2], ta[2:4], float(ta[4]), float(ta[5]))


def _contacts(con: Any) -> Contacts | None:
    if con is None:
        return None
    if type(con) is not list or len(con) % 5:
        raise MessageError("in: contacts, expected 5 numbers a body")
    ca = finite_numbers(con, len(con), "in: contacts").reshape(-1, 5)
    if np.any(ca[:, 4] < 0):
        raise MessageError("in: a negative contact radius")
    return Contacts([tuple(r) for r in ca.tolist()])


def out_from_wire(data: bytes, first: int, last: int,
                  n_agents: int | None = None) -> tuple[bytes, Out]:
    """The digest of the body of an ``out`` of the agents ``first`` .. ``last``
    (what its signatures sign) and its (kind, message, signature): the
    outboxes, then the commands; MessageError for anything malformed (an
    agent of ``n_agents`` or more, too)."""
    if n_agents is not None:
        last = min(last, n_agents - 1)
    raw = unpack(data, "out")
    if not (type(raw) is list and len(raw) == 2 and type(raw[0]) is bytes
            and type(raw[1]) is list):
        raise MessageError("out: expected [body, signatures]")
    body, signs = raw
    fields = unpack(body, "out")
    if type(fields) is not list or len(fields) != 6:
        raise MessageError("out: expected a body of 6 columns")
    boxes, agents, ticks, accel, times, beliefs = fields
    k = len(_ids(agents, first, last, "out"))
    _ticks(ticks, k, "out")
    if not (type(accel) is list and len(accel) == 2 * k and type(times) is list
            and len(times) == k and _only(accel, float) and _only(times, float)
            and (not times or min(times) >= 0) and math.isfinite(sum(accel) + sum(times))):
        raise MessageError("out: accelerations and times must be finite floats, the "
                           "times not negative")
    if not (type(beliefs) is list and len(beliefs) == k
            and all(valid_belief(b, n_agents) for b in beliefs)):
        raise MessageError("out: a malformed belief")
    if len(signs) != k or not all(s is None or type(s) is bytes for s in signs):
        raise MessageError(f"out: expected {k} signatures")
    who, when, rows = _boxes(boxes, first, last, "out")
    packets = iter(_packets(list(chain.from_iterable(rows))))  # all checked at once
    out: Out = [("tx", Outbox(a, tick, [next(packets) for _ in r]), None)
                for a, tick, r in zip(who, when, rows, strict=True)]
    out += [("cmd", Command(agents[j], ticks[j], (accel[2 * j], accel[2 * j + 1]), times[j],
                            beliefs[j]), signs[j]) for j in range(k)]
    return digest(body), out
