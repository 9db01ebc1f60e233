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
"""

from __future__ import annotations

from collections.abc import Callable

from auvhunt.fleet.counters import Counters
from auvhunt.fleet.names import key_range
from auvhunt.fleet.watch import Sample
from auvhunt.messages import MessageError
from auvhunt.messages.batch import KINDS, Part, batch_parts, batch_wire

Group = tuple[int, int]


def gathered(puts: list[tuple[str, bytes]], groups: list[Group],
             sign: Callable[[str, bytes], bytes | None]) -> list[tuple[str, bytes]]:
    """``puts`` (keys under the run's base) with the per-agent messages of
    the agents of ``groups`` as one batch per kind and group; ``sign(key,
    payload)`` is the signature a part of ``key`` carries (None: none)."""
    if not groups:
        return puts
    group_of = {i: g for g in groups for i in range(g[0], g[1] + 1)}
    out: list[tuple[str, bytes | list[Part]]] = []
    batches: dict[tuple[str, Group], list[Part]] = {}
    for key, payload in puts:
        kind, _, rest = key.partition("/")
        group = group_of.get(int(rest)) if kind in KINDS and rest.isdigit() else None
        if group is None:
            out.append((key, payload))
            continue
        parts = batches.get((kind, group))
        if parts is None:
            parts = batches[(kind, group)] = []
            out.append((f"{kind}/{group[0]}-{group[1]}", parts))
        parts.append((int(rest), payload, sign(key, payload)))
    return [(key, x if isinstance(x, bytes) else batch_wire(x)) for key, x in out]


def split(item: Sample, counts: Counters,
          admits: Callable[[str, bytes, bytes | None], bool]) -> list[Sample]:
    """A batch sample as the samples of its agents' own keys, in order (none
    if it is malformed: counted); a ``cmd`` part not signed by its agent is
    left out (``admits`` counts it)."""
    tag, where, payload, deleted = item
    first, last = key_range(where) or (0, -1)
    prefix = where.rsplit("/", 1)[0]
    try:
        parts = batch_parts(payload, first, last)
    except MessageError:
        counts.drop()
        return []
    out: list[Sample] = []
    for agent, inner, mark in parts:
        key = f"{prefix}/{agent}"
        if tag == "cmd" and not admits(key, inner, mark):
            continue
        out.append((tag, key, inner, deleted))
    return out
