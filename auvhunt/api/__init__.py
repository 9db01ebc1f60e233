"""The public Python API; the ``auvhunt`` command line is a thin layer over it.

::

    import auvhunt as ah
    sc = ah.load("scenarios/paper_static.toml", {"fleet.count": 12})
    sc2 = sc.replace({"channel.loss_probability": 0.3})
    ep = ah.run(sc2, seed=3)                      # .metrics, .record
    mc = ah.monte_carlo(sc2, runs=100, controllers=["hap-iapf", "apf"], progress=False)
    sw = ah.sweep(sc, vary={"channel.loss_probability": [0, 0.3]}, runs=50)
    fl = ah.launch(sc2, seed=3, out="out/fleet")  # the real multi-process fleet

Bad scenario values raise ``ScenarioError`` and bad arguments
``ArgumentError``, both ``ValueError`` with a one-line message. Nothing is
written to disk unless a call is given ``out`` (``launch`` always needs a
folder: its nodes write their record and logs there).
"""

from auvhunt.agents.brain import ControllerError
from auvhunt.api.base import ArgumentError, FleetError
from auvhunt.api.episodes import RUN_FILES, Episode, check_run_out, load, run, summary_line
from auvhunt.api.files import (
    CutRecord,
    animate,
    export,
    keys_markdown,
    plot_record,
    plot_study,
    read_record,
    write_keys,
)
from auvhunt.api.fleet import Fleet, IntegrityWarning, certs, launch, revoke, status, stop
from auvhunt.api.nodes import OpenWarning, node, zenoh_args
from auvhunt.api.plugins import (
    CheckReport,
    list_plugins,
    refused_plugins,
    register_channel,
    register_controller,
    register_estimator,
    unregister,
)
from auvhunt.api.plugins import check as check_plugin
from auvhunt.api.studies import (
    MonteCarlo,
    Sweep,
    compare,
    finished_runs,
    monte_carlo,
    parse_axes,
    parse_seeds,
    reproduce,
    sweep,
)
from auvhunt.messages import Value
from auvhunt.scenarios.schema import CONTROLLERS, Scenario, ScenarioError, parse_override

__all__ = ["ArgumentError", "CONTROLLERS", "RUN_FILES", "CheckReport", "ControllerError",
           "check_plugin",
           "list_plugins", "refused_plugins", "register_channel", "register_controller",
           "register_estimator", "unregister",
           "CutRecord", "Episode", "Fleet", "FleetError", "IntegrityWarning",
           "MonteCarlo", "OpenWarning", "Scenario", "ScenarioError", "Sweep", "Value", "animate",
           "certs",
           "revoke",
           "check_run_out", "compare", "export", "finished_runs", "keys_markdown", "launch",
           "load", "monte_carlo", "node", "parse_axes", "parse_override", "parse_seeds",
           "plot_record", "plot_study", "read_record", "reproduce", "run", "summary_line", "sweep",
           "write_keys", "zenoh_args", "status", "stop"]
