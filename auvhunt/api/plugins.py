"""Plugins: your own controller, estimator or channel model beside the built-in
ones (docs/plugins.md), and the conformance check every one of them passes.

A script or notebook registers a class with ``register_controller`` (and the
like); an installed package declares it as an entry point, which is how a pool
worker started afresh, a Dask worker and a launched fleet's nodes find it.
"""

from __future__ import annotations

import dataclasses
import math
import pickle
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from auvhunt.api.base import ArgumentError
from auvhunt.api.episodes import Episode
from auvhunt.scenarios.registry import (
    KINDS,
    REGISTRY,
    SECTIONS,
    Plugin,
    PluginError,
    setting_key,
)
from auvhunt.scenarios.schema import Scenario, ScenarioError
from auvhunt.scenarios.schema import load as _load

DEFAULT_SCENARIO = Path(__file__).resolve().parents[2] / "scenarios" / "paper_static.toml"


def register_controller(name: str, cls: type, config: type | None = None) -> None:
    """Make ``fleet.controller = NAME`` choose ``cls`` in this process (and the
    pool workers it forks). ``cls(sc, rng)`` must give an object with
    ``force(belief) -> (vx, vy)`` (``auvhunt.agents.controllers.Controller``);
    ``config`` (default ``cls.config``) is the dataclass of its table
    ``[controller.NAME]``. A Dask worker or a launched node finds a plugin only
    through an installed package's entry point (group ``auvhunt.controllers``)."""
    _register("controller", name, cls, config)


def register_estimator(name: str, cls: type, config: type | None = None) -> None:
    """Make ``fleet.estimator = NAME`` choose ``cls`` (``cls(agent_id, sc)``, an
    ``auvhunt.agents.estimation.Estimator``; its table ``[estimation.NAME]``)."""
    _register("estimator", name, cls, config)


def register_channel(name: str, cls: type, config: type | None = None) -> None:
    """Make ``channel.model = NAME`` choose ``cls`` (a subclass of
    ``auvhunt.channel.base.Channel``; its table ``[channel.NAME]``)."""
    _register("channel", name, cls, config)


def _register(kind: str, name: str, cls: type, config: type | None) -> None:
    try:
        REGISTRY.register(kind, name, cls, config)
    except PluginError as exc:
        raise ArgumentError(str(exc)) from None


def unregister(kind: str, name: str) -> None:
    """Forget a plugin registered in this process."""
    _kind(kind)
    REGISTRY.unregister(kind, name)


def list_plugins(kind: str | None = None) -> list[Plugin]:
    """The plugins registered in this process and installed (not the built-ins)."""
    return [p for k in ([_kind(kind)] if kind else KINDS) for p in REGISTRY.plugins(k)]


def refused_plugins() -> list[str]:
    """A line for each installed entry point that is ignored (it takes a
    built-in's name, which a package cannot replace)."""
    return REGISTRY.refused()


def _kind(kind: str) -> str:
    if kind not in KINDS:
        raise ArgumentError(f"plugin kind {kind!r}: choose from {', '.join(KINDS)}")
    return kind


@dataclass(frozen=True)
class CheckItem:
    """One item of the conformance check: passed, or why not (one line)."""

    name: str
    ok: bool
    reason: str = ""

    def line(self) -> str:
        return f"{'ok  ' if self.ok else 'FAIL'} {self.name}" + (f": {self.reason}"
                                                               if self.reason else "")


@dataclass(frozen=True)
class CheckReport:
    """Every item of ``check``'s run on one plugin; ``bad_input``: it could
    not start on what it was given (an unknown name, a scenario that does
    not load), which ``auvhunt check`` answers with exit code 2."""

    kind: str
    name: str
    items: list[CheckItem]
    bad_input: bool = False

    @property
    def ok(self) -> bool:
        return all(i.ok for i in self.items)

    def text(self) -> str:
        head = f"{self.kind} {self.name!r}: " + ("passes" if self.ok else "fails")
        return "\n".join([head, *(i.line() for i in self.items)])


