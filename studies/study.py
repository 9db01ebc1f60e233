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

import contextlib
import itertools
import json
import os
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from tqdm import tqdm

from auvhunt.messages import Json, Row, Value
from auvhunt.scenarios.schema import Scenario, digest, to_dict
from auvhunt.studies.folder import COMPARE_FILES, FolderLock, StudySpec, finish, prepare
from auvhunt.studies.metrics import flat_metrics, nested_metrics
from auvhunt.studies.montecarlo import episodes, value_text
from auvhunt.studies.results import EpisodeMetrics
from auvhunt.studies.table import SEED, TABLE, StudyError, Table, read_table
from auvhunt.world.task import MIN_HUNTERS

CONTROLLER = "fleet.controller"
# Keys an in-process study run would ignore: an axis or an override on them
# would change nothing, silently.
IGNORED = {
    "run.seed": "the seeds of a study are its --seeds (or --runs from the file's run.seed)",
    "run.clock": "in-process runs are lockstep; the clock applies to `auvhunt launch`",
    "run.realtime_factor": "in-process runs are lockstep; the clock applies to `auvhunt launch`",
}


class StudyNote(UserWarning):
    """Something about a study worth saying that is not an error (a one-value
    axis); the command line prints it as a note."""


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


Point = dict[str, Value]  # a point of a study's grid: axis -> its value there


@dataclass
class Study:
    """The grid and the seeds of one study, all points validated."""

    base: Scenario
    axes: list[tuple[str, list[Value]]]  # first slowest; fleet.controller among them
    seeds: list[int]
    fixed: dict[str, Value] = field(default_factory=dict)  # overrides behind ``base``
    points: list[tuple[Point, Scenario]] = field(default_factory=list)

    @property
    def keys(self) -> list[str]:
        return [k for k, _ in self.axes]

    def tasks(self) -> list[tuple[Point, Scenario, int]]:
        """Every (point values, point scenario, seed), point by point, seeds in order."""
        return [(cell, sc, seed) for cell, sc in self.points for seed in self.seeds]

    def row_key(self, cell: Mapping[str, Value], seed: Value) -> tuple[str, ...]:
        return (*(value_text(cell[k]) for k in self.keys), str(seed))

    def spec(self) -> StudySpec:
        """What makes two studies the same study (checked on resume)."""
        spec: StudySpec = {"scenario_digest": digest(self.base),
                           "axes": {k: [value_text(v) for v in vs] for k, vs in self.axes},
                           "seeds": self.seeds}
        tables = plugin_tables([sc for _, sc in self.points])
        if tables:  # a plugin chosen by an axis: its values are in no digest else
            spec["plugin_tables"] = tables
        return spec


def plugin_tables(scenarios: Sequence[Scenario]) -> dict[str, Json]:
    """The table of each plugin the scenarios choose ("controller.NAME": its
    values, as the resolved scenario holds them, defaults filled in)."""
    from auvhunt.scenarios.registry import REGISTRY, SECTIONS

    out: dict[str, Json] = {}
    for sc in scenarios:
        values = to_dict(sc)
        for kind, chosen in (("controller", sc.fleet.controller),
                             ("estimator", sc.fleet.estimator), ("channel", sc.channel.model)):
            section = values.get(SECTIONS[kind])
            if not REGISTRY.get(kind, chosen).builtin and isinstance(section, dict):
                out[f"{SECTIONS[kind]}.{chosen}"] = section.get(chosen)
    return out


def vary_said(cell: Point) -> dict[str, str]:
    """How an error names a point's values: as the axis that gave each."""
    return {key: f"--vary {key}={value_text(value)}" for key, value in cell.items()}


def grid(axes: Sequence[tuple[str, Sequence[Value]]]) -> list[Point]:
    """Every combination of the axes' values, as override dicts, first axis slowest."""
    return [dict(zip((key for key, _ in axes), combo, strict=True))
            for combo in itertools.product(*(values for _, values in axes))]


def _as_run(base: Scenario, key: str, value: Value) -> Json:
    """``value`` of ``key`` as a run would see it (its type from the schema:
    0 and 0.0 of a float key are one value); ScenarioError if it is not one."""
    node: Json = to_dict(base.replace({key: value}, vary_said({key: value})))
    for part in key.split("."):
        if not isinstance(node, dict) or part not in node:
            return value_text(value)
        node = node[part]
    return node


