"""Studies: a grid of scenario values times a list of seeds, one row per run.

A study is a base scenario, its axes (dotted keys and their values; the
controller, ``fleet.controller``, is always one of them) and its seeds. Every
(point, seed) is one in-process episode, and every finished episode becomes
one row of ``runs.csv``, appended and flushed at once: an interrupted study
loses no finished run, and ``resume`` completes it, running only what is
missing. ``study.json`` says how the study was made (command, scenario and
its digest, fixed overrides, axes, seeds, version, git commit, times).
"""

from __future__ import annotations

import csv
import datetime
import itertools
import json
import os
import subprocess
import sys
import tomllib
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from tqdm import tqdm

from auvhunt.scenarios.schema import Scenario, digest
from auvhunt.studies.metrics import flat_metrics, nested_metrics
from auvhunt.studies.montecarlo import episodes, value_text

CONTROLLER = "fleet.controller"
# Keys an in-process study run would ignore: an axis or an override on them
# would change nothing, silently.
IGNORED = {
    "run.seed": "the seeds of a study are its --seeds (or --runs from the file's run.seed)",
    "run.clock": "in-process runs are lockstep; the clock applies to `auvhunt launch`",
    "run.realtime_factor": "in-process runs are lockstep; the clock applies to `auvhunt launch`",
}
TABLE, PROVENANCE = "runs.csv", "study.json"
SEED = "seed"


class StudyNote(UserWarning):
    """Something about a study worth saying that is not an error (a one-value
    axis); the command line prints it as a note."""


class StudyError(ValueError):
    """A study that cannot be run as asked (an ignored key, a duplicate value,
    a folder that holds another study); the message names what and where."""


def parse_seeds(text: str) -> list[int]:
    """``100-199``, ``1,5,9`` or both (``0-9,20``) -> the seeds, in order."""
    seeds: list[int] = []
    for part in (p.strip() for p in text.split(",")):
        lo, sep, hi = part.partition("-")
        try:
            first, last = (int(lo), int(hi)) if sep else (int(part), int(part))
        except ValueError:
            raise StudyError(f"--seeds {text!r}: {part!r} is not a seed or a range "
                             "A-B of seeds") from None
        if first < 0 or last < first:
            raise StudyError(f"--seeds {text!r}: {part!r} is not a range A-B with "
                             "0 <= A <= B")
        seeds.extend(range(first, last + 1))
    if len(set(seeds)) < len(seeds):
        raise StudyError(f"--seeds {text!r}: a seed is given twice")
    return seeds


@dataclass
class Study:
    """The grid and the seeds of one study, all points validated."""

    base: Scenario
    axes: list[tuple[str, list[Any]]]  # first slowest; fleet.controller among them
    seeds: list[int]
    fixed: dict[str, Any] = field(default_factory=dict)  # overrides behind ``base``
    points: list[tuple[dict[str, Any], Scenario]] = field(default_factory=list)

    @property
    def keys(self) -> list[str]:
        return [k for k, _ in self.axes]

    def tasks(self) -> list[tuple[dict[str, Any], Scenario, int]]:
        """Every (point values, point scenario, seed), point by point, seeds in order."""
        return [(cell, sc, seed) for cell, sc in self.points for seed in self.seeds]

    def row_key(self, cell: Mapping[str, Any], seed: Any) -> tuple[str, ...]:
        return (*(value_text(cell[k]) for k in self.keys), str(seed))

    def spec(self) -> dict[str, Any]:
        """What makes two studies the same study (checked on resume)."""
        return {"scenario_digest": digest(self.base),
                "axes": {k: [value_text(v) for v in vs] for k, vs in self.axes},
                "seeds": self.seeds}


def grid(axes: Sequence[tuple[str, Sequence[Any]]]) -> list[dict[str, Any]]:
    """Every combination of the axes' values, as override dicts, first axis slowest."""
    return [dict(zip((key for key, _ in axes), combo, strict=True))
            for combo in itertools.product(*(values for _, values in axes))]


