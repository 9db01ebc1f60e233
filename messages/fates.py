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

from collections.abc import Iterable, Iterator
from typing import NamedTuple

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


def _follows(run: RangeLoss, sender: int, seq: int, receiver: int, created_s: float) -> bool:
    """Whether ``receiver`` is the next id after ``run`` (the sender skipped)."""
    return (run.sender == sender and run.seq == seq and run.created_s == created_s
            and (receiver == run.last + 1 or (run.last + 1 == sender and receiver == sender + 1)))


class Fates:
    """One tick's fates (see the module's docstring); a sequence of ``Fate``
    to read, ``rows`` to store."""

    __slots__ = ("_len", "rows")

    def __init__(self, rows: Iterable[Fate | RangeLoss] = ()) -> None:
        self.rows: list[Fate | RangeLoss] = []
        self._len = 0
        for row in rows:
            if isinstance(row, RangeLoss):
                self.add_run(row.sender, row.seq, row.first, row.last, row.created_s)
            else:
                self.append(row)

    @classmethod
    def built(cls, rows: list[Fate | RangeLoss]) -> Fates:
        """Rows already in the canonical form (every run maximal), taken as
        they are: for a channel that finds the runs itself."""
        out = cls()
        out.rows = rows
        out._len = sum(r.size if isinstance(r, RangeLoss) else 1 for r in rows)
        return out

    @classmethod
    def of(cls, fates: Iterable[Fate] | Fates) -> Fates:
        """``fates`` as a ``Fates`` (itself if it is one; a plugin channel
        may give a plain list)."""
        return fates if isinstance(fates, Fates) else cls(fates)

    def append(self, f: Fate) -> None:
        if f.outcome == LOST_RANGE:
            self.add_run(f.sender, f.seq, f.receiver, f.receiver, f.created_s)
            return
        self.rows.append(f)
        self._len += 1

    def add_run(self, sender: int, seq: int, first: int, last: int, created_s: float) -> None:
        """``lost_range`` at receivers ``first``..``last`` (``sender`` skipped;
        neither end is the sender)."""
        rows = self.rows
        run = rows[-1] if rows else None
        if isinstance(run, RangeLoss) and _follows(run, sender, seq, first, created_s):
            longer = run._replace(last=last)
            rows[-1] = longer
            self._len += longer.size - run.size
        else:
            new = RangeLoss(sender, seq, first, last, created_s)
            rows.append(new)
            self._len += new.size

    def extend(self, fates: Iterable[Fate]) -> None:
        for f in fates:
            self.append(f)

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
        return sum(row.size for row in self.rows if isinstance(row, RangeLoss))

    def to_rows(self) -> list[list[int | float | None]]:
        """The record's and the wire's form: [sender, seq, receiver, outcome,
        made, arrived] per fate, [sender, seq, first, last, made] per run."""
        return [list(row) for row in self.rows]
