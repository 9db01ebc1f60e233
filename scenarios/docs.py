"""The table of every scenario key, with unit, default and meaning, for
docs/scenarios.md (``auvhunt keys``)."""

from __future__ import annotations

import dataclasses
from typing import Any

from auvhunt.scenarios.checks import _type_hints, toml_text
from auvhunt.scenarios.config import _META, _TOML_NAMES, Scenario
from auvhunt.scenarios.registry import KINDS, REGISTRY, SECTIONS


def describe(plugins: bool = False) -> list[tuple[str, str, str, str]]:
    """(key, unit, default, doc) for every key, for docs/scenarios.md; with
    ``plugins``, also the keys of every registered or installed plugin."""
    rows: list[tuple[str, str, str, str]] = []

    def walk(cls: Any, prefix: str, origin: str = "") -> None:
        hints = _type_hints(cls)
        for f in dataclasses.fields(cls):
            if f.name in _META:
                continue
            key = prefix + _TOML_NAMES.get(f.name, f.name)
            typ = hints[f.name]
            if dataclasses.is_dataclass(typ):
                walk(typ, key + ".", origin)
            elif getattr(typ, "__origin__", None) is list and dataclasses.is_dataclass(
                    typ.__args__[0]):
                walk(typ.__args__[0], f"{key}[].", origin)
            else:
                default = (f.default_factory() if f.default_factory is not dataclasses.MISSING
                           else f.default)
                rows.append((key, f.metadata.get("unit", "-"), _fmt_default(default),
                             origin + f.metadata.get("doc", "")))
    walk(Scenario, "")
    for kind in KINDS if plugins else ():
        for p in REGISTRY.plugins(kind):
            if p.config is not None:
                walk(p.config, f"{SECTIONS[kind]}.{p.name}.",
                     f"({p.package or 'registered'} {kind} {p.name!r}) ")
    return rows


def _fmt_default(v: Any) -> str:
    """A default as TOML spells it; None (a plugin's ``X | None``) as none."""
    return "none" if v is None else toml_text(v)


def keys_markdown(plugins: bool = False) -> str:
    """The table of every key for docs/scenarios.md (``auvhunt keys``); with
    ``plugins``, the installed and registered plugins' keys too."""
    lines = ["| key | unit | default | meaning |", "|---|---|---|---|"]
    for key, unit, default, doc in describe(plugins):
        lines.append(f"| `{key}` | {unit} | `{default}` | {doc} |")
    return "\n".join(lines)
