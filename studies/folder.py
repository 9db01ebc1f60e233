"""A study's folder: who may write into it, what it already holds, and
``study.json``, how the study was made (every command that wrote into it,
the scenario as resolved, the versions, the host, the workers)."""

from __future__ import annotations

import datetime
import fcntl
import json
import os
import platform
import socket
import subprocess
import sys
from collections import Counter
from pathlib import Path
from types import TracebackType
from typing import IO, TYPE_CHECKING, NotRequired, TypedDict

from auvhunt.messages import Json, JsonMap, Row, Value
from auvhunt.scenarios.schema import Scenario, load, to_dict
from auvhunt.studies.montecarlo import seed_text, value_text
from auvhunt.studies.table import SEED, TABLE, StudyError, read_table

if TYPE_CHECKING:
    from auvhunt.studies.study import Study

PROVENANCE, LOCK = "study.json", "study.lock"
COMPARE_FILES = ("compare.json", "compare.md", "compare.png")  # auvhunt compare's
# Everything a study writes into its folder, which --force clears.
OUTPUTS = (TABLE, PROVENANCE, "runs.parquet", "summary.json", "summary.md", "summary.png",
           "sweep.json", "sweep.md", "sweep.png", "sweep_heatmap.png", *COMPARE_FILES)
VERSIONED = ("auvhunt", "numpy", "filterpy", "msgpack", "eclipse-zenoh", "dask", "distributed")


class StudySpec(TypedDict):
    """What makes two studies the same study (checked on resume): the base
    scenario's digest, the axes' values as text, the seeds, and the tables
    of the plugins its points choose ("controller.NAME": its values; none
    when every point runs built-ins)."""

    scenario_digest: str
    axes: dict[str, list[str]]
    seeds: list[int]
    plugin_tables: NotRequired[dict[str, Json]]


class Ran(TypedDict):
    """One command that wrote into a study's folder."""

    command: str
    started: str
    jobs: int | None  # the local pool's processes; None: the runs went to ``cluster``
    cluster: str | None
    finished: NotRequired[str]


class ScenarioMade(TypedDict):
    source: str
    name: str
    overrides: dict[str, str]  # what it changes from its file
    values: JsonMap            # every value, as resolved


class Provenance(StudySpec):
    """``study.json``: the study's spec and what made it (times in UTC, ISO 8601)."""

    command: str
    scenario: ScenarioMade
    axis_values: dict[str, list[Value]]
    fixed_overrides: dict[str, str]
    runs_total: int
    run_steps: int
    version: str
    versions: dict[str, str]
    host: str
    git_commit: str | None
    history: list[Ran]
    started: str
    finished: str | None
    runs_done: int | None           # rows of runs.csv, as runs_total (a point and a seed each)
    distinct_runs_done: int | None  # the episodes behind them (fewer: points with the same runs)


