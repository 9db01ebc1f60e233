"""The public Python API; the ``auvhunt`` command line is a thin layer over it.

::

    import auvhunt as ah
    sc = ah.load("scenarios/paper_static.toml", {"fleet.count": 12})
    sc2 = sc.replace({"channel.loss_probability": 0.3})
    ep = ah.run(sc2, seed=3)                      # .metrics, .record
    mc = ah.monte_carlo(sc2, runs=100, controllers=["hap-iapf", "apf"], progress=False)
    sw = ah.sweep(sc, vary={"channel.loss_probability": [0, 0.3]}, runs=50)
    fl = ah.launch(sc2, seed=3, out="out/fleet")  # the real multi-process fleet

Bad scenario values raise ``ScenarioError`` and bad arguments
``ArgumentError``, both ``ValueError`` with a one-line message. Nothing is
written to disk unless a call is given ``out`` (``launch`` always needs a
folder: its nodes write their record and logs there).
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from auvhunt.engine.record import Record
from auvhunt.scenarios.schema import CONTROLLERS, Overrides, Scenario
from auvhunt.scenarios.schema import load as _load


class ArgumentError(ValueError):
    """A bad argument to an API call or a command (not a scenario value)."""


class FleetError(RuntimeError):
    """A launched fleet did not run to the end; the message says which node
    failed and why, and where the record so far and the logs are."""


def load(path: str | Path, overrides: Overrides = ()) -> Scenario:
    """Read and validate a scenario file, with overrides as a dict of dotted
    keys and typed values (``{"fleet.count": 12}``)."""
    return _load(path, overrides)


def _with(sc: Scenario, seed: int | None, controller: str | None) -> Scenario:
    changes: dict[str, Any] = {}
    if seed is not None:
        changes["run.seed"] = seed
    if controller is not None:
        changes["fleet.controller"] = controller
    return sc.replace(changes) if changes else sc


def _write_json(path: Path, obj: Any) -> None:
    path.write_text(json.dumps(obj, indent=2) + "\n", encoding="utf-8")


# -- one episode -----------------------------------------------------------------
@dataclass
class Episode:
    """One in-process episode: its scenario, record and metrics."""

    scenario: Scenario
    record: Record
    metrics: dict[str, Any]

    def save(self, out: str | Path) -> list[Path]:
        """Write ``record.msgpack``, ``metrics.json`` and ``trajectory.png``
        into ``out``; return their paths."""
        from auvhunt.studies.metrics import outcome_text
        from auvhunt.studies.plots import trajectory_figure

        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        sc = self.scenario
        paths = [out / "metrics.json", out / "record.msgpack", out / "trajectory.png"]
        self.record.write(paths[1])
        _write_json(paths[0], self.metrics)
        trajectory_figure(self.record, paths[2],
                          f"{sc.run.name}: {sc.fleet.controller}, seed {sc.run.seed}\n"
                          f"{outcome_text(self.metrics)}")
        return paths


def run(sc: Scenario, seed: int | None = None, controller: str | None = None) -> Episode:
    """One episode in this process (the lockstep clock, whatever ``run.clock``
    says), with ``run.seed`` and ``fleet.controller`` replaced when given."""
    from auvhunt.engine import run_episode
    from auvhunt.studies.metrics import run_metrics

    sc = _with(sc, seed, controller)
    result = run_episode(sc)
    return Episode(sc, result.record, run_metrics(sc, result))


# -- Monte Carlo and sweeps ---------------------------------------------------------
def _controllers(sc: Scenario, controllers: Sequence[str]) -> list[str]:
    if isinstance(controllers, str):
        raise ArgumentError(f"controllers {controllers!r}: expected a list of names")
    names = list(controllers)
    if not names:
        raise ArgumentError("controllers: empty list")
    for c in names:
        if c not in CONTROLLERS:
            raise ArgumentError(f"controllers: unknown controller {c!r} "
                                f"(choose from {', '.join(CONTROLLERS)})")
    if len(set(names)) < len(names):
        raise ArgumentError(f"controllers: {', '.join(names)} names one twice")
    return names


def _cluster(cluster: str | None, chunk: int) -> None:
    if cluster is not None and not (isinstance(cluster, str) and "://" in cluster):
        raise ArgumentError(f"cluster {cluster!r}: expected a scheduler address such as "
                            "tcp://HOST:8786")
    if isinstance(chunk, bool) or not isinstance(chunk, int) or chunk < 1:
        raise ArgumentError(f"chunk: must be an integer of at least 1, got {chunk!r}")


def _counts(runs: int, jobs: int) -> None:
    if isinstance(runs, bool) or not isinstance(runs, int) or runs < 1:
        raise ArgumentError(f"runs: must be an integer of at least 1, got {runs!r}")
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 0:
        raise ArgumentError(f"jobs: must be an integer of at least 0 (0: one per core), "
                            f"got {jobs!r}")


def _seeds(sc: Scenario, runs: int, seeds: Sequence[int] | None) -> list[int]:
    if seeds is None:
        return list(range(sc.run.seed, sc.run.seed + runs))
    seeds = list(seeds)
    if any(isinstance(x, bool) or not isinstance(x, int) or x < 0 for x in seeds):
        raise ArgumentError(f"seeds: expected integers of at least 0, got {seeds!r}")
    if len(set(seeds)) < len(seeds):
        raise ArgumentError("seeds: a seed is given twice")
    return seeds


def _study(sc: Scenario, vary: Mapping[str, Sequence[Any]], runs: int,
           controllers: Sequence[str] | None, jobs: int, seeds: Sequence[int] | None,
           fixed: Mapping[str, Any] | None) -> Any:
    from auvhunt.studies.study import StudyError, make_study

    _counts(runs, jobs)
    names = None if controllers is None else _controllers(sc, controllers)
    if seeds is not None and "run.seed" in (fixed or {}):
        raise ArgumentError("--set run.seed: the study's seeds are given, so this value "
                            "would be ignored")
    try:
        return make_study(sc, vary, names, _seeds(sc, runs, seeds), fixed)
    except StudyError as exc:
        raise ArgumentError(str(exc)) from None


def _run(study: Any, jobs: int, progress: bool, out: str | Path | None, resume: bool,
         force: bool, command: str | None, cluster: str | None = None,
         chunk: int = 1) -> tuple[list[dict[str, Any]], float, int]:
    """The study's rows, the wall time of this call (after the imports that
    a run needs, as benchmarks/montecarlo.py counts) and the runs it made."""
    import time

    from auvhunt.agents.estimation import estimator_class
    from auvhunt.studies.montecarlo import worker_count
    from auvhunt.studies.study import StudyError, run_study

    _cluster(cluster, chunk)
    for name in sorted({p.fleet.estimator for _, p in study.points}):
        estimator_class(name)
    made = [0]

    def count(_row: dict[str, Any]) -> None:
        made[0] += 1

    t0 = time.perf_counter()
    try:
        rows = run_study(study, worker_count(jobs), progress, Path(out) if out else None,
                         resume, force, command, on_row=count, cluster=cluster, chunk=chunk)
    except StudyError as exc:
        raise ArgumentError(str(exc)) from None
    return rows, time.perf_counter() - t0, made[0]


@dataclass
class MonteCarlo:
    """Many seeds per controller: ``rows`` (one flat dict per run, as
    runs.csv holds them), ``results`` (controller -> the nested metrics of
    each run, in seed order) and ``summary`` (what summary.json holds)."""

    scenario: Scenario
    rows: list[dict[str, Any]]
    results: dict[str, list[dict[str, Any]]]
    summary: dict[str, Any]
    made: int = 0  # runs this call ran (the rest were in the table already)

    def markdown(self) -> str:
        """The summary as a table shaped like the paper's Table 4."""
        from auvhunt.studies.montecarlo import summary_markdown

        return summary_markdown(self.summary)

    def save(self, out: str | Path) -> list[Path]:
        """Write ``summary.json`` and ``summary.md`` into ``out``."""
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        _write_json(out / "summary.json", self.summary)
        (out / "summary.md").write_text(self.markdown(), encoding="utf-8")
        return [out / "summary.json", out / "summary.md"]


