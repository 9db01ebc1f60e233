"""The seeds a research table is reported on: 2000-2099 unless told, seeds
nothing of the project was chosen on (the presets' gains were chosen on
seeds 0-299, docs/paper-notes.md, open point 12)."""

from __future__ import annotations

import argparse

from auvhunt.studies.study import StudyError, parse_seeds

DEFAULT = "2000-2099"


def add_seeds(ap: argparse.ArgumentParser) -> None:
    """``--seeds`` (and the old ``--runs``, refused by name in ``seeds_of``)."""
    ap.add_argument("--seeds", default=DEFAULT, help=f"e.g. {DEFAULT}, 0-99 or 1,5,9")
    ap.add_argument("--runs", help=argparse.SUPPRESS)


def seeds_of(ap: argparse.ArgumentParser, args: argparse.Namespace) -> list[int]:
    """The seeds ``--seeds`` gives; a usage error (exit 2) naming the option
    for a bad list or for ``--runs``."""
    if args.runs is not None:
        ap.error(f"--runs {args.runs}: give the seeds instead, e.g. --seeds {DEFAULT} (the "
                 "default: 100 seeds the gains were not chosen on)")
    try:
        return parse_seeds(args.seeds)
    except StudyError as e:
        ap.error(str(e))