class FolderLock:
    """One writer per study folder: an exclusive ``flock`` on ``study.lock``,
    which holds the writer's PID. The kernel lets go of it when the writer's
    process ends, however it ends, so a lock left by a dead run is simply
    taken; a live one is refused with its holder's PID."""

    def __init__(self, out: Path) -> None:
        self.path = out / LOCK
        self._fh: IO[str] | None = None

    def __enter__(self) -> FolderLock:
        for _ in range(10):  # bounded: each retry follows a holder that just ended
            fh = open(self.path, "a+", encoding="utf-8")
            try:
                fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                fh.seek(0)
                holder = fh.read().strip() or "unknown"
                fh.close()
                raise StudyError(f"{self.path.parent}: another run (pid {holder}) is writing "
                                 "this study; wait for it to end, or give another --out") from None
            if self._still_there(fh):
                break
            fh.close()  # the lock of a file its holder removed as it ended: not this folder's
        else:
            raise StudyError(f"{self.path}: the lock file keeps being removed; is another "
                             "program cleaning this folder?")
        fh.seek(0)
        fh.truncate()
        fh.write(f"{os.getpid()}\n")
        fh.flush()
        self._fh = fh
        return self

    def _still_there(self, fh: IO[str]) -> bool:
        """Whether the locked file is still the folder's ``study.lock`` (a
        writer removes it as it ends; one that opened it before then holds
        a lock nobody else sees)."""
        try:
            return os.stat(self.path).st_ino == os.fstat(fh.fileno()).st_ino
        except FileNotFoundError:
            return False

    def __exit__(self, kind: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.path.unlink(missing_ok=True)
        if self._fh is not None:
            fcntl.flock(self._fh, fcntl.LOCK_UN)
            self._fh.close()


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


def now() -> str:
    return datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds")


def versions() -> dict[str, str]:
    """Python's and each package's version that a run's numbers depend on
    (those installed), with every installed plugin package's."""
    from importlib.metadata import PackageNotFoundError, version

    from auvhunt.scenarios.registry import KINDS, REGISTRY

    out = {"python": platform.python_version()}
    for name in VERSIONED:
        try:
            out[name] = version(name)
        except PackageNotFoundError:
            pass
    for kind in KINDS:
        for p in REGISTRY.installed()[kind].values():
            if p.package and p.version:
                out[p.package] = p.version
    return out


def _flat(d: JsonMap, prefix: str = "") -> JsonMap:
    out: JsonMap = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(_flat(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def value_changes(there: JsonMap, here: JsonMap, both: bool = False) -> list[str]:
    """Where two scenarios (as ``to_dict`` makes them) differ: 'key X
    there, Y here' for each dotted key, in key order ('-': no such key;
    long values cut); with ``both``, only keys that both hold."""
    a, b = _flat(there), _flat(here)

    def text(d: JsonMap, k: str) -> str:
        v = value_text(d[k]) if k in d else "-"
        return v if len(v) <= 60 else v[:57] + "..."
    keys = set(a) & set(b) if both else set(a) | set(b)
    return [f"{k} {text(a, k)} there, {text(b, k)} here"
            for k in sorted(keys) if a.get(k) != b.get(k)]


def overrides_of(sc: Scenario) -> dict[str, str]:
    """What ``sc``'s overrides (``load(path, overrides)`` or ``replace``)
    changed in the file it was loaded from, as dotted keys and values; {}
    when it has no file to compare with. Only what they set: not the values
    the scenario fills in from them (a chosen plugin's defaults, a preset's)."""
    try:
        base = load(sc.source)
    except (OSError, ValueError):
        return {}
    mine, theirs = _flat(sc.raw), _flat(base.raw)
    return {k: value_text(v) for k, v in mine.items() if theirs.get(k) != v}


def provenance(study: Study, command: str | None, jobs: int = 0,
               cluster: str | None = None) -> Provenance:
    """A fresh study.json: the study's spec with what made it."""
    ran: Ran = {"command": command if command is not None else " ".join(["python", *sys.argv]),
           "started": now(), "jobs": None if cluster else jobs, "cluster": cluster}
    installed = versions()
    return {"command": ran["command"],
            "scenario": {"source": study.base.source, "name": study.base.run.name,
                         "overrides": overrides_of(study.base),
                         "values": to_dict(study.base)},
            **study.spec(),
            "axis_values": {k: vs for k, vs in study.axes},
            "fixed_overrides": {k: value_text(v) for k, v in study.fixed.items()},
            "runs_total": len(study.points) * len(study.seeds),
            "run_steps": study.base.run.steps,
            "version": installed.get("auvhunt", "unknown"),
            "versions": installed, "host": socket.gethostname(),
            "git_commit": _git_commit(), "history": [ran],
            "started": ran["started"], "finished": None, "runs_done": None,
            "distinct_runs_done": None}


def _as_text(axes: JsonMap) -> dict[str, list[str]]:
    return {k: [value_text(v) for v in vs] if isinstance(vs, list) else [value_text(vs)]
            for k, vs in axes.items()}


def _same(key: str, old: object, new: object) -> bool:
    """Two specs' values of ``key``, the older possibly from an earlier
    version (axis values as text): equal once typed alike. More seeds than
    the folder's extend it."""
    if key == "seeds":
        return isinstance(old, list) and isinstance(new, list) and set(old) <= set(new)
    if key == "axes" and isinstance(old, dict) and isinstance(new, dict):
        # in order, axes and values alike: the order is the table's and the figures'
        return list(_as_text(old).items()) == list(_as_text(new).items())
    return bool(old == new)


def not_a_study(folder: Path) -> StudyError:
    """The error for a folder without a study's study.json and runs.csv,
    naming the run's record when it holds one instead."""
    record = folder / "record.msgpack"
    if record.is_file():
        return StudyError(f"{folder}: a run's folder, not a study's (no {PROVENANCE} and "
                          f"{TABLE}); plot its record: auvhunt plot {record}")
    return StudyError(f"{folder}: not a study folder (no {PROVENANCE} and {TABLE})")


def check_folder(study: Study, out: Path, resume: bool, force: bool
                 ) -> list[Row]:
    """Whether ``study`` may run into ``out``, reading only: a folder that
    holds a run (its metrics or record) and no study is refused unless
    ``force``; one that holds a study is refused unless ``force``, or ``resume`` of the same
    study (with the same seeds or more); a table that holds a run twice, or
    runs the study does not have, is refused whatever is asked but ``force``.
    The rows already in the table (none under ``force``)."""
    table, prov = out / TABLE, out / PROVENANCE
    if force:
        return []
    if not (table.exists() or prov.exists()):
        run = [f for f in ("metrics.json", "record.msgpack") if (out / f).is_file()]
        if run:  # a run's folder (beside a study, asked for with --force, it stays)
            raise StudyError(f"{out}: holds a run ({', '.join(run)}), not a study; give "
                             "another --out, or --force to write the study beside it")
        return []
    rows = read_table(table, study.keys) if table.exists() else []
    if not (resume or rows):  # a study that ran nothing (its scheduler never answered)
        return []
    if not resume:
        raise StudyError(f"{out}: already holds a study ({len(rows)} runs in {TABLE}); give "
                         "--resume to complete it or --force to start it again")
    old = json.loads(prov.read_text(encoding="utf-8")) if prov.exists() else {}
    for key, value in study.spec().items():
        if not _same(key, old.get(key), value):
            raise StudyError(f"--resume: {out} holds another study "
                             f"({_differs(key, old, study)})")
    keys = Counter(study.row_key(r, r[SEED]) for r in rows)
    twice = [k for k, n in keys.items() if n > 1]
    if twice:
        raise StudyError(f"--resume: {table} holds {len(twice)} run(s) twice (e.g. "
                         f"{', '.join(twice[0])}): two runs wrote into it at once; start "
                         "the study again with --force")
    known = {study.row_key(c, s) for c, _, s in study.tasks()}
    extra = [k for k in keys if k not in known]
    if extra:
        raise StudyError(f"--resume: {table} holds {len(extra)} run(s) that are not points "
                         f"of this study (e.g. {', '.join(extra[0])})")
    return rows


def _differs(key: str, old: JsonMap, study: Study) -> str:
    """How the folder's study differs from ``study`` in ``key`` of its spec:
    the scenario values that differ, each axis's values, or the seeds."""
    spec = study.spec()
    there, axes, seeds = old.get("scenario"), old.get("axes"), old.get("seeds")
    values = there.get("values") if isinstance(there, dict) else None
    if key == "scenario_digest" and isinstance(values, dict):
        changes = value_changes(values, to_dict(study.base))
        if changes:
            more = f" and {len(changes) - 3} more" if len(changes) > 3 else ""
            return "scenario: " + "; ".join(changes[:3]) + more
    if key == "axes" and isinstance(axes, dict):
        def shown(text: dict[str, list[str]]) -> str:
            return "; ".join(f"{k} = {', '.join(vs)}" for k, vs in text.items()) or "none"
        there_text = _as_text(axes)
        order = ("; the same axes and values in another order: give them in the order "
                 "of the study there" if {k: sorted(v) for k, v in there_text.items()}
                 == {k: sorted(v) for k, v in spec["axes"].items()} else "")
        return f"axes: {shown(there_text)} there, {shown(spec['axes'])} here{order}"
    tables = old.get(key)
    if key == "plugin_tables":
        mine = spec.get("plugin_tables", {})
        changes = value_changes(tables if isinstance(tables, dict) else {}, dict(mine))
        return "the plugins' tables: " + ("; ".join(changes[:3]) or "not recorded there")
    if key == "seeds" and isinstance(seeds, list):
        return (f"seeds {seed_text([x for x in seeds if isinstance(x, int)])} there, "
                f"{seed_text(spec['seeds'])} here: more seeds extend a study, other seeds "
                "are another")
    return f"{key}: {old.get(key)!r} there, {spec[key]!r} here"  # type: ignore[literal-required]


def prepare(study: Study, out: Path, resume: bool, force: bool, command: str | None,
            jobs: int, cluster: str | None) -> set[tuple[str, ...]]:
    """Check the folder (and, under ``force``, clear every output of a study
    in it), write its study.json (a resumed study keeps its history and adds
    this command); the keys of the runs already done."""
    rows = check_folder(study, out, resume, force)
    if force or not (resume or rows):  # under force, or a study that never ran a run
        for name in OUTPUTS:
            (out / name).unlink(missing_ok=True)
    fresh = provenance(study, command, jobs, cluster)
    path = out / PROVENANCE
    if resume and path.exists():
        old = json.loads(path.read_text(encoding="utf-8"))
        fresh["started"] = old.get("started", fresh["started"])
        before = old.get("history") or [{"command": old.get("command"),
                                          "started": old.get("started")}]
        fresh["history"] = before + fresh["history"]
    path.write_text(json.dumps(fresh, indent=2) + "\n", encoding="utf-8")
    return {study.row_key(r, r[SEED]) for r in rows}


def finish(out: Path, runs_done: int, distinct: int, cut: bool = False) -> None:
    """Stamp study.json with the end of this command, the rows done and the
    distinct runs behind them; ``cut``: the command was cut short (Ctrl-C, a
    failed run), so the study is not finished."""
    path = out / PROVENANCE
    prov = json.loads(path.read_text(encoding="utf-8"))
    stamp = now()
    prov.update(runs_done=runs_done, distinct_runs_done=distinct)
    if not cut:
        prov["finished"] = stamp
    prov["history"][-1]["finished"] = stamp
    if cut:
        prov["history"][-1]["cut_short"] = True
    path.write_text(json.dumps(prov, indent=2) + "\n", encoding="utf-8")
