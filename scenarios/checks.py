"""Validation: each value against its key's type and limits while the
dataclasses are built (``_build``), then the cross-field checks that
single-key limits cannot express (``_validate``)."""

from __future__ import annotations

import dataclasses
import difflib
import math
import re
import types
import typing
from collections.abc import Mapping
from typing import Any

from auvhunt.scenarios.channel_config import F_MAX_KHZ, F_MIN_KHZ, frame_airtime_s
from auvhunt.scenarios.config import _META, _PY_NAMES, _TOML_NAMES, FaultConfig, Scenario
from auvhunt.scenarios.fields import _fail
from auvhunt.scenarios.layout import start_positions
from auvhunt.scenarios.registry import REGISTRY, PluginError


def toml_text(value: Any) -> str:
    """A value as TOML spells it, for an error ('true', '"abc"', '[1, 2]'),
    not as Python does ('True', "'abc'")."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(map(toml_text, value)) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{k} = {toml_text(v)}" for k, v in value.items()) + "}"
    return repr(value)


def _check_scalar(source: str, key: str, value: Any, typ: Any, meta: dict) -> Any:
    if typ is bool:
        if not isinstance(value, bool):
            raise _fail(source, key, f"expected true or false, got {toml_text(value)}")
        return value
    if typ is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise _fail(source, key, f"expected an integer, got {toml_text(value)}")
    elif typ is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise _fail(source, key, f"expected a number, got {toml_text(value)}")
        value = float(value)
        if not math.isfinite(value):
            raise _fail(source, key, f"expected a finite number, got {toml_text(value)}")
    elif typ is str:
        if not isinstance(value, str):
            raise _fail(source, key, f"expected a string, got {toml_text(value)}")
        if meta.get("plugin"):
            _check_plugin(source, key, meta["plugin"], value)
        choices = meta.get("choices")
        if choices and value not in choices:
            near = difflib.get_close_matches(value, choices, n=1)
            hint = f" (did you mean {near[0]!r}?)" if near else ""
            raise _fail(source, key, f"{value!r} is not one of {', '.join(choices)}{hint}")
        return value
    else:  # registration refuses such a field; never a silent pass
        raise _fail(source, key, f"a key of type {typ!r} cannot be set in a scenario")
    lo, hi = meta.get("lo"), meta.get("hi")
    if lo is not None and (value < lo or (meta.get("strict_lo") and value == lo)):
        rel = "greater than" if meta.get("strict_lo") else "at least"
        raise _fail(source, key, f"must be {rel} {lo:g}, got {toml_text(value)}")
    if hi is not None and value > hi:
        raise _fail(source, key, f"must be at most {hi:g}, got {toml_text(value)}")
    return value


def _check_plugin(source: str, key: str, kind: str, name: str) -> None:
    """A built-in name, or a plugin's whose class imports (a built-in is
    imported when a run first needs it: filterpy only for Kalman tracks)."""
    try:
        plugin = REGISTRY.get(kind, name)
        if not plugin.builtin:
            plugin.load()
    except PluginError as exc:
        raise _fail(source, key, str(exc)) from None


def _check_value(source: str, key: str, value: Any, typ: Any, meta: dict) -> Any:
    origin = typing.get_origin(typ)
    if origin is list:
        (inner,) = typ.__args__
        if not isinstance(value, list):
            raise _fail(source, key, f"expected a list, got {toml_text(value)}")
        return [_check_value(source, f"{key}[{i}]", v, inner, meta)
                for i, v in enumerate(value)]
    if origin is tuple:  # a plugin's field: (x, y) fixed, or (x, ...) of any length
        args = typ.__args__
        if not isinstance(value, list):
            raise _fail(source, key, f"expected a list, got {toml_text(value)}")
        each = args[:1] * len(value) if len(args) == 2 and args[1] is Ellipsis else args
        if len(value) != len(each):
            raise _fail(source, key, f"expected a list of {len(each)} values, "
                                     f"got {toml_text(value)}")
        return tuple(_check_value(source, f"{key}[{i}]", v, t, meta)
                     for i, (v, t) in enumerate(zip(value, each, strict=True)))
    if origin in (typing.Union, types.UnionType):  # X | None: a value given is an X
        options = [t for t in typ.__args__ if t is not type(None)]
        if len(options) == 1:
            return _check_value(source, key, value, options[0], meta)
    if dataclasses.is_dataclass(typ):
        return _build(source, key, value, typ)
    return _check_scalar(source, key, value, typ, meta)


def settable(typ: object) -> bool:
    """Whether ``_check_value`` takes a value of ``typ`` (the forms it
    handles, for a plugin's registration: scenarios/registry.py)."""
    if typ in (bool, int, float, str):
        return True
    origin, args = typing.get_origin(typ), typing.get_args(typ)
    if origin is list:
        return len(args) == 1 and settable(args[0])
    if origin is tuple:  # tuple[X, ...], or tuple[X, Y, ...] of a fixed length
        if len(args) == 2 and args[1] is Ellipsis:
            return settable(args[0])
        return bool(args) and all(a is not Ellipsis and settable(a) for a in args)
    if origin in (typing.Union, types.UnionType):
        options = [a for a in args if a is not type(None)]
        return len(options) == 1 and settable(options[0])
    if isinstance(typ, type) and dataclasses.is_dataclass(typ):
        hints = typing.get_type_hints(typ)
        return all(settable(hints[f.name]) for f in dataclasses.fields(typ))
    return False


def _build(source: str, prefix: str, table: Any, cls: Any) -> Any:
    if not isinstance(table, dict):
        raise _fail(source, prefix, f"expected a table, got {toml_text(table)}")
    fields = {f.name: f for f in dataclasses.fields(cls) if f.name not in _META}
    hints = _type_hints(cls)
    kwargs: dict[str, Any] = {}
    tables: dict[str, object] = {}
    for raw_key, value in table.items():
        name = _PY_NAMES.get(raw_key, raw_key)
        key = f"{prefix}.{raw_key}" if prefix else raw_key
        if name not in fields and isinstance(value, dict) and (
                (plugin := _plugin_table(source, key, cls, raw_key)) is not None):
            tables[raw_key] = _build(source, key, value, plugin)
            continue
        if name not in fields or raw_key in _TOML_NAMES:
            raise _fail(source, key, "unknown key" + _near(raw_key, value, cls, fields))
        kwargs[name] = _check_value(source, key, value, hints[name],
                                    dict(fields[name].metadata))
    if tables:
        kwargs["plugins"] = tables
    return cls(**kwargs)


def _near(raw_key: str, value: object, cls: Any, fields: Mapping[str, object]) -> str:
    """' (did you mean ...?)': the nearest key of the table, or, for a table
    in a section of plugin tables, the nearest plugin name; if none is near,
    the plugins there are, or the table's keys when they are few."""
    valid = [_TOML_NAMES.get(n, n) for n in fields]
    kind = getattr(cls, "plugin_kind", None) if isinstance(value, dict) else None
    if kind:
        valid += [n for n in REGISTRY.names(kind) if n not in valid]
    near = difflib.get_close_matches(raw_key, valid, n=1, cutoff=0.5)
    if near:
        return f" (did you mean {near[0]!r}?)"
    if kind:
        return (f" (no {kind} of that name is built in or installed: "
                f"{', '.join(REGISTRY.names(kind))})")
    if len(valid) > 12:
        return " (`auvhunt keys` lists every key with its meaning)"
    return f" (the keys here: {', '.join(valid)})" if valid else ""


def _plugin_table(source: str, key: str, cls: Any, name: str) -> type | None:
    """The config dataclass of the plugin whose table ``[SECTION.name]`` is,
    when ``cls`` is a section that holds plugin tables and ``name`` a plugin."""
    kind = getattr(cls, "plugin_kind", None)
    plugin = REGISTRY.find(kind, name) if kind else None
    if plugin is None or plugin.builtin:
        return None
    if plugin.error is not None:
        raise _fail(source, key, plugin.error)
    if plugin.config is None:
        raise _fail(source, key, f"the {kind} {name!r} has no keys (its plugin "
                    "declares no config dataclass)")
    return plugin.config


_HINTS: dict[Any, dict[str, Any]] = {}


def _type_hints(cls: Any) -> dict[str, Any]:
    if cls not in _HINTS:
        _HINTS[cls] = typing.get_type_hints(cls)
    return _HINTS[cls]


def _vec(source: str, key: str, value: list[float], n: int = 2) -> None:
    if len(value) != n:
        raise _fail(source, key, f"expected {n} numbers, got {toml_text(value)}")


NAME = re.compile(r"[A-Za-z0-9._-]+")
# the keys a cross-field check reads beside the one it names (ScenarioError.keys)
AIRTIME = ("channel.mac", "channel.model", "channel.frame_bytes", "channel.bitrate_bps",
           "channel.preamble_s")
HULL = ("fleet.safety_barrier", "fleet.body_radius_m")
STARTS = ("fleet.count", "fleet.start_center_m", "fleet.start_spacing_m",
          "fleet.start_positions_m", "fleet.start_jitter_m")
PACKING = ("radius_m", "min_gap_m", "approach_width_m", "area_margin_m", "clearance_m",
           "obstacles", "moving_obstacles", "approach_share", "target_distance_spread_m",
           "target_bearing_spread_deg")


def _validate(sc: Scenario) -> None:
    """Cross-field checks that single-key limits cannot express."""
    src = sc.source
    f, t = sc.fleet, sc.target
    name = sc.run.name
    if not NAME.fullmatch(name) or name in (".", ".."):
        # it names the folders a run writes into (out/NAME/...) and is part
        # of a launch's run id, in every Zenoh key
        raise _fail(src, "run.name", f"{name!r}: give a name of letters, digits, '.', '_' "
                    "and '-' (it names folders and a fleet's keys)")
    _vec(src, "fleet.start_center_m", f.start_center_m)
    _vec(src, "target.start_m", t.start_m)
    if f.min_speed_mps > f.max_speed_mps:
        raise _fail(src, "fleet.min_speed_mps",
                    f"V_min {f.min_speed_mps:g} exceeds fleet.max_speed_mps {f.max_speed_mps:g}")
    _vec(src, "target.cruise_velocity_mps", t.cruise_velocity_mps)
    hap = sc.controller.hap_iapf
    if hap.sweep_spacing_m > 0 and hap.sweep_speed_mps >= f.max_speed_mps:
        raise _fail(src, "controller.hap-iapf.sweep_speed_mps",
                    f"{hap.sweep_speed_mps:g} m/s: the sweep's line must advance slower than "
                    f"fleet.max_speed_mps {f.max_speed_mps:g}, so that a held-back AUV "
                    "can catch up", keys=("controller.hap-iapf.sweep_spacing_m",))
    if f.start_positions_m:
        if len(f.start_positions_m) != f.count:
            raise _fail(src, "fleet.start_positions_m",
                        f"{len(f.start_positions_m)} positions for fleet.count = {f.count}")
        for i, p in enumerate(f.start_positions_m):
            _vec(src, f"fleet.start_positions_m[{i}]", p)
    for i, ob in enumerate(sc.obstacles):
        _vec(src, f"obstacles[{i}].center_m", ob.center_m)
        _vec(src, f"obstacles[{i}].velocity_mps", ob.velocity_mps)
    w = sc.metrics.path_window
    if len(w) != 2 or not 0 <= w[0] <= w[1]:
        raise _fail(src, "metrics.path_window", f"expected [first, last] with "
                    f"0 <= first <= last, got {w!r}")
    if len(sc.controller.oapf.step_fractions) == 0 or any(
            not 0 < s <= 1 for s in sc.controller.oapf.step_fractions):
        raise _fail(src, "controller.oapf.step_fractions",
                    f"expected fractions in (0, 1], got {sc.controller.oapf.step_fractions!r}")
    ch = sc.channel
    if not F_MIN_KHZ <= ch.carrier_khz <= F_MAX_KHZ:
        raise _fail(src, "channel.carrier_khz",
                    f"{ch.carrier_khz:g} kHz is outside the range of the absorption and "
                    f"noise formulas ({F_MIN_KHZ:g}-{F_MAX_KHZ:g} kHz)")
    if ch.mac == "tdma" and ch.tdma_slot_s > 0:
        need = frame_airtime_s(ch)
        if ch.tdma_slot_s < need:
            raise _fail(src, "channel.tdma_slot_s",
                        f"{ch.tdma_slot_s:g} s is shorter than the airtime of a "
                        f"{ch.frame_bytes}-byte frame ({need:.3f} s)", keys=AIRTIME)
    if ch.mac == "tdma" and ch.tdma_slot_s == 0 and ch.model == "ideal" and \
            ch.tdma_guard_s == 0:
        raise _fail(src, "channel.tdma_guard_s", "a zero slot: set tdma_slot_s or a guard",
                    keys=("channel.mac", "channel.model", "channel.tdma_slot_s"))
    for i, fault in enumerate(sc.faults):
        _check_fault(src, f"faults[{i}]", fault, f.count)
    _check_generate(sc)
    if f.safety_barrier:  # its sonar tells a hull from an obstacle by size alone
        rb = f.body_radius_m
        for i, ob in enumerate(sc.obstacles):
            if ob.radius_m <= rb:
                raise _fail(src, f"obstacles[{i}].radius_m",
                            f"{ob.radius_m:g} m is no larger than a hull ({rb:g} m): the "
                            "safety layer (fleet.safety_barrier) would take it for a peer "
                            "that gives way", keys=HULL)
        g = sc.world.generate
        if g.active and g.radius_m[0] <= rb:
            raise _fail(src, "world.generate.radius_m",
                        f"{g.radius_m!r}: radii no larger than a hull ({rb:g} m) would be "
                        "taken for peers that give way by the safety layer "
                        "(fleet.safety_barrier)", keys=HULL)
    # A start inside an obstacle is a scenario error, not a collision to record.
    starts = start_positions(f, rng=None)
    for i, ob in enumerate(sc.obstacles):
        for j, p in enumerate(starts):
            d = math.dist(p, ob.center_m)
            if d <= ob.radius_m + f.start_jitter_m * math.sqrt(2):
                raise _fail(src, f"obstacles[{i}].center_m",
                            f"{ob.center_m!r} (radius {ob.radius_m:g} m) covers the start "
                            f"of AUV {j} at [{p[0]:g}, {p[1]:g}]", keys=STARTS)


def _check_generate(sc: Scenario) -> None:
    """A generator that can draw what it is asked to, and never on a start."""
    from auvhunt.scenarios.generate import capacity

    src, g = sc.source, sc.world.generate
    key = "world.generate"
    for name, lo in (("radius_m", 0.0), ("speed_mps", 0.0)):
        v = getattr(g, name)
        if len(v) != 2 or not lo <= v[0] <= v[1] or (name == "radius_m" and v[0] <= 0):
            raise _fail(src, f"{key}.{name}", f"expected [min, max] with "
                        f"{'0 < min' if name == 'radius_m' else '0 <= min'} <= max, got {v!r}")
    if not g.active:
        return
    need = sc.world.safety_distance_m + sc.fleet.start_jitter_m * math.sqrt(2)
    if g.clearance_m < need:
        raise _fail(src, f"{key}.clearance_m",
                    f"{g.clearance_m:g} m lets an obstacle be drawn on the start grid: it "
                    f"must be at least world.safety_distance_m plus the start jitter "
                    f"({need:.2f} m)", keys=("fleet.start_jitter_m",))
    for where, count, most in capacity(sc):
        if count > most:
            raise _fail(src, f"{key}.obstacles",
                        f"{count} obstacles of radius up to {g.radius_m[1]:g} m "
                        f"{g.min_gap_m:g} m apart cannot fit in the {where}: at most "
                        f"{most} (fewer obstacles, smaller radii, a smaller min_gap_m, or a "
                        "wider approach_width_m / area_margin_m)",
                        keys=(*(f"{key}.{k}" for k in PACKING), *STARTS, "target.start_m"))


def _check_node(src: str, key: str, node: str, count: int) -> None:
    role, _, index = node.partition(" ")
    if node not in ("channel", "recorder", "world") and not (
            role == "agent" and index.isdigit() and int(index) < count):
        raise _fail(src, key, f"{node!r} is not a node: give 'agent N' (N from 0 to "
                    f"{count - 1}), 'channel', 'recorder' or 'world'",
                    keys=("fleet.count",) * (role == "agent"))


def _check_fault(src: str, key: str, fault: FaultConfig, count: int) -> None:
    if fault.kind in ("kill", "pause", "delay", "loss"):
        _check_node(src, f"{key}.node", fault.node, count)
    elif fault.node:
        raise _fail(src, f"{key}.node", f"a {fault.kind} takes "
                    f"{'netns and device' if fault.kind == 'cut' else 'nodes'}, not a node")
    if fault.kind == "partition":
        if not fault.nodes:
            raise _fail(src, f"{key}.nodes", "a partition needs the nodes of one side")
        for i, node in enumerate(fault.nodes):
            _check_node(src, f"{key}.nodes[{i}]", node, count)
    elif fault.nodes:
        raise _fail(src, f"{key}.nodes", "only a partition takes nodes")
    if fault.kind == "delay" and fault.delay_ms <= 0:
        raise _fail(src, f"{key}.delay_ms", f"a delay needs delay_ms above 0, got "
                    f"{fault.delay_ms:g}")
    if fault.kind == "loss" and fault.probability <= 0:
        raise _fail(src, f"{key}.probability", f"a loss needs a probability above 0, got "
                    f"{fault.probability:g}")
    if fault.kind == "cut" and not fault.netns:
        raise _fail(src, f"{key}.netns", "a cut needs the network namespace whose "
                    "link goes down")
    if fault.kind != "kill" and fault.duration_s <= 0:
        raise _fail(src, f"{key}.duration_s", f"a {fault.kind} needs a duration above 0 s, "
                    f"got {fault.duration_s:g}")
    if fault.kind == "kill" and fault.duration_s:
        raise _fail(src, f"{key}.duration_s", "a kill lasts for good: leave it out")