def distinct_runs(study: Study, rows: Sequence[Row]) -> int:
    """How many runs are behind ``rows``: the rows of two points that are the
    same runs (``_note_same_runs``) share one per seed."""
    of = {study.row_key(cell, "")[:-1]: runs_key(sc) for cell, sc in study.points}
    return len({(of[study.row_key(row, "")[:-1]], row[SEED]) for row in rows})


# Keys that only one built-in model reads (channel/acoustic.py, the modem
# and the sea; agents/kalman.py, the tracks' noise): with the other built-in
# models a point that differs in them alone runs the same episodes
# (tests/test_study_folder.py runs each to check it). A plugin may read any key.
ACOUSTIC_ONLY = ("preset", "frame_bytes", "carrier_khz", "bandwidth_hz", "bitrate_bps",
                 "source_level_db", "modulation", "preamble_s", "spreading", "fading",
                 "shadowing_std_db", "shipping", "wind_mps", "sound_speed_mps",
                 "temperature_c", "salinity_ppt", "depth_m")
KALMAN_ONLY = ("neighbour_accel_std_mps2", "target_accel_std_mps2", "prior_position_std_m")


def runs_key(sc: Scenario) -> str:
    """What one point's runs depend on: its scenario without the tables of
    the controllers it does not run, nor the keys its built-in channel model
    or estimator does not read (two points with one key run the same
    episodes, seed by seed)."""
    d = to_dict(sc)
    d["controller"] = {sc.fleet.controller: d["controller"].get(sc.fleet.controller)}
    unread = [("channel", ACOUSTIC_ONLY)] * (sc.channel.model == "ideal") + [
        ("estimation", KALMAN_ONLY)] * (sc.fleet.estimator in ("last", "dead-reckoning"))
    for section, keys in unread:
        for key in keys:
            d.get(section, {}).pop(key, None)
    return json.dumps(d, sort_keys=True, default=str)


def _note_same_runs(study: Study) -> None:
    """Say so when two points are the same runs: a key of one controller's
    table (``controller.hap-iapf.*``) varied beside another controller, which
    never reads it. The grid stays whole, but each such run is made once and
    its row written for every point it stands for: copies, not evidence."""
    seen: dict[str, Point] = {}
    for cell, sc in study.points:
        same = seen.setdefault(runs_key(sc), cell)
        if same is not cell:
            warnings.warn(StudyNote(
                f"{sc.fleet.controller}: the points {_cell_text(same)} and "
                f"{_cell_text(cell)} are the same runs ({sc.fleet.controller}, the "
                f"{sc.channel.model} channel and the {sc.fleet.estimator} estimator read no "
                "key that differs between them): each seed is run once, and its row "
                "written for both"), stacklevel=3)


def _cell_text(cell: Mapping[str, Value]) -> str:
    return ", ".join(f"{k}={value_text(v)}" for k, v in cell.items() if k != CONTROLLER)


def make_study(base: Scenario, vary: Mapping[str, Sequence[Value]],
               controllers: Sequence[str] | None, seeds: Sequence[int],
               fixed: Mapping[str, Value] | None = None) -> Study:
    """A study of ``base`` over ``vary`` (dotted key -> values) and
    ``controllers`` (sugar for the ``fleet.controller`` axis), checked whole
    before anything runs: an ignored key, a repeated value, a bad value at any
    point is a StudyError or ScenarioError that names it."""
    fixed = dict(fixed or {})
    axes: list[tuple[str, list[Value]]] = []
    for key, values in vary.items():
        if key in IGNORED:
            raise StudyError(f"--vary {key}: a study run ignores it ({IGNORED[key]})")
        values = list(values)
        if not values:
            raise StudyError(f"--vary {key}: no value")
        typed = [_as_run(base, key, v) for v in values]  # 0 and 0.0 are one value
        dup = next((value_text(values[i]) for i, t in enumerate(typed) if t in typed[:i]),
                   None)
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
    study.points = [(cell, base.replace(cell, vary_said(cell))) for cell in grid(axes)]
    few = next(((cell, sc) for cell, sc in study.points if sc.fleet.count < MIN_HUNTERS), None)
    if few is not None:
        where = ", ".join(f"{k}={value_text(v)}" for k, v in few[0].items())
        raise StudyError(f"{where}: {few[1].fleet.count} AUVs (fleet.count) can never "
                         f"complete the hunt, which needs {MIN_HUNTERS} round the target "
                         "(world/task.py); every run of that point would fail")
    _note_same_runs(study)
    for key, values in axes:
        if len(values) == 1 and key in vary:
            warnings.warn(StudyNote(f"--vary {key} has one value "
                                    f"({value_text(values[0])}): every run uses it"),
                          stacklevel=2)
    return study


