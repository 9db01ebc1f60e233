"""One in-process episode: load a scenario, run it, save what it made."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from auvhunt.api.base import ArgumentError, check_out_folder, with_seed, write_json
from auvhunt.engine.record import Record, as_read, holds_a_tick, read_header, record_header
from auvhunt.scenarios.schema import Overrides, Scenario
from auvhunt.scenarios.schema import load as _load

if TYPE_CHECKING:
    from auvhunt.studies.results import EpisodeMetrics


def load(path: str | Path, overrides: Overrides = ()) -> Scenario:
    """Read and validate a scenario file, with overrides as a dict of dotted
    keys and typed values (``{"fleet.count": 12}``)."""
    return _load(path, overrides)


@dataclass
class Episode:
    """One in-process episode: its scenario, record and metrics (a dict, as
    metrics.json holds them; its keys: ``studies.results.EpisodeMetrics``)."""

    scenario: Scenario
    record: Record
    metrics: EpisodeMetrics

    def __repr__(self) -> str:  # a line, not the record (megabytes in a notebook)
        sc, m = self.scenario, self.metrics
        return (f"Episode({sc.run.name!r}, {sc.fleet.controller!r}, seed {sc.run.seed}: "
                f"{len(self.record.ticks)} ticks, completed={m.get('completed')}, "
                f"safely={m.get('completed_safely')})")

    def save(self, out: str | Path, force: bool = False) -> list[Path]:
        """Write ``record.msgpack``, ``metrics.json`` and ``trajectory.png``
        into ``out``; return their paths. A folder that holds another run
        (another scenario, controller, seed or value) or a launched one is
        refused unless ``force`` (``check_run_out``)."""
        from auvhunt.studies.plots import trajectory_figure

        check_run_out(out, self.scenario, force)
        clear_run(out)  # another run's (under force), or this one's from before
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        paths = [out / "metrics.json", out / "record.msgpack", out / "trajectory.png"]
        self.record.write(paths[1])
        write_json(paths[0], self.metrics)
        trajectory_figure(self.record, paths[2], run_title(self.record, self.metrics,
                                                            launched=False))
        return paths


def shown_overrides(sc: Scenario) -> dict[str, str]:
    """What ``sc`` changes from its file, as a figure's title names it (the
    seed and controller are named apart); {} when nothing."""
    from auvhunt.studies.folder import overrides_of

    return {k: v for k, v in overrides_of(sc).items()
            if k not in ("run.seed", "fleet.controller")}


def _set_text(shown: dict[str, str]) -> str:
    return ("; --set " + ", ".join(f"{k}={v}" for k, v in shown.items())) if shown else ""


# what a run (metrics, record, figure) and a launch (also its scenario, nodes,
# telemetry, faults and logs) write into their folder: what --force replaces;
# a file named by the user there (an export, a bus recording) stays
RUN_FILES = ("metrics.json", "record.msgpack", "trajectory.png", "detail.png",
             "scenario.toml", "nodes.json", "telemetry.jsonl", "faults.json", "logs",
             "record.msgpack.part")  # (a recorder killed before its header was in)


def clear_run(out: str | Path) -> None:
    """Remove the files of the run in ``out`` (``RUN_FILES``), so that what
    is written next is not mixed with another run's."""
    import shutil

    for name in RUN_FILES:
        path = Path(out) / name
        if path.is_dir() and not path.is_symlink():
            shutil.rmtree(path)
        else:
            path.unlink(missing_ok=True)


# a launch sets the files of the run from before aside, not removes them,
# until its own record holds a tick: interrupted or failed before that, it
# leaves that run as it was, with its own node logs (why it ended) beside.
# Files move through ``.run-before.part``, whose files always belong back in
# the folder: a move cut short (a kill) is finished the next time.
ASIDE = ".run-before"
_MOVING = ASIDE + ".part"


