"""The fates of one tick's packets, stored so that they grow with what was in reach.

Each packet has a fate at every AUV that was live when it was handed in. Most
of those, in a large fleet, are ``lost_range``: the receiver was beyond any
reach. ``Fates`` keeps every other fate as a ``Fate`` row and each run of
``lost_range`` fates of one packet at consecutive receiver ids (its sender
skipped) as one ``RangeLoss`` row, in the order the channel settled them.
Iterating a ``Fates`` gives every ``Fate``, runs expanded in place: the very
list a channel that made one object per (packet, receiver) pair would give.

The form is canonical: appending the same fates one by one, or a run at once,
gives equal rows, so two runtimes (or two paths of one channel) that settle
the same fates in the same order have equal ``Fates`` and equal bytes.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Iterator
from typing import NamedTuple, TypedDict

import numpy as np

# Outcome codes of a packet at a receiver, as recorded; OUTCOMES[code] is the
# name used in metrics.
DELIVERED, LOST_RANGE, LOST_SNR, LOST_COLLISION, LOST_HALF_DUPLEX, LOST_IMPAIRMENT = range(6)


class Fate(NamedTuple):
    """What became of one packet at one receiver."""

    sender: int
    seq: int
    receiver: int
    outcome: int             # DELIVERED, LOST_RANGE, ... (OUTCOMES gives the name)
    created_s: float         # when the sender made the packet (its state time)
    arrival_s: float | None  # when it reached the inbox, None if lost


class RangeLoss(NamedTuple):
    """``lost_range`` at every receiver ``first``..``last`` but the sender."""

    sender: int
    seq: int
    first: int
    last: int
    created_s: float

    @property
    def size(self) -> int:
        """How many (packet, receiver) pairs the run stands for."""
        return self.last - self.first + 1 - (self.first < self.sender < self.last)

    def fates(self) -> Iterator[Fate]:
        for r in range(self.first, self.last + 1):
            if r != self.sender:
                yield Fate(self.sender, self.seq, r, LOST_RANGE, self.created_s, None)


def next_in_run(last: int, sender: int, receiver: int) -> bool:
    """Whether ``receiver`` is the id after ``last`` in a run of ``sender``'s
    packet (the sender skipped)."""
    return receiver == last + 1 or (last + 1 == sender and receiver == sender + 1)


def _follows(run: RangeLoss, sender: int, seq: int, receiver: int, created_s: float) -> bool:
    """Whether ``receiver`` extends ``run`` (the same packet, the next id)."""
    return (run.sender == sender and run.seq == seq and run.created_s == created_s
            and next_in_run(run.last, sender, receiver))


class Fates:
    """One tick's fates (see the module's docstring); a sequence of ``Fate``
    to read, ``rows`` or ``to_wire()`` to store.

    Two forms of the same rows: a list of ``Fate`` and ``RangeLoss`` (built
    fate by fate, as the general channel settles them) or two arrays (built at
    once by a channel that finds every fate with numpy, ``from_arrays``); each
    is made from the other when first asked for.
    """

    __slots__ = ("_ids", "_len", "_rows", "_times")

    def __init__(self, rows: Iterable[Fate | RangeLoss] = ()) -> None:
        self._rows: list[Fate | RangeLoss] | None = []
        self._ids: np.ndarray | None = None
        self._times: np.ndarray | None = None
        self._len = 0
        for row in rows:
            if isinstance(row, RangeLoss):
                self.add_run(row.sender, row.seq, row.first, row.last, row.created_s)
            else:
                self.append(row)

    @classmethod
    def canonical(cls, rows: list[Fate | RangeLoss]) -> Fates:
        """Rows already in canonical form (every run maximal), taken as
        they are: for a channel that finds the runs itself."""
        out = cls()
        out._rows = rows
        out._len = sum(r.size if isinstance(r, RangeLoss) else 1 for r in rows)
        return out

    @classmethod
    def from_arrays(cls, ids: np.ndarray, times: np.ndarray) -> Fates:
        """Rows in canonical form (every run maximal) as arrays: ``ids``
        (m, 5) int64 of [sender, seq, receiver, outcome, 0] per fate and
        [sender, seq, first, last, 1] per run; ``times`` (m, 2) float64 of
        [made, arrived] (s; NaN: not arrived)."""
        out = cls()
        out._rows, out._ids, out._times = None, ids, times
        run = ids[:, 4] == 1
        sizes = ids[run, 3] - ids[run, 2] + 1
        inside = (ids[run, 2] < ids[run, 0]) & (ids[run, 0] < ids[run, 3])
        out._len = int(np.count_nonzero(~run) + sizes.sum() - np.count_nonzero(inside))
        return out

    @classmethod
    def of(cls, fates: Iterable[Fate] | Fates) -> Fates:
        """``fates`` as a ``Fates`` (itself if it is one; a plugin channel
        may give a plain list)."""
        return fates if isinstance(fates, Fates) else cls(fates)

    @property
    def rows(self) -> list[Fate | RangeLoss]:
        """The rows in order: a ``Fate`` each, a ``RangeLoss`` per run."""
        if self._rows is None:
            assert self._ids is not None and self._times is not None
            rows: list[Fate | RangeLoss] = []
            for (s, q, a, b, run), (made, got) in zip(self._ids.tolist(), self._times.tolist(),
                                                      strict=True):
                rows.append(RangeLoss(s, q, a, b, made) if run else
                            Fate(s, q, a, b, made, None if got != got else got))
            self._rows = rows
        return self._rows

    def arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """The rows as ``from_arrays`` takes them."""
        if self._ids is None or self._times is None:
            rows = self.rows
            self._ids = np.array([[r[0], r[1], r[2], r[3], isinstance(r, RangeLoss)]
                                  for r in rows], dtype=np.int64).reshape(-1, 5)
            self._times = np.array(
                [[r.created_s, math.nan] if isinstance(r, RangeLoss) else
                 [r.created_s, math.nan if r.arrival_s is None else r.arrival_s]
                 for r in rows], dtype=float).reshape(-1, 2)
        return self._ids, self._times

    def _editable(self) -> list[Fate | RangeLoss]:
        rows = self.rows
        self._ids = self._times = None
        return rows

    def append(self, f: Fate) -> None:
        if f.outcome == LOST_RANGE:
            self.add_run(f.sender, f.seq, f.receiver, f.receiver, f.created_s)
            return
        self._editable().append(f)
        self._len += 1

    def add_run(self, sender: int, seq: int, first: int, last: int, created_s: float) -> None:
        """``lost_range`` at receivers ``first``..``last`` (``sender`` skipped;
        neither end is the sender)."""
        rows = self._editable()
        run = rows[-1] if rows else None
        if isinstance(run, RangeLoss) and _follows(run, sender, seq, first, created_s):
            longer = run._replace(last=last)
            rows[-1] = longer
            self._len += longer.size - run.size
        else:
            new = RangeLoss(sender, seq, first, last, created_s)
            rows.append(new)
            self._len += new.size

    def __iter__(self) -> Iterator[Fate]:
        for row in self.rows:
            if isinstance(row, RangeLoss):
                yield from row.fates()
            else:
                yield row

    def __len__(self) -> int:
        return self._len

    def __bool__(self) -> bool:
        return self._len > 0

    def __eq__(self, other: object) -> bool:
        if isinstance(other, Fates):
            if self._rows is None and other._rows is None:
                a, b = self.arrays(), other.arrays()
                return bool(np.array_equal(a[0], b[0])
                            and np.array_equal(a[1], b[1], equal_nan=True))
            return self.rows == other.rows
        if isinstance(other, list):
            return list(self) == other
        return NotImplemented

    __hash__ = None  # type: ignore[assignment]  # mutable

    def __repr__(self) -> str:
        return f"Fates({len(self)} fates in {len(self.rows)} rows)"

    def in_reach(self) -> Iterator[Fate]:
        """Every fate but those lost by range (delivered ones among them),
        without expanding the runs."""
        for row in self.rows:
            if not isinstance(row, RangeLoss):
                yield row

    def lost_range(self) -> int:
        """How many fates are ``lost_range``."""
        if self._rows is None:
            return self._len - int(np.count_nonzero(self.arrays()[0][:, 4] == 0))
        return sum(row.size for row in self._rows if isinstance(row, RangeLoss))

    def to_wire(self) -> FatesMap:
        """The record's and the wire's form: ``times``, every time (s) the
        rows hold, in order of first use, and ``rows``: [sender, seq,
        receiver, outcome, made, arrived] per fate, [sender, seq, first, last,
        made] per run, each time given by its index in ``times`` (a tick's packets share a
        few times, and a fleet of hundreds has thousands of rows)."""
        if self._ids is not None and self._times is not None:
            return _wire_of_arrays(self._ids, self._times)
        index: dict[float, int] = {}
        rows: list[list[int | None]] = []
        for r in self.rows:
            made = index.setdefault(r.created_s, len(index))
            if isinstance(r, RangeLoss):
                rows.append([r.sender, r.seq, r.first, r.last, made])
            else:
                rows.append([r.sender, r.seq, r.receiver, r.outcome, made,
                             None if r.arrival_s is None else
                             index.setdefault(r.arrival_s, len(index))])
        return {"times": list(index), "rows": rows}

    @classmethod
    def from_wire(cls, obj: object) -> Fates:
        """``to_wire``'s form back (unchecked values; ``messages.reports``
        checks them on the wire), or a list of 6-value rows (record format 1)."""
        if isinstance(obj, list):
            return cls(Fate(*r) for r in obj)
        if not (isinstance(obj, dict) and set(obj) == {"times", "rows"}):
            raise ValueError("expected a map of times and rows")
        times = obj["times"]
        out = cls()
        for r in obj["rows"]:
            if len(r) == 5:
                out.add_run(r[0], r[1], r[2], r[3], times[r[4]])
            else:
                out.append(Fate(r[0], r[1], r[2], r[3], times[r[4]],
                                None if r[5] is None else times[r[5]]))
        return out


class FatesMap(TypedDict):
    """``Fates.to_wire()``: the times, and rows that index them."""

    times: list[float]
    rows: list[list[int | None]]


def _wire_of_arrays(ids: np.ndarray, times: np.ndarray) -> FatesMap:
    """``Fates.to_wire`` of the arrays of ``from_arrays``, with numpy: the
    same ``times`` (each time once, in order of first use, row by row: made,
    then arrived) and the same ``rows``."""
    if len(ids) == 0:
        return {"times": [], "rows": []}
    run = ids[:, 4] == 1
    flat = times.ravel()  # made0, arrived0, made1, ...
    used = ~np.isnan(flat)
    used[1::2] &= ~run  # a run has no arrival
    vals = flat[used]
    _, first, inverse = np.unique(vals, return_index=True, return_inverse=True)
    order = np.argsort(first, kind="stable")  # the distinct times by first use
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    index = np.full(flat.shape, -1, dtype=np.int64)
    index[used] = rank[inverse.ravel()]
    table = np.column_stack([ids[:, :4], index.reshape(-1, 2)]).tolist()
    for r, is_run in zip(table, run.tolist(), strict=True):
        if is_run:
            del r[5]
        elif r[5] < 0:
            r[5] = None
    return {"times": vals[first[order]].tolist(), "rows": table}
