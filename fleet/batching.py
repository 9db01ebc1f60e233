"""The bus's batches (messages/batch.py): the per-agent messages of one tick
for the agents of one process gathered into one sample as they leave, and
a batch split back into the samples of the agents' own keys as it comes in,
so that a node's code sees one sample per agent either way.

Outgoing, ``gathered`` encodes what a node puts (its machines hand out
messages) and folds every ``obs``, ``inbox``, ``cmd`` and ``tx`` put of an
agent in one of ``groups`` into that group's batch of the kind, at the
place of its first part; a ``cmd`` part carries the signature its sample
would have carried alone. Incoming, ``split`` checks each part (an agent of
the batch key's range; for ``cmd`` signed by that agent, ``CommandAuth``)
and gives the samples in order; what it refuses is counted as dropped.
With ``mixed`` (``in`` or ``out``) a group's messages of every kind go as
one message of columns (messages/columns.py), and ``split`` gives its
messages decoded, so that no part is decoded twice; an ``out``'s commands
are signed over its body's digest, and each agent's signature is checked
once per message (a forged ``out`` of many commands costs a hash, not a
signature check over the whole message per command).
"""

from __future__ import annotations

from collections.abc import Callable

from auvhunt.fleet.counters import Counters
from auvhunt.fleet.machine import Payload, Put
from auvhunt.fleet.names import key_range
from auvhunt.fleet.watch import Sample
from auvhunt.messages import Inbox, MessageError, inbox_wire
from auvhunt.messages.batch import KINDS, MIXED, batch_parts, batch_wire
from auvhunt.messages.columns import Out, in_from_wire, in_wire, out_from_wire, out_wire

Group = tuple[int, int]


def gathered(puts: list[Put], groups: list[Group],
             sign: Callable[[str, bytes], bytes | None],
             mixed: str | None = None) -> list[tuple[str, bytes]]:
    """``puts`` (keys under the run's base; messages, or their bytes) as
    bytes, with the per-agent messages of the agents of ``groups`` as one
    batch per kind and group (with ``mixed``, one ``mixed`` message per
    group, its columns, messages/columns.py); ``sign(key, payload)`` is the
    signature a part of ``key`` carries (None: none)."""
    packed: dict[int, bytes] = {}  # a packet's bytes, for all the inboxes it is in
    if not groups:
        return [(key, _bytes(payload, packed)) for key, payload in puts]
    group_of = {i: g for g in groups for i in range(g[0], g[1] + 1)}
    out: list[tuple[str, bytes | None]] = []  # None: the batch of that key, made below
    batches: dict[str, dict[str, list[tuple[int, Payload]]]] = {}  # key -> kind -> parts
    for key, payload in puts:
        kind, _, rest = key.partition("/")
        group = group_of.get(int(rest)) if kind in KINDS and rest.isdigit() else None
        if group is None:
            out.append((key, _bytes(payload, packed)))
            continue
        at = f"{mixed or kind}/{group[0]}-{group[1]}"  # a key per group (and kind)
        kinds = batches.get(at)
        if kinds is None:
            kinds = batches[at] = {}
            out.append((at, None))
        kinds.setdefault(kind, []).append((int(rest), payload))
    return [(key, _wire(batches[key], mixed, sign, packed) if x is None else x)
            for key, x in out]


def _bytes(payload: Payload, packed: dict[int, bytes]) -> bytes:
    """A message's bytes (an inbox's packets packed once for all inboxes)."""
    if type(payload) is bytes:
        return payload
    if isinstance(payload, Inbox):
        return inbox_wire(payload.agent, payload.tick, payload.packets, packed)
    return payload.to_wire()  # type: ignore[union-attr]


def _wire(kinds: dict[str, list[tuple[int, Payload]]], mixed: str | None,
          sign: Callable[[str, bytes], bytes | None], packed: dict[int, bytes]) -> bytes:
    extra = sorted(set(kinds) - set(MIXED[mixed])) if mixed else []
    if extra:  # a node's mistake, not a peer's: nothing is left out unsaid
        raise ValueError(f"{mixed}: cannot carry {', '.join(extra)}")
    if mixed == "in":
        return in_wire([p for _, p in kinds.get("obs", [])],  # type: ignore[misc]
                       [p for _, p in kinds.get("inbox", [])])  # type: ignore[misc]
    if mixed == "out":
        return out_wire([p for _, p in kinds.get("tx", [])],  # type: ignore[misc]
                        [p for _, p in kinds.get("cmd", [])],  # type: ignore[misc]
                        lambda agent, mark: sign(f"cmd/{agent}", mark))
    ((kind, parts),) = kinds.items()
    wires = [(agent, _bytes(p, packed)) for agent, p in parts]
    return batch_wire([(agent, w, sign(f"{kind}/{agent}", w)) for agent, w in wires])


def split(item: Sample, counts: Counters,
          admits: Callable[[str, bytes, bytes | None], bool],
          n_agents: int | None = None) -> list[Sample]:
    """A batch sample (or an ``in`` or ``out`` message: its columns'
    messages, decoded) as the samples of its agents' own keys, in order
    (none if it is malformed: counted); a ``cmd`` part not signed by its
    agent is left out (``admits`` counts it)."""
    tag, where, payload, deleted = item
    first, last = key_range(where) or (0, -1)
    if n_agents is not None:  # no agent beyond the fleet, whatever the key says
        last = min(last, n_agents - 1)
    base = where.rsplit("/", 2)[0]
    try:
        if tag == "in":
            return [(kind, f"{base}/{kind}/{msg.agent}", msg, deleted)
                    for kind, msg in in_from_wire(payload, first, last)]
        if tag == "out":
            return _admitted(base, deleted, admits, *out_from_wire(payload, first, last,
                                                                    n_agents))
        parts = batch_parts(payload, first, last)
    except MessageError:
        counts.drop()
        return []
    out: list[Sample] = []
    for agent, inner, mark in parts:
        key = f"{base}/{tag}/{agent}"
        if tag == "cmd" and not admits(key, inner, mark):
            continue
        out.append((tag, key, inner, deleted))
    return out


def _admitted(base: str, deleted: bool, admits: Callable[[str, bytes, bytes | None], bool],
              mark: bytes, answers: Out) -> list[Sample]:
    """An ``out``'s messages as samples; a command only when signed by its
    agent over the body's digest ``mark``, each agent's signature checked once."""
    out: list[Sample] = []
    seen: dict[tuple[int, bytes | None], bool] = {}
    for kind, msg, sign in answers:
        key = f"{base}/{kind}/{msg.agent}"
        if kind == "cmd":
            ok = seen.get((msg.agent, sign))
            if ok is None:
                ok = seen[(msg.agent, sign)] = admits(key, mark, sign)
            if not ok:
                continue
        out.append((kind, key, msg, deleted))
    return out