def make_study(base: Scenario, vary: Mapping[str, Sequence[Any]],
               controllers: Sequence[str] | None, seeds: Sequence[int],
               fixed: Mapping[str, Any] | None = None) -> Study:
    """A study of ``base`` over ``vary`` (dotted key -> values) and
    ``controllers`` (sugar for the ``fleet.controller`` axis), checked whole
    before anything runs: an ignored key, a repeated value, a bad value at any
    point is a StudyError or ScenarioError that names it."""
    fixed = dict(fixed or {})
    axes: list[tuple[str, list[Any]]] = []
    for key, values in vary.items():
        if key in IGNORED:
            raise StudyError(f"--vary {key}: a study run ignores it ({IGNORED[key]})")
        values = list(values)
        texts = [value_text(v) for v in values]
        if not values:
            raise StudyError(f"--vary {key}: no value")
        dup = next((t for i, t in enumerate(texts) if t in texts[:i]), None)
        if dup is not None:
            raise StudyError(f"--vary {key}: the value {dup} is given twice")
        axes.append((key, values))
    if controllers is not None:
        if CONTROLLER in vary:
            raise StudyError("--controllers and --vary fleet.controller: give the "
                             "controllers once")
        axes.append((CONTROLLER, list(controllers)))
    elif CONTROLLER not in vary:
        axes.append((CONTROLLER, [base.fleet.controller]))
    for key in fixed:
        if key in IGNORED and key != "run.seed":
            raise StudyError(f"--set {key}: a study run ignores it ({IGNORED[key]})")
        if key in (k for k, _ in axes) and not (key == CONTROLLER and controllers is None
                                                 and CONTROLLER not in vary):
            raise StudyError(f"--set {key}: the study varies it (an axis), so this "
                             "value would be ignored")
    if not seeds:
        raise StudyError("--seeds: no seed")
    study = Study(base, axes, list(seeds), fixed)
    study.points = [(cell, base.replace(cell)) for cell in grid(axes)]
    for key, values in axes:
        if len(values) == 1 and key in vary:
            warnings.warn(StudyNote(f"--vary {key} has one value "
                                    f"({value_text(values[0])}): every run uses it"),
                          stacklevel=2)
    return study


# -- the table -------------------------------------------------------------------
def _cell(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (list, dict)):
        return json.dumps(v)
    if isinstance(v, float):
        return repr(v)
    return str(v)


def _typed(text: str) -> Any:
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


