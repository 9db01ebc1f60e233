"""How a scenario key is declared and how a bad value is reported.

``spec`` declares a key: the field's annotation gives its type, ``spec`` its
default, unit, limits and documentation; ``ScenarioError`` is every loading
and validation failure, its message naming file, key and value.
"""

from __future__ import annotations

from dataclasses import field
from typing import Any


class ScenarioError(ValueError):
    """Bad scenario input; the message names file, key and value."""


def spec(default: Any, doc: str, unit: str = "-", lo: float | None = None,
         hi: float | None = None, choices: tuple[str, ...] | None = None,
         strict_lo: bool = False) -> Any:
    """Declare a schema field with its documentation and limits."""
    meta = {"doc": doc, "unit": unit, "lo": lo, "hi": hi, "choices": choices,
            "strict_lo": strict_lo}
    if isinstance(default, (list, dict)):
        def factory(d: Any = default) -> Any:
            return type(d)(d)
        return field(default_factory=factory, metadata=meta)
    return field(default=default, metadata=meta)


def _fail(source: str, key: str, msg: str) -> ScenarioError:
    return ScenarioError(f"{source}: {key}: {msg}")
