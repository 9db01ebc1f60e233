"""Shared fixtures: the bundled scenarios and small helpers."""

from __future__ import annotations

import os
import subprocess
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING

import pytest

from auvhunt.scenarios.schema import Scenario, load

if TYPE_CHECKING:  # tests/lan.py imports this module
    from tests.lan import Lan

ROOT = Path(__file__).resolve().parents[1]
STATIC = ROOT / "scenarios" / "paper_static.toml"
DYNAMIC = ROOT / "scenarios" / "paper_dynamic.toml"
# Overrides that keep a paper run going for 400 steps whatever its completion:
# for tests that break something "at tick 30" of a live fleet. At 200+ ticks/s
# the paper's 80-tick run can end before a fault that follows the record
# (which lags the world by a few ticks) lands.
LONG_RUN = ("run.steps=400", "run.settle_steps=400")


def set_args(overrides: tuple[str, ...] | list[str]) -> list[str]:
    """Scenario overrides as command-line arguments: --set KEY=VALUE ..."""
    return [a for o in overrides for a in ("--set", o)]


@pytest.fixture
def lan() -> Iterator[Lan]:
    """Hosts as network namespaces (tests/lan.py), removed afterwards."""
    from tests.lan import HOSTS, make_lan

    yield from make_lan(HOSTS)


@pytest.fixture
def static() -> Scenario:
    return load(STATIC)


@pytest.fixture
def dynamic() -> Scenario:
    return load(DYNAMIC)


def write(tmp_path: Path, text: str, name: str = "s.toml") -> Path:
    p = tmp_path / name
    p.write_text(text, encoding="utf-8")
    return p


@pytest.fixture(scope="session", autouse=True)
def _font_cache() -> None:
    """matplotlib builds its font cache on a fresh home with ``fc-list``, a
    process: before any test's guard, not inside the first test that draws."""
    import matplotlib.font_manager  # noqa: F401


@pytest.fixture(autouse=True)
def _processes_need_the_marker(request: pytest.FixtureRequest,
                               monkeypatch: pytest.MonkeyPatch) -> None:
    """A test that starts an OS process (subprocess, fork, a worker pool)
    must carry the ``process`` marker, so ``-m 'not process'`` means it."""
    if request.node.get_closest_marker("process"):
        return

    def refuse(*_args: object, **_kwargs: object) -> None:
        raise AssertionError(f"{request.node.nodeid} starts a process: mark it "
                             "@pytest.mark.process")

    monkeypatch.setattr(subprocess.Popen, "_execute_child", refuse)
    monkeypatch.setattr(os, "fork", refuse)
