"""Loading: a TOML file or dict, plus overrides, becomes a validated
``Scenario``; channel presets, the communication-aware settings and the TDMA
slot are filled in on the way."""

from __future__ import annotations

import dataclasses
import difflib
import re
import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from auvhunt.scenarios.channel_config import CHANNEL_PRESETS, frame_airtime_s
from auvhunt.scenarios.checks import _build, _validate
from auvhunt.scenarios.config import Scenario
from auvhunt.scenarios.fields import PluginTables, ScenarioError, _fail
from auvhunt.scenarios.overrides import Overrides, _apply, _changes
from auvhunt.scenarios.registry import REGISTRY
from auvhunt.scenarios.serialise import _deepcopy


def from_dict(data: dict, source: str = "<dict>", overrides: Overrides = (),
              said: Mapping[str, str] | None = None,
              before: Mapping[str, str] | None = None) -> Scenario:
    """Build and validate a scenario from a TOML-shaped dict plus overrides
    (dotted keys and typed values, or ``KEY=VALUE`` strings; ``said``: how an
    error names a dotted key's override, see ``_changes``; ``before``: the
    overrides already in ``data``, as ``Scenario.changed`` holds them)."""
    data = _deepcopy(data)
    changes = _changes(overrides, said)
    for path, value, what in changes:
        _apply(data, path, value, what)
    raw = _deepcopy(data)
    # every override behind the values, the earlier ones too: a sweep's
    # point on a scenario loaded with --set names both if they clash
    changed = {**(before or {}), **{k: what for p, v, what in changes
                                    for k in _leaves(".".join(p), v)}}
    try:
        _apply_preset(data, source)
        _apply_comms_aware(data)
        sc = _build(source, "", data, Scenario)
        sc = dataclasses.replace(sc, source=source, raw=raw, changed=changed,
                                 **_chosen_tables(sc))
        _validate(sc)
    except ScenarioError as exc:
        raise _blamed(exc, source, changed) from None
    return _resolve_slot(sc)


def _leaves(key: str, value: object) -> list[str]:
    """The dotted keys an override sets: a table's merge sets its own keys
    only (``--set 'fleet={count=3}'`` sets fleet.count)."""
    if isinstance(value, Mapping) and value:
        return [k for sub, v in value.items() for k in _leaves(f"{key}.{sub}", v)]
    return [key]


def _blamed(exc: ScenarioError, source: str, changed: dict[str, str]) -> ScenarioError:
    """An error names the overrides behind it too ('FILE with --set
    fleet.cuont=8: fleet.cuont: unknown key'): those that set its key, a key
    its message names (a cross-field check: 'V_min 0.1 exceeds
    fleet.max_speed_mps 0.05') or a key its check read (``exc.keys``); the
    value is not in the file."""
    head, sep, rest = str(exc).partition(": ")
    if not sep or head != source:
        return exc
    read = (rest.split(":", 1)[0], *exc.keys)
    named = [what for k, what in changed.items()
             if any(_sets(k, key) for key in read) or _names(rest, k)]
    if not named:
        return exc
    return ScenarioError(f"{source} with {' and '.join(dict.fromkeys(named))}: {rest}", exc.keys)


def _sets(override: str, key: str) -> bool:
    """Whether an override of ``override`` sets ``key``, a part of it, or a
    key in it (a table)."""
    return (key == override or key.startswith((f"{override}.", f"{override}["))
            or override.startswith(f"{key}."))


def _names(message: str, key: str) -> bool:
    """Whether ``message`` names ``key`` whole (fleet.max_speed_mps, not
    fleet.max_speed_mps_x nor a.fleet.max_speed_mps)."""
    return re.search(rf"(?<![\w.\[-]){re.escape(key)}(?![\w\[-]|\.\w)", message) is not None


def _chosen_tables(sc: Scenario) -> dict[str, object]:
    """The sections whose chosen plugin has keys but no table in the scenario,
    with that plugin's defaults filled in: the resolved scenario (its digest,
    to_dict) then holds every value a run uses."""
    out: dict[str, object] = {}
    for section, chosen in (("controller", sc.fleet.controller),
                            ("estimation", sc.fleet.estimator),
                            ("channel", sc.channel.model)):
        tables: PluginTables = getattr(sc, section)
        plugin = REGISTRY.get(tables.plugin_kind, chosen)
        if not plugin.builtin and plugin.config is not None and chosen not in tables.plugins:
            out[section] = dataclasses.replace(
                tables, plugins={**tables.plugins, chosen: plugin.config()})  # type: ignore[type-var]
    return out