def check(kind: str, name: str, scenario: str | Path | Scenario | None = None,
          seeds: tuple[int, int] = (0, 1), launch: bool = True) -> CheckReport:
    """The conformance check of a plugin (or a built-in), in the manner of
    PettingZoo's ``api_test``: its keys documented, its output finite and
    within V_max and a_max after the command map, the same run for a seed,
    picklable and the same in a pool of two processes, and (``launch``) a
    launched fleet's record equal to the in-process one. ``scenario``
    (default the paper's static world) is run with the plugin chosen."""
    _kind(kind)
    try:
        plugin = REGISTRY.get(kind, name)
    except PluginError as exc:  # no such name (a typo?)
        return CheckReport(kind, name, [CheckItem("loads", False, str(exc))], bad_input=True)
    try:
        plugin.load()
    except PluginError as exc:
        return CheckReport(kind, name, [CheckItem("loads", False, str(exc))])
    where = plugin.package or ("built in" if plugin.builtin else "registered in this process")
    items = [CheckItem("loads", True, where), _keys_documented(kind, plugin)]
    try:
        sc = _scenario(kind, name, scenario)
    except ScenarioError as exc:
        return CheckReport(kind, name, [*items, CheckItem("scenario", False, str(exc))],
                           bad_input=True)
    from auvhunt.agents.brain import ControllerError

    try:
        eps = [_episode(sc, s) for s in seeds]
    except Exception as exc:  # the plugin's own code ran: report it, do not crash
        why = str(exc) if isinstance(exc, ControllerError) else _raised(exc)
        later = [DETERMINISTIC, POOL] + [LAUNCHED] * launch
        return CheckReport(kind, name, [*items, CheckItem(BOUNDED, False, why),
                                        *(CheckItem(i, False, "not checked: the in-process "
                                                    "runs did not finish") for i in later)])
    steps: list[tuple[str, Callable[[], CheckItem]]] = [
        (BOUNDED, lambda: _bounded(sc, eps)),
        (DETERMINISTIC, lambda: _deterministic(sc, eps[0])),
        (POOL, lambda: _pool(sc, eps)),
    ]
    if launch:
        steps.append((LAUNCHED, lambda: _launched(sc, plugin, eps[0])))
    for item, fn in steps:
        try:
            items.append(fn())
        except Exception as exc:  # the plugin's code runs here too
            items.append(CheckItem(item, False, _raised(exc)))
    return CheckReport(kind, name, items)


BOUNDED = "output finite and within V_max and a_max"
DETERMINISTIC = "deterministic for a seed"
POOL = "picklable, the same in a pool of 2 processes"
LAUNCHED = "a launched fleet's record equals the in-process one"
# What the pool and in-process runs are compared on (compute times differ).
_SAME_KEYS = ("completed", "completed_safely", "completion_step", "path_length_m",
              "heading_deflections", "live_auvs")


