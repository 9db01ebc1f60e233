"""Studies: Monte Carlo over seeds, sweeps over a grid, the paper's reproduction."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from auvhunt.api.base import (
    ArgumentError,
    check_cluster,
    check_controllers,
    check_counts,
    check_out_folder,
    study_seeds,
    write_json,
)
from auvhunt.messages import Row, Value
from auvhunt.scenarios.schema import Scenario

RUNS = 100  # seeds per point of a study unless the runs or the seeds are given

if TYPE_CHECKING:
    from auvhunt.studies.compare import Paired
    from auvhunt.studies.results import EpisodeMetrics, Summary, SweepPoint
    from auvhunt.studies.study import Study


def _study(sc: Scenario, vary: Mapping[str, Sequence[Value]], runs: int | None,
           controllers: Sequence[str] | None, jobs: int, seeds: Sequence[int] | None,
           fixed: Mapping[str, Value] | None) -> Study:
    from auvhunt.studies.study import StudyError, make_study

    if runs is not None and seeds is not None:
        raise ArgumentError(f"--runs {runs} and --seeds: give one (the seeds say how many runs)")
    runs = RUNS if runs is None else runs
    check_counts(runs, jobs)
    names = None if controllers is None else check_controllers(sc, controllers)
    if seeds is not None and "run.seed" in (fixed or {}):
        raise ArgumentError("--set run.seed: the study's seeds are given, so this value "
                            "would be ignored")
    try:
        return make_study(sc, vary, names, study_seeds(sc, runs, seeds), fixed)
    except StudyError as exc:
        raise ArgumentError(str(exc)) from None


def _run(study: Study, jobs: int, progress: bool, out: str | Path | None, resume: bool,
         force: bool, command: str | None, cluster: str | None = None,
         chunk: int = 1) -> tuple[list[Row], float, int, int]:
    """The study's rows, the wall time of this call (after the imports that
    a run needs, as benchmarks/montecarlo.py counts), the rows it made and
    the runs behind them (fewer when two points are the same runs)."""
    import time

    from auvhunt.agents.estimation import estimator_class
    from auvhunt.studies.montecarlo import worker_count
    from auvhunt.studies.study import StudyError, distinct_runs, run_study

    check_cluster(cluster, chunk)
    if out is not None:
        check_out_folder(out)
    for name in sorted({p.fleet.estimator for _, p in study.points}):
        estimator_class(name)
    made: list[Row] = []

    t0 = time.perf_counter()
    try:
        rows = run_study(study, worker_count(jobs), progress, Path(out) if out else None,
                         resume, force, command, on_row=made.append, cluster=cluster, chunk=chunk)
    except StudyError as exc:
        raise ArgumentError(str(exc)) from None
    return rows, time.perf_counter() - t0, len(made), distinct_runs(study, made)


@dataclass
class MonteCarlo:
    """Many seeds per controller: ``rows`` (one flat dict per run, as
    runs.csv holds them), ``results`` (controller -> the nested metrics of
    each run, in seed order) and ``summary`` (what summary.json holds)."""

    scenario: Scenario
    rows: list[Row]
    results: dict[str, list[EpisodeMetrics]]
    summary: Summary
    made: int = 0  # runs this call ran (the rest were in the table already)

    def markdown(self) -> str:
        """The summary as a table shaped like the paper's Table 4."""
        from auvhunt.studies.montecarlo import summary_markdown

        return summary_markdown(self.summary)

    def save(self, out: str | Path) -> list[Path]:
        """Write ``summary.json`` and ``summary.md`` into ``out``
        (ArgumentError when ``out`` is a file, or under one)."""
        check_out_folder(out)
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        write_json(out / "summary.json", self.summary)
        (out / "summary.md").write_text(self.markdown(), encoding="utf-8")
        return [out / "summary.json", out / "summary.md"]