def set_aside(out: str | Path) -> None:
    """Move the files of the run in ``out`` (``RUN_FILES`` but its node
    logs) into ``out/.run-before``, and remove its logs."""
    import os

    folder = Path(out)
    take_back(folder)  # a launch killed before its first tick left one there
    held = [name for name in RUN_FILES if name != "logs" and (folder / name).is_file()]
    if held:
        (folder / _MOVING).mkdir()
        for name in held:
            os.replace(folder / name, folder / _MOVING / name)
        os.replace(folder / _MOVING, folder / ASIDE)
    clear_run(folder)


def take_back(out: str | Path) -> bool:
    """The run ``set_aside`` in ``out`` put back in place of what a launch
    wrote since (its node logs kept) when the record there holds no tick
    (that launch ended before its first), else dropped; True when put back.
    The files put back keep their times."""
    import shutil

    folder, aside = Path(out), Path(out) / ASIDE
    _finish_moving(folder)
    if not aside.is_dir():
        return False
    back = not holds_a_tick(folder / "record.msgpack")
    if back:
        for name in RUN_FILES:
            if name != "logs" and (folder / name).is_file():
                (folder / name).unlink()
        aside.rename(folder / _MOVING)
        _finish_moving(folder)
    else:
        shutil.rmtree(aside)
    return back


def _finish_moving(folder: Path) -> None:
    """The files of ``.run-before.part`` back in ``folder`` (a move that was
    cut short, or one under way)."""
    import os

    moving = folder / _MOVING
    if moving.is_dir():
        for path in moving.iterdir():
            os.replace(path, folder / path.name)
        moving.rmdir()


def run_title(rec: Record, m: EpisodeMetrics | None, launched: bool,
              overrides: dict[str, str] | None = None) -> str:
    """The title of a run's figures, from its record and metrics: the run,
    '(launched)', what its scenario changes from its file (``overrides``,
    else the metrics' own), then how much the record holds when it is not
    the whole run (a file cut short; a launch's record without its footer)
    and the outcome (``m``; none when None)."""
    from auvhunt.studies.metrics import outcome_text

    h = rec.header
    if overrides is None:
        overrides = m.get("overrides", {}) if m is not None else {}
    head = (f"{h.get('name')}: {h.get('controller')}, seed {h.get('seed')}"
            + " (launched)" * launched + _set_text(overrides))
    notes = []
    if rec.cut:
        notes.append(f"file cut short: {len(rec.ticks)} ticks")
    elif launched and rec.footer is None:
        notes.append(f"partial: {len(rec.ticks) - 1} steps, no footer (the run did not "
                     "reach its end)")
    if m is not None:
        notes.append(outcome_text(m))
    return "\n".join([head, *notes])


def check_run_out(out: str | Path, sc: Scenario, force: bool = False,
                  launch: bool = False) -> bool:
    """Whether one episode of ``sc`` may be written into ``out``: not over
    another run's files, unless ``force`` (ArgumentError naming the run
    there and, for another scenario, the values that differ); True when
    ``force`` overrides a refusal: another run there (its files are then
    the caller's to remove, ``clear_run``) or a study (the run goes beside
    it). The same run written again is fine, and so is a
    launch (``launch``) over an in-process run of the same scenario; an
    in-process run over a launch is not: it would drop what only a launch
    records (its runtime, network and security metrics, the record's footer).
    A folder a launch on this host is writing into now is refused, ``force``
    or not; what a launch killed before its first tick set aside there is
    first put back (``take_back``). An ``out`` that is a file, or under one,
    is refused whatever is asked (``check_out_folder``)."""
    check_out_folder(out)
    _check_not_running(Path(out))
    take_back(out)  # what a launch killed before its first tick set aside
    try:
        _other_run(out, sc, launch)
    except ArgumentError:
        if not force:
            raise
        return True
    return False


def _check_not_running(folder: Path) -> None:
    """A folder a launch on this host writes into now is no one else's, force or not."""
    from auvhunt.fleet.runs import live_runs

    for run in live_runs():
        if Path(run["out"]) == folder.resolve():
            raise ArgumentError(f"{folder}: launch {run['run_id']} is writing into it now; "
                                f"give another --out, or end that one first (auvhunt stop "
                                f"{run['run_id']})")