def monte_carlo(sc: Scenario, runs: int = 100, controllers: Sequence[str] | None = None,
                jobs: int = 0, progress: bool = True, seeds: Sequence[int] | None = None,
                out: str | Path | None = None, resume: bool = False, force: bool = False,
                fixed: Mapping[str, Any] | None = None, command: str | None = None,
                cluster: str | None = None, chunk: int = 1) -> MonteCarlo:
    """In-process episodes of every controller on the same seeds: ``seeds``,
    or ``run.seed`` to ``run.seed + runs - 1``; on ``jobs`` processes (0: one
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
    rows, wall, made = _run(study, jobs, progress, out, resume, force, command, cluster,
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
    points: list[dict[str, Any]]
    rows: list[dict[str, Any]]
    made: int = 0  # runs this call ran (the rest were in the table already)


def sweep(sc: Scenario, vary: Mapping[str, Sequence[Any]], runs: int = 100,
          controllers: Sequence[str] | None = None, jobs: int = 0, progress: bool = True,
          out: str | Path | None = None, seeds: Sequence[int] | None = None,
          resume: bool = False, force: bool = False, fixed: Mapping[str, Any] | None = None,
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
        raise ArgumentError("vary: give at least one key and its values, e.g. "
                            "{'channel.loss_probability': [0, 0.3]}")
    for key, values in vary.items():
        if isinstance(values, (str, bytes)) or not isinstance(values, Sequence) or not values:
            raise ArgumentError(f"vary: {key}: expected a non-empty list of values, "
                                f"got {values!r}")
    study = _study(sc, vary, runs, controllers, jobs, seeds, fixed)
    rows, _, made = _run(study, jobs, progress, out, resume, force, command, cluster, chunk)
    points = points_of(study, rows)
    if out is not None:
        write_outputs(study, points, Path(out))
    return Sweep(sc, point_keys(study), points, rows, made)


# -- the distributed fleet -----------------------------------------------------------
@dataclass
class Fleet:
    """A launched fleet, or this machine's part of one: its nodes (name ->
    pid) and run id; with the recorder here also its record and metrics."""

    scenario: Scenario
    out: Path
    run_id: str
    nodes: dict[str, int]
    record: Record | None
    metrics: dict[str, Any] | None


def _failures(errors: Mapping[str, str]) -> str:
    """The last line of each failed node's log, nodes with the same reason
    named together: 'agent 4, agent 5: no world node ...'."""
    by_reason: dict[str, list[str]] = {}
    for name, log in errors.items():
        if log:
            line = log.splitlines()[-1]
            by_reason.setdefault(line.partition(": error: ")[2] or line, []).append(name)
    return "; ".join(f"{', '.join(names)}: {reason}" for reason, names in by_reason.items())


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

    _counts(runs, jobs)
    if resume and force:
        raise ArgumentError("resume and force: give one")
    try:
        return make(Path(out), runs, worker_count(jobs), progress, resume, force, command)
    except StudyError as exc:
        raise ArgumentError(str(exc)) from None


def certs(sc: Scenario, folder: str | Path, days: float = 365.0) -> list[str]:
    """Make a fleet CA and a certificate and key per node of ``sc``'s fleet in
    ``folder``, for secure mode (``launch(..., secure=folder)``); returns the
    node names (the certificates' common names)."""
    from auvhunt.fleet.secure import make_certs

    return make_certs(Path(folder), sc.fleet.count, days)


def launch(sc: Scenario, seed: int | None = None, out: str | Path | None = None,
           nodes: str | None = None, run_id: str | None = None,
           listen: Sequence[str] = (), connect: Sequence[str] = (),
           zenoh_args: Sequence[str] = (), start_timeout_s: float = 20.0,
           secure: str | Path | None = None, viewer_port: int | None = None) -> Fleet:
    """Run one episode as a fleet of OS processes over Zenoh (lockstep or
    real time, as ``run.clock`` says) and wait for its end; no process is
    left behind, whatever happens.

    ``out`` (default ``out/NAME/launch-seedN``) gets the record, the node
    logs, ``nodes.json``, ``scenario.toml`` (what the nodes loaded),
    ``metrics.json`` and ``trajectory.png``. For a fleet spread over
    machines, ``nodes`` names this machine's part ("world,channel,recorder,
    agents:0-3"), with the shared ``run_id`` and ``listen`` (the part with the
    world) or ``connect`` (the others). Raises FleetError if the fleet did not
    run to the end, ArgumentError for a bad part. ``secure`` (a folder of
    ``certs``) runs every node in secure mode: mutual TLS and access rules.
    ``viewer_port`` adds a viewer node: the run live in Foxglove at
    ws://127.0.0.1:PORT.
    """
    from auvhunt.fleet.launcher import LaunchError, all_nodes_of, parse_nodes
    from auvhunt.fleet.launcher import launch as start_fleet
    from auvhunt.studies.metrics import fleet_metrics

    sc = _with(sc, seed, None)
    folder = Path(out) if out else Path(f"out/{sc.run.name}/launch-seed{sc.run.seed}")
    part = None
    if nodes is not None or listen or connect:
        try:
            part = parse_nodes(nodes or "world,channel,recorder,agents", sc.fleet.count)
        except ValueError as exc:
            raise ArgumentError(str(exc)) from None
        if not run_id:
            raise ArgumentError("run_id: a fleet spread over machines needs one run id, "
                                "the same on every machine")
    zargs = list(zenoh_args)
    if secure is not None:
        from auvhunt.fleet.secure import SecureError, check_identity, identity

        try:
            names = [identity(role, i) for role, i in part or all_nodes_of(sc.fleet.count)]
            names += ["launcher"] * bool(sc.faults) + ["viewer"] * (viewer_port is not None)
            for name in names:
                check_identity(Path(secure), name)
        except SecureError as exc:
            raise ArgumentError(str(exc)) from None
        zargs += ["--secure", str(Path(secure).resolve())]
    try:
        res = start_fleet(sc, folder, start_timeout_s, nodes_to_start=part, run_id=run_id,
                          listen=list(listen), connect=list(connect),
                          zenoh_args=zargs, viewer_port=viewer_port)
    except LaunchError as exc:
        raise FleetError(f"{exc}; every node stopped; record so far in "
                         f"{folder}/record.msgpack, node logs in {folder}/logs") from None
    if res["world_rc"] not in (0, None) or res["errors"]:
        detail = _failures(res["errors"]) or f"world exited with {res['world_rc']}"
        kept = (f"record so far in {folder}/record.msgpack, " if "recorder" in res["nodes"]
                else "")
        raise FleetError(f"the fleet did not run to the end: {detail}; {kept}node logs in "
                         f"{folder}/logs")
    if "recorder" not in res["nodes"]:  # the metrics are made where the record is
        return Fleet(sc, folder, res["run_id"], res["nodes"], None, None)
    from auvhunt.studies.metrics import outcome_text
    from auvhunt.studies.plots import trajectory_figure

    rec = Record.read(res["record"])
    m = fleet_metrics(sc, rec, res["nodes"], res["faults"])
    _write_json(folder / "metrics.json", m)
    trajectory_figure(rec, folder / "trajectory.png",
                      f"{sc.run.name}: {sc.fleet.controller}, seed {sc.run.seed} (launched)\n"
                      f"{outcome_text(m)}")
    if res["fault_errors"]:
        raise FleetError(f"a scripted fault could not be carried out: "
                         f"{'; '.join(res['fault_errors'])}; metrics in {folder}/metrics.json")
    return Fleet(sc, folder, res["run_id"], res["nodes"], rec, m)
