"""The result types (studies/results.py, engine/record.py, messages/values.py)
are the shapes the code writes: every key declared, none missing, none
extra, values of the declared types, in the declared order. A TypedDict is
not checked at run time, so this is what keeps the declarations true."""

from __future__ import annotations

import sys
import types
import typing
from typing import Union, get_args, get_origin, get_type_hints, is_typeddict

import auvhunt as ah
from auvhunt.engine.record import Footer, RecordHeader, footer_of
from auvhunt.messages import End, Event, Json, Stats
from auvhunt.scenarios.schema import load
from auvhunt.studies.metrics import fleet_metrics
from auvhunt.studies.montecarlo import summarise, summary
from auvhunt.studies.results import (
    ControllerSummary,
    EpisodeMetrics,
    FleetMetrics,
    Summary,
    SweepPoint,
)
from tests.conftest import ROOT, STATIC

ACOUSTIC = ROOT / "scenarios" / "acoustic_static.toml"


def problems(value: object, tp: object, where: str = "") -> list[str]:
    """Where ``value`` is not of type ``tp`` (TypedDicts, unions, lists,
    dicts and scalars, as the result types use them)."""
    if isinstance(tp, (str, typing.ForwardRef)):  # inside Json, Json itself
        assert getattr(tp, "__forward_arg__", tp) == "Json", tp
        tp = Json
    if is_typeddict(tp):
        assert isinstance(tp, type)
        if not isinstance(value, dict):
            return [f"{where}: {value!r} is not a map"]
        module = vars(sys.modules[tp.__module__])
        hints = get_type_hints(tp, {**module, "Json": Json})  # Json names itself
        out = [f"{where}: missing {k}" for k in sorted(tp.__required_keys__ - set(value))]
        out += [f"{where}: unknown {k}" for k in value if k not in hints]
        declared = [k for k in hints if k in value]
        if [k for k in value if k in hints] != declared:
            out.append(f"{where}: keys {list(value)} not in the declared order {declared}")
        for k in declared:
            out += problems(value[k], hints[k], f"{where}.{k}")
        return out
    origin = get_origin(tp)
    if origin in (Union, types.UnionType):
        tries = [problems(value, a, where) for a in get_args(tp)]
        return [] if any(not t for t in tries) else min(tries, key=len)
    if origin is list:
        if not isinstance(value, list):
            return [f"{where}: {value!r} is not a list"]
        (item,) = get_args(tp)
        return [p for i, v in enumerate(value) for p in problems(v, item, f"{where}[{i}]")]
    if origin is dict:
        if not isinstance(value, dict):
            return [f"{where}: {value!r} is not a map"]
        _, item = get_args(tp)
        return [p for k, v in value.items() for p in problems(v, item, f"{where}.{k}")]
    if origin is typing.Literal:
        return [] if value in get_args(tp) else [f"{where}: {value!r} not in {get_args(tp)}"]
    if tp is type(None):
        return [] if value is None else [f"{where}: {value!r} is not None"]
    assert isinstance(tp, type), (where, tp)
    ok = isinstance(value, tp) and not (tp is int and isinstance(value, bool))
    if tp is float:
        ok = isinstance(value, (int, float)) and not isinstance(value, bool)
    return [] if ok else [f"{where}: {value!r} is not {tp.__name__}"]


def test_an_episodes_metrics_are_an_episode_metrics() -> None:
    """Acoustic (losses, latency, a kill) and the paper's world (completion,
    a formation, Table 4's summary beside it)."""
    kill = {"faults": [{"kind": "kill", "node": "agent 3", "at_tick": 5}], "run.steps": 20,
            "fleet.estimator": "last"}
    kinds = set()
    for ep in (ah.run(load(ACOUSTIC, kill)), ah.run(load(STATIC), controller="oapf")):
        assert problems(ep.metrics, EpisodeMetrics) == []
        assert problems(ep.record.header, RecordHeader) == []
        kinds |= {e["event"] for e in ep.metrics["events"]}
    assert {"agent_lost", "collision"} <= kinds


def test_summaries_and_sweep_points_are_of_their_types() -> None:
    sc = load(STATIC, {"run.steps": 30})
    sw = ah.sweep(sc, {"channel.loss_probability": [0.0, 0.5]}, runs=2, jobs=1,
                  controllers=["hap-iapf", "apf"], progress=False)
    assert problems(sw.points, list[SweepPoint]) == []
    mc = ah.monte_carlo(sc, runs=2, jobs=1, progress=False)
    assert problems(mc.summary, Summary) == []
    runs = mc.results[sc.fleet.controller]
    assert problems(summarise(runs, sc.run.steps), ControllerSummary) == []
    assert problems(summary(sc, mc.results), Summary) == []
    assert problems(summarise([], sc.run.steps), ControllerSummary) == []


def test_a_footer_and_a_launched_runs_metrics_are_of_their_types() -> None:
    """The footer the recorder writes (its end's keys first, in the end's
    order), and the metrics of a record with it."""
    sc = load(STATIC, {"run.steps": 20})
    ep = ah.run(sc)
    stall: Event = {"tick": 3, "event": "stall", "until_tick": 4, "wall_s": 0.5,
                    "median_tick_s": 0.01, "waited_for": ["agent 1"]}
    end = End(20, None, 0.1, [], 0, [0] * sc.fleet.count, [],
              {"command_arrival_ms": {"1": {"mean": 1.0, "p95": 2.0, "max": 3.0}},
               "tick_ms": {"mean": 1.0, "p95": 1.5, "max": 2.0}, "events": [stall]},
              1.0, 2.0, [0] * sc.fleet.count, [], {"agent/2": "10.0.0.3"})
    stats = {"world/0": Stats("world", 0, 0, 1, 0, "10.0.0.1", []),
             "agent/1": Stats("agent", 1, 2, 0, 0, "10.0.0.2", []),
             "channel/0": Stats("channel", 0, 0, 0, 0, "10.0.0.1", [stall])}
    foot = footer_of(end, stats)
    assert problems(foot, Footer) == []
    assert list(foot) == [*end.to_map(), "dropped", "duplicates", "foreign_ctl", "host",
                          "node_events"]
    ep.record.footer = foot
    m = fleet_metrics(sc, ep.record, {"world": 1}, [])
    assert problems(m, FleetMetrics) == []
    assert m["network"]["by_host"]["10.0.0.2"]["arrival_max_ms"] == 3.0
    # agent 2 sent no counts (lost for good): its host from its 'ready'
    assert foot["host"]["agent/2"] == "10.0.0.3"
    assert m["network"]["by_host"]["10.0.0.3"]["nodes"] == ["agent 2"]
    assert m["security"]["events"] == 3  # a duplicate and two malformed payloads
