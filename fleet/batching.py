"""The bus's batches (messages/batch.py): the per-agent messages of one tick
for the agents of one process gathered into one sample as they leave, and
a batch split back into the samples of the agents' own keys as it comes in,
so that a node's code sees one sample per agent either way.

Outgoing, ``gathered`` folds every ``obs``, ``inbox``, ``cmd`` and ``tx`` put
of an agent in one of ``groups`` into that group's batch of the kind, at the
place of its first part; a ``cmd`` part carries the signature its sample
would have carried alone. Incoming, ``split`` checks each part (an agent of
the batch key's range; for ``cmd`` signed by that agent, ``CommandAuth``)
and gives the samples in order; what it refuses is counted as dropped.
With ``mixed`` (``in`` or ``out``, messages/batch.py) a group's batches of
every kind go as one message, and ``split`` takes such a message apart the
same way.
"""

from __future__ import annotations

from collections.abc import Callable

from auvhunt.fleet.counters import Counters
from auvhunt.fleet.names import key_range
from auvhunt.fleet.watch import Sample
from auvhunt.messages import MessageError
from auvhunt.messages.batch import (
    KINDS,
    MIXED,
    Part,
    batch_parts,
    batch_wire,
    mixed_parts,
    mixed_wire,
)

Group = tuple[int, int]


def gathered(puts: list[tuple[str, bytes]], groups: list[Group],
             sign: Callable[[str, bytes], bytes | None],
             mixed: str | None = None) -> list[tuple[str, bytes]]:
    """``puts`` (keys under the run's base) with the per-agent messages of
    the agents of ``groups`` as one batch per kind and group (with ``mixed``,
    one ``mixed`` message per group, holding a batch per kind); ``sign(key,
    payload)`` is the signature a part of ``key`` carries (None: none)."""
    if not groups:
        return puts
    group_of = {i: g for g in groups for i in range(g[0], g[1] + 1)}
    out: list[tuple[str, bytes | None]] = []  # None: the batch of that key, made below
    batches: dict[str, dict[str, list[Part]]] = {}  # its key -> kind -> parts
    for key, payload in puts:
        kind, _, rest = key.partition("/")
        group = group_of.get(int(rest)) if kind in KINDS and rest.isdigit() else None
        if group is None:
            out.append((key, payload))
            continue
        at = f"{mixed or kind}/{group[0]}-{group[1]}"  # a key per group (and kind)
        kinds = batches.get(at)
        if kinds is None:
            kinds = batches[at] = {}
            out.append((at, None))
        kinds.setdefault(kind, []).append((int(rest), payload, sign(key, payload)))
    return [(key, _wire(batches[key], mixed) if x is None else x) for key, x in out]


def _wire(kinds: dict[str, list[Part]], mixed: str | None) -> bytes:
    if mixed:
        return mixed_wire(list(kinds.items()))
    (parts,) = kinds.values()
    return batch_wire(parts)


def split(item: Sample, counts: Counters,
          admits: Callable[[str, bytes, bytes | None], bool]) -> list[Sample]:
    """A batch sample (or an ``in`` or ``out`` message: each part tagged by
    its kind) as the samples of its agents' own keys, in order (none if it
    is malformed: counted); a ``cmd`` part not signed by its agent is left
    out (``admits`` counts it)."""
    tag, where, payload, deleted = item
    first, last = key_range(where) or (0, -1)
    base = where.rsplit("/", 2)[0]
    try:
        parts = (mixed_parts(payload, tag, first, last) if tag in MIXED
                 else [(tag, p) for p in batch_parts(payload, first, last)])
    except MessageError:
        counts.drop()
        return []
    out: list[Sample] = []
    for kind, (agent, inner, mark) in parts:
        key = f"{base}/{kind}/{agent}"
        if kind == "cmd" and not admits(key, inner, mark):
            continue
        out.append((kind, key, inner, deleted))
    return out
