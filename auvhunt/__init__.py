"""auvhunt: cooperative hunting by AUV swarms under weak underwater communication.

The public API (``auvhunt.api``)::

    import auvhunt as ah
    sc = ah.load("scenarios/paper_static.toml", {"fleet.count": 12})
    ep = ah.run(sc, seed=3)
    mc = ah.monte_carlo(sc, runs=100, controllers=["hap-iapf", "apf"])

The layers, each importing only those below it: ``auvhunt.cli`` and
``auvhunt.api`` (interfaces); ``auvhunt.studies`` (Monte Carlo, sweeps,
reproduction, metrics, plots); ``auvhunt.fleet`` (the distributed runtime)
over ``auvhunt.engine`` (the tick, the in-process runtime, the record); the
model, ``auvhunt.world``, ``auvhunt.agents`` and ``auvhunt.channel``; and
``auvhunt.scenarios`` and ``auvhunt.messages`` (the spec). Importing this
package loads only the scenario schema: the API and everything under it
(filterpy, Zenoh, matplotlib, Dask) come when first used.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from auvhunt.scenarios.schema import Scenario, ScenarioError

if TYPE_CHECKING:  # the names __getattr__ gives, for type checkers
    from auvhunt.api import *  # noqa: F403

__all__ = ["ArgumentError", "ControllerError", "RUN_FILES", "CutRecord", "Episode", "Fleet",
           "FleetError", "IntegrityWarning",
           "MonteCarlo", "OpenWarning", "Scenario", "ScenarioError", "Sweep", "animate", "certs",
           "check_run_out", "compare", "export", "keys_markdown", "launch", "load", "monte_carlo",
           "node", "parse_axes", "parse_override", "parse_seeds", "plot_record", "plot_study",
           "read_record", "reproduce", "revoke", "run", "status", "stop", "summary_line", "sweep",
           "write_keys", "CheckReport", "check_plugin", "list_plugins", "register_channel",
           "register_controller", "register_estimator", "unregister", "__version__"]
_API = frozenset(__all__) - {"Scenario", "ScenarioError", "__version__"}


def __getattr__(name: str) -> object:
    # The API and the version are looked up on first use: a node or a Monte
    # Carlo worker that imports auvhunt.engine does not carry them in its heap
    # (the cyclic collector walks every object it holds).
    if name in _API:
        from auvhunt import api

        return getattr(api, name)
    if name == "__version__":
        from importlib.metadata import PackageNotFoundError, version

        try:
            return version("auvhunt")
        except PackageNotFoundError:  # a tree that was never installed
            return "unknown"
    raise AttributeError(f"module 'auvhunt' has no attribute {name!r}")
