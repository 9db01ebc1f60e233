"""A study's table, ``runs.csv``: one row per finished run, appended and
flushed at once, and read back typed."""

from __future__ import annotations

import csv
import io
import json
import tomllib
from collections.abc import Mapping, Sequence
from pathlib import Path

from auvhunt.messages import Row, Value

TABLE = "runs.csv"
SEED = "seed"


class StudyError(ValueError):
    """A study that cannot be run as asked (an ignored key, a duplicate value,
    a folder that holds another study); the message names what and where."""


def _cell(v: Value) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (list, dict)):
        return json.dumps(v)
    if isinstance(v, float):
        return repr(v)
    return str(v)


def _typed(text: str) -> Value:
    """A metric cell back to its value (the inverse of ``_cell``)."""
    if text == "":
        return None
    if text in ("true", "false"):
        return text == "true"
    if text[0] in "[{":
        return json.loads(text)
    for conv in (int, float):
        try:
            return conv(text)
        except ValueError:
            pass
    return text


def _axis_value(text: str) -> Value:
    """An axis cell back to its value, read as TOML (bare words are strings)."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def seed_of(row: Row) -> int:
    """A row's seed (its ``seed`` column), StudyError if it holds none."""
    seed = row[SEED]
    if isinstance(seed, bool) or not isinstance(seed, int):
        raise StudyError(f"a row of {TABLE} whose seed is not an integer: {seed!r}")
    return seed


def read_table(path: Path, keys: Sequence[str]) -> list[Row]:
    """The rows of a runs.csv; axis columns ``keys`` typed as TOML values, the
    rest as the metrics were. A last line cut mid-write (no newline at its
    end, wherever the cut fell: inside a quoted cell too) is left out; a
    cell this table cannot have written is a StudyError naming it."""
    with open(path, newline="", encoding="utf-8") as fh:  # '\r' kept as written
        text = fh.read()
    if not text.endswith("\n"):
        text = text[:text.rfind("\n") + 1]
    rows = []
    reader = csv.DictReader(io.StringIO(text, newline=""))
    for raw in reader:
        if None in raw.values() or None in raw:  # a line of too few or many cells
            continue
        try:
            rows.append({k: _axis_value(v) if k in keys else _typed(v) for k, v in raw.items()})
        except ValueError as exc:  # a JSON cell, mangled
            raise StudyError(f"{path}: line {reader.line_num}: a cell this table cannot "
                             f"have written ({exc})") from None
    return rows


class Table:
    """runs.csv: one row per finished run, appended and flushed at once."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.columns: list[str] | None = None
        if path.exists() and path.stat().st_size:
            with open(path, newline="", encoding="utf-8") as fh:
                self.columns = next(csv.reader(fh), None)
            self._drop_cut_line()
        self._fh = open(path, "a", newline="", encoding="utf-8")
        self._writer = csv.writer(self._fh)

    def _drop_cut_line(self) -> None:
        """A run cut while writing its row leaves a line without its newline."""
        data = self.path.read_bytes()
        if data and not data.endswith(b"\n"):
            self.path.write_bytes(data[:data.rfind(b"\n") + 1])

    def append(self, row: Mapping[str, Value]) -> None:
        if self.columns is None:
            self.columns = list(row)
            self._writer.writerow(self.columns)
        if list(row) != self.columns:
            raise StudyError(f"{self.path}: a row with other columns than the table's")
        self._writer.writerow([_cell(row[c]) for c in self.columns])
        self._fh.flush()

    def close(self) -> None:
        self._fh.close()