def _axis_value(text: str) -> Any:
    """An axis cell back to its value, read as TOML (bare words are strings)."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def read_table(path: Path, keys: Sequence[str]) -> list[dict[str, Any]]:
    """The rows of a runs.csv; axis columns ``keys`` typed as TOML values, the
    rest as the metrics were. A last line cut mid-write is left out."""
    rows = []
    with open(path, newline="", encoding="utf-8") as fh:
        reader = csv.DictReader(fh)
        for raw in reader:
            if None in raw.values() or None in raw:  # a truncated last line
                continue
            rows.append({k: _axis_value(v) if k in keys else _typed(v) for k, v in raw.items()})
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

    def append(self, row: Mapping[str, Any]) -> None:
        if self.columns is None:
            self.columns = list(row)
            self._writer.writerow(self.columns)
        if list(row) != self.columns:
            raise StudyError(f"{self.path}: a row with other columns than the table's")
        self._writer.writerow([_cell(row[c]) for c in self.columns])
        self._fh.flush()

    def close(self) -> None:
        self._fh.close()


# -- running -------------------------------------------------------------------------
def _git_commit() -> str | None:
    """The commit of the source tree this package runs from, with '+changes'
    when the tree differs from it; None outside a git tree."""
    here = str(Path(__file__).resolve().parent)
    try:
        head = subprocess.run(["git", "-C", here, "rev-parse", "HEAD"], capture_output=True,
                              text=True, timeout=10)
        dirty = subprocess.run(["git", "-C", here, "status", "--porcelain",
                                "--untracked-files=no"], capture_output=True, text=True,
                               timeout=10)
    except (OSError, subprocess.SubprocessError):
        return None
    if head.returncode != 0 or not head.stdout.strip():
        return None
    return head.stdout.strip() + ("+changes" if dirty.stdout.strip() else "")


def _now() -> str:
    return datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds")


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("auvhunt")
    except PackageNotFoundError:
        return "unknown"


def provenance(study: Study, command: str | None) -> dict[str, Any]:
    return {"command": command if command is not None else " ".join(sys.argv),
            "scenario": {"source": study.base.source, "name": study.base.run.name},
            **study.spec(), "fixed_overrides": {k: value_text(v) for k, v in
                                                study.fixed.items()},
            "runs_total": len(study.points) * len(study.seeds),
            "run_steps": study.base.run.steps,
            "version": _version(), "git_commit": _git_commit(),
            "started": _now(), "finished": None, "runs_done": None}


def check_folder(study: Study, out: Path, resume: bool, force: bool) -> None:
    """Whether ``study`` may run into ``out``, reading only: a folder that
    holds a study is refused unless ``force``, or ``resume`` of the same study."""
    table, prov = out / TABLE, out / PROVENANCE
    if force or not (table.exists() or prov.exists()):
        return
    if not resume:
        n = len(read_table(table, study.keys)) if table.exists() else 0
        raise StudyError(f"{out}: already holds a study ({n} runs in {TABLE}); give "
                         "--resume to complete it or --force to start it again")
    old = json.loads(prov.read_text(encoding="utf-8")) if prov.exists() else {}
    for key, value in study.spec().items():
        if old.get(key) != value:
            raise StudyError(f"--resume: {out} holds another study ({key}: "
                             f"{old.get(key)!r} there, {value!r} here)")


def _prepare(study: Study, out: Path, resume: bool, force: bool) -> set[tuple[str, ...]]:
    """Check the folder (and empty it under ``force``); the keys of the runs
    already done."""
    check_folder(study, out, resume, force)
    table, prov = out / TABLE, out / PROVENANCE
    if force:
        for p in (table, prov):
            p.unlink(missing_ok=True)
    if not table.exists():
        return set()
    return {study.row_key(r, r[SEED]) for r in read_table(table, study.keys)}


def run_study(study: Study, jobs: int = 0, progress: bool = True, out: Path | None = None,
              resume: bool = False, force: bool = False, command: str | None = None,
              on_row: Callable[[dict[str, Any]], None] | None = None,
              cluster: str | None = None, chunk: int = 1) -> list[dict[str, Any]]:
    """Run every (point, seed) of ``study`` not yet in ``out/runs.csv`` and
    return all its rows (point by point, seeds in order). Without ``out``
    nothing is written. With it, a folder that holds a study is refused
    unless ``resume`` (which must be the same study) or ``force``. The runs
    go to ``jobs`` local processes, or to the Dask scheduler at ``cluster``
    (``chunk`` runs per work unit); rows stream into the table either way."""
    done: set[tuple[str, ...]] = set()
    table = None
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        done = _prepare(study, out, resume, force)
        prov = provenance(study, command)
        if resume and (out / PROVENANCE).exists():
            prov["started"] = json.loads((out / PROVENANCE).read_text())["started"]
        (out / PROVENANCE).write_text(json.dumps(prov, indent=2) + "\n", encoding="utf-8")
        table = Table(out / TABLE)
    tasks = study.tasks()
    todo = [i for i, (cell, _, seed) in enumerate(tasks)
            if study.row_key(cell, seed) not in done]
    fresh: dict[int, dict[str, Any]] = {}
    try:
        with tqdm(total=len(tasks), initial=len(tasks) - len(todo), disable=not progress,
                  unit="run", desc="study", smoothing=0.1) as bar:
            work = [(tasks[i][1], tasks[i][2]) for i in todo]
            for j, metrics in episodes(work, jobs, cluster, chunk):
                cell, _, seed = tasks[todo[j]]
                row = {**cell, SEED: seed, **flat_metrics(metrics)}
                if table is not None:
                    table.append(row)
                if on_row is not None:
                    on_row(row)
                fresh[todo[j]] = row
                bar.update()
    finally:
        if table is not None:
            table.close()
    rows = [fresh[i] for i in sorted(fresh)]
    if out is not None:
        rows = _in_task_order(study, read_table(out / TABLE, study.keys))
        if len(rows) == len(tasks):  # complete: the table in grid order, replaced whole
            _rewrite(out / TABLE, rows)
        write_parquet(rows, out / "runs.parquet")
        prov = json.loads((out / PROVENANCE).read_text(encoding="utf-8"))
        prov.update(finished=_now(), runs_done=len(rows))
        (out / PROVENANCE).write_text(json.dumps(prov, indent=2) + "\n", encoding="utf-8")
    return rows


def write_parquet(rows: list[dict[str, Any]], path: Path) -> bool:
    """runs.parquet beside runs.csv, the same rows with typed columns, when
    pyarrow is installed (``pip install 'auvhunt[parquet]'``); lists (the
    events) as JSON text. Whether it was written."""
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        return False
    cols = list(rows[0]) if rows else []
    data = {c: [json.dumps(r[c]) if isinstance(r[c], (list, dict)) else r[c] for r in rows]
            for c in cols}
    pq.write_table(pa.table(data), path)
    return True


def _rewrite(path: Path, rows: list[dict[str, Any]]) -> None:
    tmp = path.with_suffix(".csv.part")
    tmp.unlink(missing_ok=True)
    table = Table(tmp)
    try:
        for row in rows:
            table.append(row)
    finally:
        table.close()
    os.replace(tmp, path)


def _in_task_order(study: Study, rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    order = {study.row_key(c, s): i for i, (c, _, s) in enumerate(study.tasks())}
    return sorted((r for r in rows if study.row_key(r, r[SEED]) in order),
                  key=lambda r: order[study.row_key(r, r[SEED])])


def point_keys(study: Study) -> list[str]:
    """The axes a study's points are told apart by in tables and figures: every
    axis but the controller (each point compares its controllers), or the
    controller alone when it is the only axis."""
    return [k for k in study.keys if k != CONTROLLER] or [CONTROLLER]


def group_rows(rows: Sequence[Mapping[str, Any]], axis_keys: Sequence[str],
               by: Sequence[str]) -> dict[tuple[str, ...], tuple[dict[str, Any], dict]]:
    """Table rows per value of the axes ``by``: key -> (those values,
    controller -> the nested metrics of each run, in row order); the metric
    columns are those that are neither an axis of ``axis_keys`` nor the seed."""
    metric_cols = [c for c in (rows[0] if rows else {}) if c not in axis_keys and c != SEED]
    groups: dict[tuple[str, ...], tuple[dict[str, Any], dict]] = {}
    for row in rows:
        values = {k: row[k] for k in by}
        entry = groups.setdefault(tuple(value_text(v) for v in values.values()), (values, {}))
        m = nested_metrics(dict(row), metric_cols)
        m["seed"] = row[SEED]
        entry[1].setdefault(value_text(row[CONTROLLER]), []).append(m)
    return groups


def grouped(study: Study, rows: Sequence[Mapping[str, Any]],
            keys: Sequence[str] | None = None
            ) -> list[tuple[dict[str, Any], Scenario, dict[str, list[dict[str, Any]]]]]:
    """The rows per point of ``keys`` (default ``point_keys``), in grid order:
    (those axis values, the point's scenario, controller -> nested metrics of
    each run in seed order). Points with no row yet are left out."""
    by = point_keys(study) if keys is None else list(keys)
    groups = group_rows(rows, study.keys, by)
    scenario: dict[tuple[str, ...], Scenario] = {}
    for cell, sc in study.points:
        scenario.setdefault(tuple(value_text(cell[k]) for k in by), sc)
    return [(groups[k][0], sc, groups[k][1]) for k, sc in scenario.items() if k in groups]