def _raised(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return f"raised {type(exc).__name__}" + (f": {text[0]}" if text else "")


def _scenario(kind: str, name: str, scenario: str | Path | Scenario | None) -> Scenario:
    base = scenario if isinstance(scenario, Scenario) else _load(scenario or DEFAULT_SCENARIO)
    changes: dict[str, object] = {setting_key(kind): name}
    if kind != "controller" and not REGISTRY.get("controller", base.fleet.controller).builtin:
        changes["fleet.controller"] = "hap-iapf"
    return base.replace(changes)


def _episode(sc: Scenario, seed: int) -> Episode:
    from auvhunt.api.episodes import run

    return run(sc, seed=seed)


def _keys_documented(kind: str, plugin: Plugin) -> CheckItem:
    item = "keys documented"
    if plugin.builtin:
        return _builtin_keys(kind, plugin.name)
    if plugin.config is None:
        return CheckItem(item, True, "it has no keys")
    fields = dataclasses.fields(plugin.config)
    bare = [f.name for f in fields if not f.metadata.get("doc")]
    if bare:
        return CheckItem(item, False, f"[{SECTIONS[kind]}.{plugin.name}] "
                         f"{', '.join(bare)} without a doc (declare each with "
                         "auvhunt.plugins.spec(default, doc, unit, ...))")
    return CheckItem(item, True, f"{len(fields)} keys")


def _builtin_keys(kind: str, name: str) -> CheckItem:
    """A built-in's keys are the scenario's own (``auvhunt keys``): its table
    ([controller.hap-iapf]) or, with none, the section the built-ins of its
    kind share ([estimation], [channel])."""
    from auvhunt.scenarios.docs import describe

    keys, own = describe(), f"{SECTIONS[kind]}.{name}."
    rows = [r for r in keys if r[0].startswith(own)]
    where = f"[{own[:-1]}]"
    if not rows and kind != "controller":
        shared = f"{SECTIONS[kind]}."
        rows = [r for r in keys if r[0].startswith(shared) and r[0].count(".") == 1]
        where = f"[{SECTIONS[kind]}], shared by the built-in {kind}s"
    if not rows:
        return CheckItem("keys documented", True, "built in, with no keys of its own")
    bare = [r[0] for r in rows if not r[3]]
    if bare:
        return CheckItem("keys documented", False, f"{', '.join(bare)} without a doc")
    return CheckItem("keys documented", True, f"built in: {len(rows)} keys in {where} "
                     "(auvhunt keys)")


def _bounded(sc: Scenario, eps: list[Episode]) -> CheckItem:
    """Every command finite and within a_max, every velocity within V_max,
    every belief finite, over the runs."""
    f = sc.fleet
    tol = 1e-6
    for ep in eps:
        seed = ep.scenario.run.seed
        for t in ep.record.ticks:
            if t.accel is not None:
                a = np.asarray(t.accel, dtype=float).reshape(-1, 2)
                if not np.isfinite(a).all():
                    return CheckItem(BOUNDED, False, f"seed {seed} tick {t.tick}: a command "
                                     "is not finite (the controller gave NaN or inf?)")
                top = float(np.hypot(a[:, 0], a[:, 1]).max(initial=0.0))
                if top > f.max_accel_mps2 + tol:
                    return CheckItem(BOUNDED, False, f"seed {seed} tick {t.tick}: |a| "
                                     f"{top:.3g} > a_max {f.max_accel_mps2:g} m/s^2")
            v = np.asarray(t.vel, dtype=float).reshape(-1, 2)
            if not np.isfinite(v).all() or float(np.hypot(v[:, 0], v[:, 1]).max(
                    initial=0.0)) > f.max_speed_mps + tol:
                return CheckItem(BOUNDED, False, f"seed {seed} tick {t.tick}: a velocity "
                                 "is not finite or above V_max")
            if not _finite(t.beliefs):
                return CheckItem(BOUNDED, False, f"seed {seed} tick {t.tick}: a belief "
                                 "(neighbour or target estimate) is not finite")
    return CheckItem(BOUNDED, True, f"{sum(len(e.record.ticks) for e in eps)} ticks, "
                     f"seeds {', '.join(str(e.scenario.run.seed) for e in eps)}")


def _finite(x: object) -> bool:
    if isinstance(x, (list, tuple)):
        return all(_finite(v) for v in x)
    return not isinstance(x, float) or math.isfinite(x)


def _deterministic(sc: Scenario, first: Episode) -> CheckItem:
    seed = first.scenario.run.seed
    again = _episode(sc, seed)
    if again.record.ticks_bytes() == first.record.ticks_bytes():
        return CheckItem(DETERMINISTIC, True, f"seed {seed} twice, records equal")
    tick = next((a.tick for a, b in zip(again.record.ticks, first.record.ticks, strict=False)
                 if a != b), min(len(again.record.ticks), len(first.record.ticks)))
    return CheckItem(DETERMINISTIC, False, f"two runs of seed {seed} differ from tick "
                     f"{tick}: use only the generator it is given (a global or unseeded "
                     "random source?)")


def _pool(sc: Scenario, eps: list[Episode]) -> CheckItem:
    from auvhunt.api.studies import monte_carlo

    back = pickle.loads(pickle.dumps(sc))
    if back != sc:
        return CheckItem(POOL, False, "the scenario is not the same after pickling "
                         "(its config dataclass?)")
    seeds = [e.scenario.run.seed for e in eps]
    mc = monte_carlo(sc, seeds=seeds, jobs=2, progress=False)
    for ep, row in zip(eps, mc.rows, strict=True):
        diff = [k for k in _SAME_KEYS if row.get(k) != ep.metrics.get(k)]
        if diff:
            return CheckItem(POOL, False, f"seed {ep.scenario.run.seed}: {', '.join(diff)} "
                             "differ between the pool and this process")
    return CheckItem(POOL, True, f"seeds {', '.join(map(str, seeds))}")


def _launched(sc: Scenario, plugin: Plugin, first: Episode) -> CheckItem:
    from auvhunt.api.fleet import launch

    if not plugin.builtin and plugin.package is None:
        return CheckItem(LAUNCHED, False, "registered in this process only: a launched "
                         "node finds a plugin through an installed package's entry point "
                         f"(group auvhunt.{plugin.kind}s)")
    seed = first.scenario.run.seed
    lockstep = sc.replace({"run.clock": "lockstep"}) if sc.run.clock != "lockstep" else sc
    with tempfile.TemporaryDirectory(prefix="auvhunt-check-") as tmp:
        fleet = launch(lockstep, seed=seed, out=Path(tmp) / "fleet")
    if fleet.record is None or fleet.record.ticks_bytes() != first.record.ticks_bytes():
        return CheckItem(LAUNCHED, False, f"seed {seed}: the launched fleet's record "
                         "differs from the in-process one")
    return CheckItem(LAUNCHED, True, f"seed {seed}, {len(first.record.ticks)} ticks "
                     "bit-identical")
