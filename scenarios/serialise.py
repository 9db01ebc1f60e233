"""A scenario as a TOML-shaped dict (``to_dict``, the inverse of
``from_dict``) and its digest."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any

from auvhunt.scenarios.config import _META, _TOML_NAMES, Scenario
from auvhunt.scenarios.fields import PluginTables


def digest(sc: Scenario) -> str:
    """A short digest of every value of a scenario (file, overrides and seed
    together; not the file's path): equal for equal scenarios, on any host."""
    import hashlib

    import msgpack

    return hashlib.sha256(msgpack.packb(to_dict(sc))).hexdigest()[:16]


def to_dict(sc: Scenario) -> dict:
    """The scenario as a TOML-shaped dict (round-trips through from_dict): a
    tuple as a list, and a None (a plugin's ``X | None`` field left at its
    default; TOML has no null) left out, so that the default comes back."""
    def conv(obj: Any) -> Any:
        if dataclasses.is_dataclass(obj):
            out = {_TOML_NAMES.get(f.name, f.name): conv(v)
                   for f in dataclasses.fields(obj)
                   if f.name not in _META and (v := getattr(obj, f.name)) is not None}
            if isinstance(obj, PluginTables):  # [controller.NAME] and the like
                out.update((name, conv(cfg)) for name, cfg in obj.plugins.items())
            return out
        if isinstance(obj, (list, tuple)):
            return [conv(v) for v in obj]
        return obj
    return conv(sc)


def _deepcopy(obj: Any) -> Any:
    if isinstance(obj, Mapping):
        return {k: _deepcopy(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_deepcopy(v) for v in obj]
    return obj
