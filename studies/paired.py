"""Paired comparisons: every variant of a method on the same seeds, each a study."""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from pathlib import Path

from auvhunt.scenarios.schema import Scenario
from auvhunt.studies.results import EpisodeMetrics
from auvhunt.studies.study import grouped, make_study, run_study


def folder_name(variant: str) -> str:
    """A variant's study folder: its name with every run of characters other
    than letters, digits, '.', '+' and '-' made one '_' ('apf, lossy' -> 'apf_lossy')."""
    return re.sub(r"[^A-Za-z0-9.+-]+", "_", variant).strip("_") or "_"


def paired(base: Scenario, variants: Mapping[str, tuple[str, Sequence[str]]],
           seeds: Sequence[int], jobs: int = 0, out: Path | None = None,
           resume: bool = False, progress: bool = False
           ) -> dict[str, list[EpisodeMetrics]]:
    """Every variant's metrics on the same seeds, in seed order: the runs of a
    paired comparison. A variant is a controller and the overrides it adds to
    ``base``; each is a study (``run_study``), in ``out/VARIANT`` when ``out``
    is given, so a comparison cut short resumes with ``resume``."""
    names = [folder_name(v) for v in variants]
    if len(set(names)) < len(names):
        raise ValueError(f"variants {list(variants)}: two share a folder name")
    studies = [make_study(base.replace(list(extra)), {}, [controller], list(seeds))
               for controller, extra in variants.values()]
    res: dict[str, list[EpisodeMetrics]] = {}
    for (name, (controller, _)), folder, study in zip(variants.items(), names, studies,
                                                      strict=True):
        rows = run_study(study, jobs, progress, None if out is None else out / folder, resume)
        ((_, _, results),) = grouped(study, rows, keys=[])
        res[name] = results[controller]
    return res