# The communication-aware extensions' settings (controller.hap-iapf.comms_aware),
# chosen on seeds 0-99 (the rejoin on the paper's static world at 50 % loss with
# Kalman tracks, the ring spacing on acoustic_static, the search speed, 0.25
# against 0.5 m/s, on the paper worlds at 60 % loss, acoustic_static and the
# three families; the sweep's 4 m lanes, against 3 and 5 m, on the same cases
# at every loss; the relay hold, 4 against 3, 5, 6 and 8 s, the regroup and the
# fix horizon, 10 against 5 s, on the 60 %-loss cases, seeds 0-99 and 100-299;
# the ring spacing by sonar and the fix before the rejoin on every case, seeds
# 0-99, and on the 60 %-loss cases and acoustic_static, seeds 100-299)
# and checked on other seeds (1000-1199 for the search, the sweep and its
# mends) and on the dynamic world (docs/robustness.md).
COMMS_AWARE: dict[str, Any] = {"ring_margin": 0.1, "ring_spacing_gain": 0.1,
                               "rejoin_silence_s": 5.0, "search_speed_mps": 0.25,
                               "sweep_spacing_m": 4.0, "sweep_regroup": True,
                               "sweep_relay_s": 4.0, "fix_horizon_s": 10.0,
                               "ring_spacing_sonar": True, "rejoin_keeps_fix": True}


# ... and the fleet keys it sets when left out, for a HAP-IAPF fleet only (the
# baselines keep their own method under a comms_aware axis).
COMMS_AWARE_FLEET: dict[str, Any] = {"safety_barrier": True}


def _apply_comms_aware(data: dict) -> None:
    """Put COMMS_AWARE under the extension keys left out, when asked for."""
    hap = data.get("controller", {})
    hap = hap.get("hap-iapf") if isinstance(hap, dict) else None
    if isinstance(hap, dict) and hap.get("comms_aware") is True:
        for k, v in COMMS_AWARE.items():
            hap.setdefault(k, v)
        fleet = data.setdefault("fleet", {})
        if isinstance(fleet, dict) and fleet.get("controller", "hap-iapf") == "hap-iapf":
            for k, v in COMMS_AWARE_FLEET.items():
                fleet.setdefault(k, v)


def _apply_preset(data: dict, source: str) -> None:
    """Put a channel preset's values under the keys the file leaves out."""
    ch = data.get("channel")
    if not isinstance(ch, dict) or not ch.get("preset"):
        return
    name = ch["preset"]
    if not isinstance(name, str) or name not in CHANNEL_PRESETS:
        near = difflib.get_close_matches(str(name), list(CHANNEL_PRESETS), n=1)
        hint = f" (did you mean {near[0]!r}?)" if near else ""
        raise _fail(source, "channel.preset",
                    f"{name!r} is not one of {', '.join(CHANNEL_PRESETS)}{hint}")
    data["channel"] = {**CHANNEL_PRESETS[name], **ch}


def _resolve_slot(sc: Scenario) -> Scenario:
    ch = sc.channel
    if ch.mac != "tdma" or ch.tdma_slot_s > 0:
        return sc
    slot = frame_airtime_s(ch) + ch.tdma_guard_s
    return dataclasses.replace(sc, channel=dataclasses.replace(ch, tdma_slot_s=slot))


def load(path: str | Path, overrides: Overrides = ()) -> Scenario:
    """Read and validate a scenario file, with overrides (dotted keys and
    typed values, ``{"fleet.count": 12}``, or ``KEY=VALUE`` strings); every
    failure is a ScenarioError that names the file, the key and the value."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ScenarioError(f"{p}: file not found") from None
    except OSError as exc:
        raise ScenarioError(f"{p}: cannot read: {exc.strerror}") from None
    except UnicodeDecodeError as exc:  # a record, a picture, a file in another encoding
        raise ScenarioError(f"{p}: not a scenario: not UTF-8 text (byte {exc.start}: "
                            f"{exc.object[exc.start:exc.start + 1]!r}); a scenario is a "
                            "TOML file") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{p}: not valid TOML: {_toml_names(str(exc))}") from None
    return from_dict(data, str(p), overrides)


def _toml_names(message: str) -> str:
    """tomllib's message with a table's name as TOML writes it: "Cannot
    declare [task] twice", not "Cannot declare ('task',) twice"."""
    def table(m: re.Match[str]) -> str:
        return "[" + ".".join(re.findall(r"'([^']*)'", m.group(1))) + "]"
    return re.sub(r"\(((?:'[^']*',? ?)+)\)", table, message)
