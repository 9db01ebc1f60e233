"""What every part of the API shares: its errors and its argument checks."""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

from auvhunt.scenarios.registry import REGISTRY, unknown_text
from auvhunt.scenarios.schema import Scenario


class ArgumentError(ValueError):
    """A bad argument to an API call or a command (not a scenario value)."""


class FleetError(RuntimeError):
    """A launched fleet did not run to the end; the message says which node
    failed and why, and where the record so far and the logs are."""


def with_seed(sc: Scenario, seed: int | None, controller: str | None) -> Scenario:
    """``sc`` with this seed and controller (None: its own); a bad value is a
    ScenarioError that names it as its flag (docs/api.md)."""
    changes: dict[str, int | str] = {}
    if seed is not None:
        changes["run.seed"] = seed
    if controller is not None:
        changes["fleet.controller"] = controller
    said = {"run.seed": f"--seed {seed}", "fleet.controller": f"--controller {controller}"}
    return sc.replace(changes, said) if changes else sc


def file_in_the_way(path: Path) -> Path | None:
    """The file that keeps ``path`` from being a folder: ``path`` itself, or
    the nearest path above it that is there and not a folder; None when
    there is none (the folders are there, or can be made)."""
    for p in (path, *path.parents):
        if p.is_dir():
            return None
        if p.exists():
            return p
    return None


def check_out_folder(out: str | Path) -> None:
    """ArgumentError when ``out`` cannot be the folder a command writes into:
    it, or a path above it, is a file."""
    found = file_in_the_way(Path(out))
    if found is not None:
        which = "" if found == Path(out) else f"{found} "
        raise ArgumentError(f"{out}: {which}is a file, not a folder; give a folder for --out")


def write_json(path: Path, obj: object) -> None:
    """``obj`` (a JSON value: a dict, list, number, string) as indented JSON,
    whole or not at all to a reader (``write_text_atomic``)."""
    from auvhunt.engine.files import write_text_atomic

    write_text_atomic(path, json.dumps(obj, indent=2) + "\n")


def check_controllers(sc: Scenario, controllers: Sequence[str]) -> list[str]:
    if isinstance(controllers, str):
        raise ArgumentError(f"--controllers {controllers!r}: expected a list of names")
    names = list(controllers)
    if not names:
        raise ArgumentError("--controllers: empty list")
    for c in names:
        if REGISTRY.find("controller", c) is None:
            choices = REGISTRY.names("controller")
            why = unknown_text("controller", c, choices)
            raise ArgumentError(f"--controllers: {why}")
    if len(set(names)) < len(names):
        raise ArgumentError(f"--controllers: {', '.join(names)} names one twice")
    return names


def check_cluster(cluster: str | None, chunk: int) -> None:
    if cluster is not None and not (isinstance(cluster, str) and "://" in cluster):
        raise ArgumentError(f"--cluster {cluster!r}: expected a scheduler address such as "
                            "tcp://HOST:8786")
    if isinstance(chunk, bool) or not isinstance(chunk, int) or chunk < 1:
        raise ArgumentError(f"--chunk: must be an integer of at least 1, got {chunk!r}")


def check_counts(runs: int, jobs: int) -> None:
    if isinstance(runs, bool) or not isinstance(runs, int) or runs < 1:
        raise ArgumentError(f"--runs: must be an integer of at least 1, got {runs!r}")
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 0:
        raise ArgumentError(f"--jobs: must be an integer of at least 0 (0: one per core), "
                            f"got {jobs!r}")


def study_seeds(sc: Scenario, runs: int, seeds: Sequence[int] | str | None) -> list[int]:
    """A study's seeds: ``seeds`` (a list, or text such as '0-99' or '1,5,9'),
    or run.seed .. run.seed + runs - 1."""
    if seeds is None:
        return list(range(sc.run.seed, sc.run.seed + runs))
    if isinstance(seeds, str):
        from auvhunt.studies.study import StudyError, parse_seeds

        try:
            return parse_seeds(seeds)
        except StudyError as exc:
            raise ArgumentError(str(exc)) from None
    seeds = list(seeds)
    if any(isinstance(x, bool) or not isinstance(x, int) or x < 0 for x in seeds):
        raise ArgumentError(f"--seeds: expected integers of at least 0, got {seeds!r}")
    if len(set(seeds)) < len(seeds):
        raise ArgumentError("--seeds: a seed is given twice")
    return seeds
