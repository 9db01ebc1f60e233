"""Shared fixtures: the bundled scenarios and small helpers."""

from __future__ import annotations

from pathlib import Path

import pytest

from scenarios.schema import Scenario, load

ROOT = Path(__file__).resolve().parents[1]
STATIC = ROOT / "scenarios" / "paper_static.toml"
DYNAMIC = ROOT / "scenarios" / "paper_dynamic.toml"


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