def monte_carlo(sc: Scenario, runs: int | None = None, controllers: Sequence[str] | None = None,
                jobs: int = 0, progress: bool = True, seeds: Sequence[int] | None = None,
                out: str | Path | None = None, resume: bool = False, force: bool = False,
                fixed: Mapping[str, Value] | None = None, command: str | None = None,
                cluster: str | None = None, chunk: int = 1) -> MonteCarlo:
    """In-process episodes of every controller on the same seeds: ``seeds``,
    or ``run.seed`` to ``run.seed + runs - 1`` (``runs`` 100 unless given;
    not both); on ``jobs`` processes (0: one
    per core). ``controllers`` defaults to the scenario's own.

    With ``out`` every run is appended to ``out/runs.csv`` as it finishes and
    ``study.json``, ``summary.json`` and ``summary.md`` are written; a folder
    that holds a study is refused unless ``resume`` (run only what is missing)
    or ``force`` (start again). ``fixed`` names the overrides behind ``sc``
    (they go into study.json, and one the study would ignore is an error).
    ``cluster`` (``tcp://HOST:8786``) runs the episodes on that
    ``dask.distributed`` scheduler instead, ``chunk`` runs per work unit."""
    from auvhunt.studies.montecarlo import summary, worker_count
    from auvhunt.studies.study import grouped

    study = _study(sc, {}, runs, controllers, jobs, seeds, fixed)
    rows, wall, made, _ = _run(study, jobs, progress, out, resume, force, command, cluster,
                               chunk)
    ((_, point, results),) = grouped(study, rows, keys=[])
    mc = MonteCarlo(sc, rows, results, {**summary(point, results), "wall_time_s": wall,
                                        "jobs": worker_count(jobs)}, made)
    if out is not None:
        from auvhunt.studies.sweep import caption, draw, points_of

        mc.save(out)
        draw(points_of(study, rows), Path(out) / "summary.png", made=caption(Path(out)))
    return mc


@dataclass
class Sweep:
    """A Monte Carlo at every point of a grid: ``points`` (per point its
    ``values`` and ``summary``) and ``rows`` (one flat dict per run, with the
    point's values, as runs.csv holds them)."""

    scenario: Scenario
    keys: list[str]
    points: list[SweepPoint]
    rows: list[Row]
    made: int = 0  # rows this call made (the rest were in the table already)
    # the runs behind them: fewer when two points are the same runs (a key
    # that a controller does not read), whose rows share one run per seed
    ran: int = 0


def sweep(sc: Scenario, vary: Mapping[str, Sequence[Value]], runs: int | None = None,
          controllers: Sequence[str] | None = None, jobs: int = 0, progress: bool = True,
          out: str | Path | None = None, seeds: Sequence[int] | None = None,
          resume: bool = False, force: bool = False, fixed: Mapping[str, Value] | None = None,
          command: str | None = None, cluster: str | None = None, chunk: int = 1) -> Sweep:
    """A Monte Carlo at every combination of the ``vary`` values (dotted keys,
    typed values, the first key slowest; ``fleet.controller`` is a key like
    any other, ``controllers`` a shorthand for it), the same seeds at every
    point. Every point is validated before the first run. Writes nothing
    unless ``out`` is given (then runs.csv as runs finish, study.json,
    sweep.json, sweep.md and sweep.png; ``resume``, ``force``, ``cluster``
    and ``chunk`` as for ``monte_carlo``)."""
    from auvhunt.studies.study import point_keys
    from auvhunt.studies.sweep import points_of, write_outputs

    if not isinstance(vary, Mapping) or not vary:
        raise ArgumentError("--vary: give at least one key and its values, e.g. "
                            "{'channel.loss_probability': [0, 0.3]}")
    for key, values in vary.items():
        if isinstance(values, (str, bytes)) or not isinstance(values, Sequence) or not values:
            raise ArgumentError(f"--vary {key}: expected a non-empty list of values, "
                                f"got {values!r}")
    study = _study(sc, vary, runs, controllers, jobs, seeds, fixed)
    rows, _, made, ran = _run(study, jobs, progress, out, resume, force, command, cluster,
                              chunk)
    points = points_of(study, rows)
    if out is not None:
        write_outputs(study, points, Path(out))
    return Sweep(sc, point_keys(study), points, rows, made, ran)