# -- running -------------------------------------------------------------------------
def run_study(study: Study, jobs: int = 0, progress: bool = True, out: Path | None = None,
              resume: bool = False, force: bool = False, command: str | None = None,
              on_row: Callable[[Row], None] | None = None,
              cluster: str | None = None, chunk: int = 1) -> list[Row]:
    """Run every (point, seed) of ``study`` not yet in ``out/runs.csv`` and
    return all its rows (point by point, seeds in order). Without ``out``
    nothing is written. With it, one writer at a time (``FolderLock``), and a
    folder that holds a study is refused unless ``resume`` (the same study,
    with the same seeds or more) or ``force`` (every output cleared). The
    runs go to ``jobs`` local processes, or to the Dask scheduler at
    ``cluster`` (``chunk`` runs per work unit); rows stream into the table
    either way."""
    if out is None:
        return _run_rows(study, set(), None, jobs, progress, on_row, cluster, chunk)
    out.mkdir(parents=True, exist_ok=True)
    with FolderLock(out):
        done = prepare(study, out, resume, force, command, jobs, cluster)
        if len(done) < len(study.tasks()):
            _drop_stale_compare(out)
        table = Table(out / TABLE)
        try:
            _run_rows(study, done, table, jobs, progress, on_row, cluster, chunk)
        except BaseException:  # Ctrl-C, a failed run: what is done stamped, then raised
            table.close()
            _cut_short(study, out)
            raise
        table.close()
        rows = _in_task_order(study, read_table(out / TABLE, study.keys))
        if len(rows) == len(study.tasks()):  # complete: the table in grid order, replaced whole
            _rewrite(out / TABLE, rows)
        write_parquet(rows, out / "runs.parquet")
        finish(out, len(rows), distinct_runs(study, rows))
    return rows


def _drop_stale_compare(out: Path) -> None:
    """A study about to gain runs: its compare.* (``auvhunt compare``) would
    speak of the table before; they go, said in a note."""
    stale = [n for n in COMPARE_FILES if (out / n).exists()]
    for name in stale:
        (out / name).unlink()
    if stale:
        warnings.warn(f"{out}: removed {', '.join(stale)}, drawn from the table before "
                      "these runs; run compare again", StudyNote, stacklevel=3)


def _cut_short(study: Study, out: Path) -> None:
    """study.json of a command cut short: its end and the rows done so far
    (best effort: never in the way of the error or interrupt under way)."""
    with contextlib.suppress(Exception):
        rows = read_table(out / TABLE, study.keys)
        finish(out, len(rows), distinct_runs(study, rows), cut=True)


def _run_rows(study: Study, done: set[tuple[str, ...]], table: Table | None, jobs: int,
              progress: bool, on_row: Callable[[Row], None] | None,
              cluster: str | None, chunk: int) -> list[Row]:
    """Run the tasks not ``done``, each row into ``table`` as it comes; the
    rows made, in task order."""
    tasks = study.tasks()
    todo = [i for i, (cell, _, seed) in enumerate(tasks)
            if study.row_key(cell, seed) not in done]
    # tasks that are the same runs (_note_same_runs): the first is run, the
    # others get its metrics under their own axis values
    first: dict[tuple[str, int], int] = {}
    twins: dict[int, list[int]] = {}
    for i in todo:
        j = first.setdefault((runs_key(tasks[i][1]), tasks[i][2]), i)
        twins.setdefault(j, []).append(i)
    run = list(twins)
    fresh: dict[int, Row] = {}
    with tqdm(total=len(tasks), initial=len(tasks) - len(todo), disable=not progress,
              unit="run", desc="study", smoothing=0.1) as bar:
        work = [(tasks[i][1], tasks[i][2]) for i in run]
        for j, metrics in episodes(work, jobs, cluster, chunk):
            flat = flat_metrics(metrics)
            for i in twins[run[j]]:
                cell, _, seed = tasks[i]
                row: Row = {**cell, SEED: seed, **flat}
                if table is not None:
                    table.append(row)
                if on_row is not None:
                    on_row(row)
                fresh[i] = row
                bar.update()
    return [fresh[i] for i in sorted(fresh)]


