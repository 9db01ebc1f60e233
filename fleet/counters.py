"""A node's counts of what it refused, reported on ``stats/<role>/<i>`` at
the end and kept in the record's footer."""

from __future__ import annotations

# warn on these counts of foreign 'ctl', not on every one
FOREIGN_WARNINGS = (1, 10, 100, 1000)


class Counters:
    """Payloads a node dropped (malformed, or too far ahead), duplicates it
    ignored (a valid payload for a key and tick already served) and 'end' or
    'abort' messages the world did not send."""

    def __init__(self) -> None:
        self._dropped = 0
        self._duplicates = 0
        self._foreign_ctl = 0

    @property
    def dropped(self) -> int:
        return self._dropped

    @property
    def duplicates(self) -> int:
        return self._duplicates

    @property
    def foreign_ctl(self) -> int:
        return self._foreign_ctl

    def drop(self) -> None:
        """One malformed payload, or one too far ahead."""
        self._dropped += 1

    def duplicate(self) -> None:
        """One more payload for a tick already served: the first counts."""
        self._duplicates += 1

    def foreign(self) -> bool:
        """One 'ctl' the world did not send; whether this count is worth a
        warning (the 1st, 10th, 100th, 1000th)."""
        self._foreign_ctl += 1
        return self._foreign_ctl in FOREIGN_WARNINGS

    def as_dict(self) -> dict[str, int]:
        return {"dropped": self._dropped, "duplicates": self._duplicates,
                "foreign_ctl": self._foreign_ctl}
