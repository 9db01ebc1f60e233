"""Overrides of scenario keys: ``KEY=VALUE`` strings (``--set``) or dotted
keys with typed values, applied to the TOML-shaped dict before it is built."""

from __future__ import annotations

import tomllib
from collections.abc import Mapping, Sequence
from typing import Any

from auvhunt.scenarios.fields import ScenarioError
from auvhunt.scenarios.serialise import _deepcopy


def parse_override(text: str) -> tuple[list[str], Any]:
    """Parse ``KEY=VALUE`` with a TOML value (bare words are strings)."""
    if "=" not in text:
        raise ScenarioError(f"--set {text}: expected KEY=VALUE")
    key, raw = text.split("=", 1)
    key = key.strip()
    if not key:
        raise ScenarioError(f"--set {text}: empty key")
    if "[" in key:  # obstacles[0].radius_m: no key of a list's item
        head = key.split("[", 1)[0]
        raise ScenarioError(f"--set {text}: {key}: an item of a list is not set by its index; "
                            f"give the whole list (--set '{head}=[{{...}}, ...]') or edit the "
                            "file")
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw.strip()
    return key.split("."), value


def _apply(data: dict, path: list[str], value: Any, what: str) -> None:
    node = data
    for part in path[:-1]:
        node = node.setdefault(part, {})
        if not isinstance(node, dict):
            raise ScenarioError(f"{what}: {part} is not a table")
    old = node.get(path[-1])
    if isinstance(value, Mapping) and isinstance(old, dict):  # a table merges key by key
        for k, v in value.items():
            _apply(old, [str(k)], v, what)
    else:
        node[path[-1]] = _deepcopy(value)


Overrides = Mapping[str, Any] | Sequence[str]


def _changes(overrides: Overrides, said: Mapping[str, str] | None = None
             ) -> list[tuple[list[str], Any, str]]:
    """(key path, value, how to name it in an error) of each override: a
    dotted key's as ``said`` names it (the flag that gave it, ``--seed 3``),
    or as an override."""
    if isinstance(overrides, Mapping):
        out = []
        for key, value in overrides.items():
            if not isinstance(key, str) or not key.strip() or "" in key.split("."):
                raise ScenarioError(f"override {key!r}: expected a dotted key such as "
                                    "'fleet.count'")
            out.append((key.strip().split("."), value,
                        (said or {}).get(key, f"override {key} = {value!r}")))
        return out
    if isinstance(overrides, str):
        raise ScenarioError(f"overrides {overrides!r}: expected a dict of dotted keys "
                            "or a list of KEY=VALUE strings")
    return [(*parse_override(text), f"--set {text}") for text in overrides]