def write_parquet(rows: list[Row], path: Path) -> bool:
    """runs.parquet beside runs.csv, the same rows with typed columns, when
    pyarrow is installed (``pip install 'auvhunt[parquet]'``); lists (the
    events) as JSON text. A column empty in every run still gets the type it
    has where it holds values (a tick: int64, else float64), so two studies'
    files have one schema. Whether it was written."""
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        return False
    cols = list(rows[0]) if rows else []
    data = {c: [json.dumps(r[c]) if isinstance(r[c], (list, dict)) else r[c] for r in rows]
            for c in cols}
    table = pa.table(data)
    for i, f in enumerate(table.schema):
        if pa.types.is_null(f.type):
            kind = pa.int64() if f.name.endswith("_tick") else pa.float64()
            table = table.set_column(i, f.name, table.column(i).cast(kind))
    pq.write_table(table, path)
    return True


def _rewrite(path: Path, rows: list[Row]) -> None:
    tmp = path.with_suffix(".csv.part")
    tmp.unlink(missing_ok=True)
    table = Table(tmp)
    try:
        for row in rows:
            table.append(row)
    finally:
        table.close()
    os.replace(tmp, path)


def _in_task_order(study: Study, rows: list[Row]) -> list[Row]:
    order = {study.row_key(c, s): i for i, (c, _, s) in enumerate(study.tasks())}
    return sorted((r for r in rows if study.row_key(r, r[SEED]) in order),
                  key=lambda r: order[study.row_key(r, r[SEED])])


def point_keys(study: Study) -> list[str]:
    """The axes a study's points are told apart by in tables and figures: every
    axis but the controller (each point compares its controllers), or the
    controller alone when it is the only axis."""
    return [k for k in study.keys if k != CONTROLLER] or [CONTROLLER]


Runs = dict[str, list[EpisodeMetrics]]  # controller -> the metrics of each of its runs


def group_rows(rows: Sequence[Row], axis_keys: Sequence[str],
               by: Sequence[str]) -> dict[tuple[str, ...], tuple[Point, Runs]]:
    """Table rows per value of the axes ``by``: key -> (those values,
    controller -> the nested metrics of each run, in row order, its seed
    last); the metric columns are those that are neither an axis of
    ``axis_keys`` nor the seed."""
    metric_cols = [c for c in (rows[0] if rows else {}) if c not in axis_keys and c != SEED]
    groups: dict[tuple[str, ...], tuple[Point, Runs]] = {}
    for row in rows:
        values = {k: row[k] for k in by}
        entry = groups.setdefault(tuple(value_text(v) for v in values.values()), (values, {}))
        m = nested_metrics(row, [*metric_cols, SEED])
        entry[1].setdefault(value_text(row[CONTROLLER]), []).append(m)
    return groups


def grouped(study: Study, rows: Sequence[Row], keys: Sequence[str] | None = None
            ) -> list[tuple[Point, Scenario, Runs]]:
    """The rows per point of ``keys`` (default ``point_keys``), in grid order:
    (those axis values, the point's scenario, controller -> nested metrics of
    each run in seed order). Points with no row yet are left out."""
    by = point_keys(study) if keys is None else list(keys)
    groups = group_rows(rows, study.keys, by)
    scenario: dict[tuple[str, ...], Scenario] = {}
    for cell, sc in study.points:
        scenario.setdefault(tuple(value_text(cell[k]) for k in by), sc)
    return [(groups[k][0], sc, groups[k][1]) for k, sc in scenario.items() if k in groups]
