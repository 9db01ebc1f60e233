"""How a scenario key is declared and how a bad value is reported.

``spec`` declares a key: the field's annotation gives its type, ``spec`` its
default, unit, limits and documentation; ``ScenarioError`` is every loading
and validation failure, its message naming file, key and value.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import field, fields
from typing import Any, ClassVar

from auvhunt.scenarios.registry import REGISTRY, PluginError


class ScenarioError(ValueError):
    """Bad scenario input; the message names file, key and value. ``keys``:
    the other keys a cross-field check read that the message may not name
    (an override of one of them is named with the error)."""

    def __init__(self, message: str, keys: Sequence[str] = ()) -> None:
        super().__init__(message)
        self.keys = tuple(keys)


def spec(default: Any, doc: str, unit: str = "-", lo: float | None = None,
         hi: float | None = None, choices: tuple[str, ...] | None = None,
         strict_lo: bool = False, plugin: str | None = None) -> Any:
    """Declare a schema field with its documentation and limits; ``plugin``
    (a kind of scenarios/registry.py) makes its value a registered name."""
    meta = {"doc": doc, "unit": unit, "lo": lo, "hi": hi, "choices": choices,
            "strict_lo": strict_lo, "plugin": plugin}
    if isinstance(default, (list, dict)):
        def factory(d: Any = default) -> Any:
            return type(d)(d)
        return field(default_factory=factory, metadata=meta)
    return field(default=default, metadata=meta)


def _fail(source: str, key: str, msg: str, keys: Sequence[str] = ()) -> ScenarioError:
    return ScenarioError(f"{source}: {key}: {msg}", keys)


def plugin_tables() -> Any:
    """The ``plugins`` field of a section that holds plugin tables: the
    config of each plugin whose table ``[SECTION.NAME]`` the scenario has (or
    that it chose), by name; not a key itself."""
    return field(default_factory=dict, compare=True)


class PluginTables:
    """A section that holds plugins' tables beside its own keys
    (``[controller.NAME]``, ``[estimation.NAME]``, ``[channel.NAME]``)."""

    plugin_kind: ClassVar[str]
    plugins: dict[str, object]

    def table(self, name: str) -> Any:
        """The config of the plugin ``name`` (its defaults if the scenario has
        no table for it); a built-in's own table by its TOML name."""
        py = name.replace("-", "_")
        if py in {f.name for f in fields(self)} and py != "plugins":  # type: ignore[arg-type]
            return getattr(self, py)
        if name in self.plugins:
            return self.plugins[name]
        plugin = REGISTRY.get(self.plugin_kind, name)
        if plugin.config is None:
            raise PluginError(f"the {self.plugin_kind} {name!r} has no keys")
        return plugin.config()