def _other_run(out: str | Path, sc: Scenario, launch: bool) -> None:
    """ArgumentError if ``out`` holds what one episode of ``sc`` must not
    be written over (``check_run_out``)."""
    import json

    folder = Path(out)
    path = folder / "metrics.json"
    again = "give another --out, or --force to replace it"
    study = [f for f in ("runs.csv", "study.json") if (folder / f).is_file()]
    if study:
        raise ArgumentError(f"{out}: holds a study ({', '.join(study)}), not a run; give "
                            "another --out, or --force to write the run beside it")
    if not (path.is_file() or (folder / "record.msgpack").is_file()):
        return
    try:
        m = json.loads(path.read_text(encoding="utf-8"))
        held = (m["scenario"], m["controller"], m["seed"])
    except (OSError, ValueError, KeyError, TypeError):
        m, held = {}, ("?", "?", "?")
    head = read_header(folder / "record.msgpack")
    there = head.get("scenario") if head is not None else None
    if head is not None:  # the record's word over the metrics'
        held = (head.get("name", "?"), head.get("controller", "?"), head.get("seed", "?"))
    if held != (sc.run.name, sc.fleet.controller, sc.run.seed):
        raise ArgumentError(f"{out}: holds another run ({held[0]}, {held[1]}, seed {held[2]}); "
                            f"{again}")
    if isinstance(there, dict):
        from auvhunt.scenarios.generate import realise
        from auvhunt.studies.folder import value_changes

        # the record holds the world a run drew; a key of a later version is
        # not compared with a record that predates it
        here = as_read(record_header(realise(sc)))["scenario"]
        changes = value_changes(there, here, both=True)
        if changes:
            more = f" and {len(changes) - 3} more" if len(changes) > 3 else ""
            raise ArgumentError(f"{out}: holds another run of {held[0]} ({'; '.join(changes[:3])}"
                                f"{more}); {again}")
    # a launch's metrics say so; a launch killed before it wrote them left
    # its record and nodes.json (an in-process run writes its metrics)
    launched = (isinstance(m, dict) and "runtime" in m) or (
        not path.is_file() and (folder / "nodes.json").is_file()
        and holds_a_tick(folder / "record.msgpack"))
    if not launch and launched:
        raise ArgumentError(f"{out}: holds a launched run, whose runtime, network and "
                            f"footer an in-process run would drop; {again}")


def run(sc: Scenario, seed: int | None = None, controller: str | None = None) -> Episode:
    """One episode in this process (the lockstep clock, whatever ``run.clock``
    says), with ``run.seed`` and ``fleet.controller`` replaced when given."""
    from auvhunt.engine import run_episode
    from auvhunt.studies.metrics import run_metrics

    sc = with_seed(sc, seed, controller)
    result = run_episode(sc)
    return Episode(sc, result.record, run_metrics(sc, result, shown_overrides(sc)))


def summary_line(m: EpisodeMetrics) -> str:
    """One episode's metrics in one line, as the command line prints them."""
    from auvhunt.studies.metrics import outcome_text

    form, mo, path = m["formation"], m["min_obstacle_distance_m"], m["path_length_m"]
    whole = m["path_to_completion_m"]
    nan = float("nan")
    radius, spread, gap = (nan, nan, nan) if form is None else (
        form["radius_mean_m"], form["radius_std_m"], form["max_gap_deg"])
    # path_length_m is Table 4's: over the steps of metrics.path_window only
    return (f"{m['scenario']} / {m['controller']} / seed {m['seed']}: {outcome_text(m)}; "
            f"window path {'-' if path is None else f'{path:.1f} m'}"
            + ("" if whole is None else f", to capture {whole:.1f} m") + "; "
            f"deflections {m['heading_deflections']:.2f}; "
            f"min obstacle distance {'-' if mo is None else f'{mo:.2f} m'}; "
            f"ring radius {radius:.2f} +- {spread:.2f} m, max gap {gap:.0f} deg")
