"""Checks for a plugin author's own tests (``pytest``): the conformance check
of ``auvhunt check`` as assertions.

::

    from auvhunt.testing import check_controller

    def test_pursuit_conforms():
        check_controller("pursuit")
"""

from __future__ import annotations

from pathlib import Path

from auvhunt.api.plugins import CheckReport, check
from auvhunt.scenarios.schema import Scenario


def check_plugin(kind: str, name: str, scenario: str | Path | Scenario | None = None,
                 launch: bool = True) -> CheckReport:
    """Run the conformance check; AssertionError with every item's line if
    one fails, the report otherwise."""
    report = check(kind, name, scenario, launch=launch)
    assert report.ok, report.text()
    return report


def check_controller(name: str, scenario: str | Path | Scenario | None = None,
                     launch: bool = True) -> CheckReport:
    """``check_plugin`` for a controller."""
    return check_plugin("controller", name, scenario, launch)


def check_estimator(name: str, scenario: str | Path | Scenario | None = None,
                    launch: bool = True) -> CheckReport:
    """``check_plugin`` for an estimator."""
    return check_plugin("estimator", name, scenario, launch)


def check_channel(name: str, scenario: str | Path | Scenario | None = None,
                  launch: bool = True) -> CheckReport:
    """``check_plugin`` for a channel model."""
    return check_plugin("channel", name, scenario, launch)
