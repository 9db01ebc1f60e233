"""What the command line's modules share: bad input, loading the scenario,
the lines that say what was written."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from auvhunt import api
from auvhunt.api import ArgumentError, Scenario

EXIT_OK, EXIT_FAIL, EXIT_INTEGRITY = 0, 1, 3


class BadInput(ArgumentError):
    """A command-line argument that is wrong (not a scenario key)."""


def wrote_line(out: Path, names: list[str]) -> str:
    """'wrote out/a, out/b': those of ``names`` that are there (a file or a folder/)."""
    return "wrote " + ", ".join(f"{out / n}" + "/" * (out / n).is_dir()
                                for n in names if (out / n).exists())


def load_scenario(args: argparse.Namespace) -> Scenario:
    """The scenario of ``--scenario``/SCENARIO with the ``--set`` overrides."""
    return api.load(args.scenario, args.overrides)


def positive(name: str, value: int) -> int:
    if value < 1:
        raise BadInput(f"{name}: must be at least 1, got {value}")
    return value


def jobs_arg(value: int) -> int:
    if value < 0:
        raise BadInput(f"--jobs: must be at least 0 (0: one per core), got {value}")
    return value


def unused_tables_note(sc: Scenario, overrides: list[str], controller: str) -> None:
    """A ``--set`` into the table of a controller, estimator or channel model
    the run does not use changes nothing: say so (the run's title names it)."""
    chosen = {"controller": controller, "estimation": sc.fleet.estimator,
              "channel": sc.channel.model}
    tables = {section: {k for k, v in sc.raw.get(section, {}).items() if isinstance(v, dict)}
              for section in chosen}
    for text in overrides:
        section, _, rest = text.partition("=")[0].strip().partition(".")
        name = rest.partition(".")[0]
        if section in chosen and name in tables[section] and name != chosen[section]:
            print(f"auvhunt: note: --set {text}: this run's {section} is "
                  f"{chosen[section]}, not {name}, so the value is not used", file=sys.stderr)


def lockstep_note(sc: Scenario) -> None:
    """The in-process runtime has no wall clock: say so when asked for one."""
    if sc.run.clock == "realtime":
        print("auvhunt: note: run.clock = \"realtime\" applies to `auvhunt launch`; "
              "this in-process run is lockstep", file=sys.stderr)
