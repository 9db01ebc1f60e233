"""The study commands: ``montecarlo``, ``sweep``, ``reproduce``, ``compare``."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TypedDict

from auvhunt import api
from auvhunt.api import CONTROLLERS, parse_override
from auvhunt.cli.common import (
    EXIT_FAIL,
    EXIT_OK,
    BadInput,
    jobs_arg,
    load_scenario,
    lockstep_note,
    positive,
    wrote_line,
)


class StudyArgs(TypedDict):
    """The arguments montecarlo and sweep share, as ``api.monte_carlo`` and
    ``api.sweep`` take them."""

    runs: int | None
    seeds: list[int] | None
    jobs: int
    fixed: dict[str, api.Value]
    resume: bool
    force: bool
    progress: bool
    cluster: str | None
    chunk: int
    command: str


def _study_args(args: argparse.Namespace) -> StudyArgs:
    """What montecarlo and sweep share: seeds, the fixed overrides, the folder."""
    if args.resume and args.force:
        raise BadInput("--resume and --force: give one")
    if args.seeds is not None and args.runs is not None:
        raise BadInput(f"--runs {args.runs} and --seeds {args.seeds!r}: give one (the "
                       "seeds say how many runs)")
    runs = None if args.runs is None else positive("--runs", args.runs)
    seeds = None if args.seeds is None else api.parse_seeds(args.seeds)
    fixed = {".".join(path): value for path, value in map(parse_override, args.overrides)}
    return {"runs": runs, "seeds": seeds, "jobs": jobs_arg(args.jobs), "fixed": fixed,
            "resume": args.resume, "force": args.force, "progress": args.progress,
            "cluster": args.cluster, "chunk": positive("--chunk", args.chunk),
            "command": " ".join(["auvhunt", *sys.argv[1:]])}


def _ran(made: int, total: int, wall_s: float | None = None, where: str = "",
         ran: int | None = None) -> str:
    """'ran 15 run(s) for 20 rows ...': the runs of this call, and the rows
    when points that are the same runs share them."""
    took = f" in {wall_s:.2f} s" if wall_s is not None else ""
    on = f" on {where}" if where else ""
    ran = made if ran is None else ran
    rows = f" for {made} rows (points that are the same runs share them)" if ran < made else ""
    return (f"ran {ran} run(s){rows}{took}{on}"
            + (f"; {total - made} were in the table already" if total > made else ""))


def _controllers(text: str) -> list[str]:
    """``--controllers a,b``: the names (the API checks them)."""
    names = [c.strip() for c in text.split(",")]
    if any(not c for c in names):
        raise BadInput(f"--controllers {text!r}: an empty name (a stray comma?)")
    return names


def cmd_montecarlo(args: argparse.Namespace) -> int:
    kw = _study_args(args)
    sc = load_scenario(args)
    if args.controllers is not None:
        controllers: list[str] | None = _controllers(args.controllers)
    elif "fleet.controller" in kw["fixed"]:
        controllers = None  # --set fleet.controller=X: that one
    else:  # the paper's three, and the scenario's own beside them (a plugin)
        controllers = list(dict.fromkeys([*CONTROLLERS, sc.fleet.controller]))
    if "run.clock" not in kw["fixed"]:  # given with --set it is an error, below
        lockstep_note(sc)
    out = Path(args.out or f"out/{sc.run.name}/montecarlo")
    try:
        mc = api.monte_carlo(sc, controllers=controllers, out=out, **kw)
    except KeyboardInterrupt:
        return _interrupted(out)
    except api.ControllerError as exc:
        return _failed(out, exc)
    print(mc.markdown())
    where = (f"the cluster at {args.cluster}" if args.cluster
             else f"{mc.summary['jobs']} process(es)")
    print(_ran(mc.made, len(mc.rows), mc.summary["wall_time_s"], where))
    print(wrote_line(out, ["runs.csv", "runs.parquet", "study.json", "summary.json", "summary.md",
                       "summary.png"]))
    return EXIT_OK


def _interrupted(out: Path) -> int:
    table, n = api.finished_runs(out)
    print(f"auvhunt: interrupted; {n} finished run(s) in {table}; the same command with "
          "--resume completes the study", file=sys.stderr)
    return 130


def _failed(out: Path, exc: Exception) -> int:
    """A controller failed in a run: what, and the runs kept."""
    table, n = api.finished_runs(out)
    print(f"auvhunt: error: {exc}; {n} finished run(s) kept in {table}; once the controller "
          "is mended, the same command with --resume completes the study", file=sys.stderr)
    return EXIT_FAIL


def cmd_sweep(args: argparse.Namespace) -> int:
    axes = api.parse_axes(args.vary)
    controllers = _controllers(args.controllers) if args.controllers is not None else None
    kw = _study_args(args)
    sc = load_scenario(args)  # the base scenario; every point is checked before any runs
    if "run.clock" not in kw["fixed"]:  # given with --set it is an error, below
        lockstep_note(sc)
    out = Path(args.out or f"out/{sc.run.name}/sweep")
    try:
        sw = api.sweep(sc, axes, controllers=controllers, out=out, **kw)
    except KeyboardInterrupt:
        return _interrupted(out)
    except api.ControllerError as exc:
        return _failed(out, exc)
    print((out / "sweep.md").read_text(encoding="utf-8"))
    print(_ran(sw.made, len(sw.rows), ran=sw.ran))
    print(wrote_line(out, ["runs.csv", "runs.parquet", "study.json", "sweep.json", "sweep.md",
                       "sweep.png", "sweep_heatmap.png"]) + f" ({len(sw.points)} points)")
    return EXIT_OK


def cmd_reproduce(args: argparse.Namespace) -> int:
    if args.resume and args.force:
        raise BadInput("--resume and --force: give one")
    index = api.reproduce(args.out or "out/reproduce", positive("--runs", args.runs),
                          jobs_arg(args.jobs), args.progress, args.resume, args.force,
                          " ".join(["auvhunt", *sys.argv[1:]]))
    print(f"wrote {index}")
    return EXIT_OK


def cmd_compare(args: argparse.Namespace) -> int:
    rows, paths = api.compare(args.study, args.axis, args.base, out=args.out)
    print(paths[1].read_text(encoding="utf-8"))
    print(f"wrote {', '.join(map(str, paths))} ({len(rows)} comparison{'s' * (len(rows) != 1)})")
    return EXIT_OK