def reproduce(out: str | Path = "out/reproduce", runs: int = 100, jobs: int = 0,
              progress: bool = True, resume: bool = False, force: bool = False,
              command: str | None = None) -> Path:
    """The paper's figures and tables in ``out`` (Figs. 4-11 in kind, Tables
    2-4 beside the paper's values); returns the path of its README. The
    Monte Carlo of each case is a study in ``out/CASE`` (runs.csv,
    study.json): ``resume`` runs only what it lacks, ``force`` starts it
    again, and a folder that holds one is refused otherwise."""
    from auvhunt.studies.montecarlo import worker_count
    from auvhunt.studies.reproduce import reproduce as make
    from auvhunt.studies.study import StudyError

    check_counts(runs, jobs)
    if resume and force:
        raise ArgumentError("--resume and --force: give one")
    check_out_folder(out)
    try:
        return make(Path(out), runs, worker_count(jobs), progress, resume, force, command)
    except StudyError as exc:
        raise ArgumentError(str(exc)) from None


def parse_seeds(text: str) -> list[int]:
    """Seeds as a user writes them: '100-199', '1,5,9', '0-3,10'; a bad or
    repeated seed is an ArgumentError naming it."""
    from auvhunt.studies.study import StudyError
    from auvhunt.studies.study import parse_seeds as parse

    try:
        return parse(text)
    except StudyError as exc:
        raise ArgumentError(str(exc)) from None


def parse_axes(specs: Sequence[str]) -> dict[str, list[Value]]:
    """Grid axes as a user writes them, ``KEY=V1,V2,...`` each (commas inside
    [...] or quotes stay), every value read as TOML (a bare word is a string)."""
    from auvhunt.scenarios.schema import parse_override
    from auvhunt.studies.sweep import split_values

    if not specs:
        raise ArgumentError("--vary: give at least one KEY=V1,V2,...")
    axes: dict[str, list[Value]] = {}
    for spec in specs:
        key, sep, rest = spec.partition("=")
        key = key.strip()
        values = split_values(rest) if sep else []
        if not key or not sep or not all(values):
            raise ArgumentError(f"--vary {spec!r}: expected KEY=V1,V2,... (no empty value)")
        if key in axes:
            raise ArgumentError(f"--vary: {key!r} given twice")
        axes[key] = [parse_override(f"{key}={v}")[1] for v in values]
    return axes


def finished_runs(out: str | Path) -> tuple[Path, int]:
    """The table of the study in ``out`` and how many runs it holds."""
    from auvhunt.studies.table import TABLE

    table = Path(out) / TABLE
    if not table.exists():
        return table, 0
    return table, max(0, len(table.read_text(encoding="utf-8").splitlines()) - 1)


def compare(folder: str | Path, axis: str, base: Value,
            out: str | Path | None = None) -> tuple[list[Paired], list[Path]]:
    """The paired comparison of a study folder's points along ``axis``
    against its value ``base``, run by run on the same seeds (studies/compare.py):
    per point and value, success and safe success minus the base with their
    95 % intervals (Newcombe, paired) and McNemar's exact p, and time to
    capture minus the base. Writes compare.json, compare.md and compare.png
    into ``out`` (default: the study's folder, where a comparison along
    another axis replaces them); returns the rows and the paths."""
    from auvhunt.studies.compare import write_comparison
    from auvhunt.studies.study import StudyError

    if out is not None:
        check_out_folder(out)
    try:
        return write_comparison(Path(folder), axis, str(base),
                                None if out is None else Path(out))
    except StudyError as exc:
        raise ArgumentError(str(exc)) from None
