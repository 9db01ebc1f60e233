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
package loads only the schema and the record format: the rest (numerics,
filterpy, Zenoh, matplotlib) comes when first used.
"""

from importlib.metadata import PackageNotFoundError, version

from auvhunt.api import (
    ArgumentError,
    Episode,
    Fleet,
    FleetError,
    MonteCarlo,
    Sweep,
    launch,
    load,
    monte_carlo,
    run,
    sweep,
)
from auvhunt.scenarios.schema import Scenario, ScenarioError

try:
    __version__ = version("auvhunt")
except PackageNotFoundError:  # run from a tree that was never installed
    __version__ = "unknown"

__all__ = ["ArgumentError", "Episode", "Fleet", "FleetError", "MonteCarlo", "Scenario",
           "ScenarioError", "Sweep", "__version__", "launch", "load", "monte_carlo", "run",
           "sweep"]
