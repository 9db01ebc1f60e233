"""The names a scenario may choose for ``fleet.controller``, ``fleet.estimator``
and ``channel.model``: the built-in ones, those registered in this process
(``register``, ``ah.register_controller`` and the like) and those installed
packages declare as entry points (groups ``auvhunt.controllers``,
``auvhunt.estimators``, ``auvhunt.channels``).

A plugin is a class and, optionally, a config dataclass: the table
``[controller.NAME]`` (``[estimation.NAME]``, ``[channel.NAME]``) is built and
checked from it like every other table. The class is named here by object or by
``module:attribute`` (the built-ins, so that the spec layer does not import the
model), and imported when a run first asks for it.

Entry points are read once per process, and only when a name is not built in,
so runs of the built-in methods never scan the installed packages.
"""

from __future__ import annotations

import dataclasses
import difflib
import importlib
import typing
from dataclasses import dataclass

KINDS = ("controller", "estimator", "channel")
GROUPS = {"controller": "auvhunt.controllers", "estimator": "auvhunt.estimators",
          "channel": "auvhunt.channels"}
# Where each kind's plugin tables go: [controller.NAME], [estimation.NAME], [channel.NAME].
SECTIONS = {"controller": "controller", "estimator": "estimation", "channel": "channel"}
_KEYS = {"controller": "fleet.controller", "estimator": "fleet.estimator",
         "channel": "channel.model"}

_BUILTIN: dict[str, dict[str, str]] = {
    "controller": {"hap-iapf": "auvhunt.agents.controllers:HapIapf",
                   "apf": "auvhunt.agents.controllers:Apf",
                   "oapf": "auvhunt.agents.controllers:Oapf"},
    "estimator": {"last": "auvhunt.agents.estimation:LastValue",
                  "dead-reckoning": "auvhunt.agents.estimation:DeadReckoning",
                  "kalman": "auvhunt.agents.kalman:Kalman"},
    "channel": {"ideal": "auvhunt.channel.ideal:IdealChannel",
                "acoustic": "auvhunt.channel.acoustic:AcousticChannel"},
}


class PluginError(ValueError):
    """A plugin that cannot be registered or loaded; the message names it."""


@dataclass(frozen=True)
class Plugin:
    """One choosable name: its class (an object or ``module:attribute``), its
    config dataclass (None: it has no keys) and the package that provides it
    (None: built in or registered by a script)."""

    kind: str
    name: str
    target: object
    config: type | None = None
    package: str | None = None
    version: str | None = None
    error: str | None = None  # why an installed package's entry point did not import
    builtin: bool = False

    def load(self) -> object:
        """The class (imported on first use)."""
        if self.error is not None:
            raise PluginError(self.error)
        if not isinstance(self.target, str):
            return self.target
        module, _, attr = self.target.partition(":")
        try:
            return getattr(importlib.import_module(module), attr)
        except (ImportError, AttributeError) as exc:
            where = f" (package {self.package})" if self.package else ""
            raise PluginError(f"{self.kind} {self.name!r}{where}: cannot import "
                              f"{self.target}: {exc}") from None


class Registry:
    """Every plugin of one process, by kind and name."""

    def __init__(self) -> None:
        self._added: dict[str, dict[str, Plugin]] = {k: {} for k in KINDS}
        self._installed: dict[str, dict[str, Plugin]] | None = None
        self._refused: list[str] = []  # entry points that take a built-in name

    def register(self, kind: str, name: str, cls: object,
                 config: type | None = None) -> Plugin:
        """Make ``name`` choosable for ``kind`` in this process (and in pool
        workers forked from it; a Dask worker or a launched node needs the
        entry point of an installed package)."""
        _check_kind(kind)
        if not isinstance(name, str) or not name or name != name.strip() or "." in name:
            raise PluginError(f"{kind} name {name!r}: expected a non-empty name "
                              "without dots or surrounding spaces")
        if name in _BUILTIN[kind]:
            raise PluginError(f"{kind} {name!r} is built in; choose another name")
        if not callable(cls):
            raise PluginError(f"{kind} {name!r}: expected a class, got {cls!r}")
        _check_methods(kind, name, cls)
        config = _config_of(kind, name, cls, config)
        plugin = Plugin(kind, name, cls, config)
        self._added[kind][name] = plugin
        return plugin

    def unregister(self, kind: str, name: str) -> None:
        """Forget a name registered in this process (no error if unknown)."""
        _check_kind(kind)
        self._added[kind].pop(name, None)

    def find(self, kind: str, name: str) -> Plugin | None:
        """The plugin of this name, or None."""
        _check_kind(kind)
        if name in _BUILTIN[kind]:
            return Plugin(kind, name, _BUILTIN[kind][name], builtin=True)
        if name in self._added[kind]:
            return self._added[kind][name]
        return self.installed()[kind].get(name)

    def get(self, kind: str, name: str) -> Plugin:
        """The plugin of this name; PluginError naming the choices if unknown."""
        plugin = self.find(kind, name)
        if plugin is None:
            raise PluginError(unknown_text(kind, name, self.names(kind)))
        return plugin

    def names(self, kind: str, builtin_only: bool = False) -> tuple[str, ...]:
        """Every choosable name of ``kind``: the built-in ones first."""
        _check_kind(kind)
        names = list(_BUILTIN[kind])
        if not builtin_only:
            names += [n for n in self._added[kind] if n not in names]
            names += [n for n in self.installed()[kind] if n not in names]
        return tuple(names)

    def plugins(self, kind: str) -> list[Plugin]:
        """The registered and installed plugins of ``kind`` (not the built-ins)."""
        return [p for n in self.names(kind) if (p := self.find(kind, n)) and not p.builtin]

    def installed(self) -> dict[str, dict[str, Plugin]]:
        """The plugins installed packages declare, read once."""
        if self._installed is None:
            self._installed, self._refused = _entry_points()
        return self._installed

    def refused(self) -> list[str]:
        """A line for each installed entry point that is ignored: its name is
        a built-in's, which a package cannot replace."""
        self.installed()
        return list(self._refused)

    def refresh(self) -> None:
        """Read the entry points again (after installing a package)."""
        self._installed = None


def _check_kind(kind: str) -> None:
    if kind not in KINDS:
        raise PluginError(f"plugin kind {kind!r} is not one of {', '.join(KINDS)}")


# what the runtimes call on an instance of each kind
METHODS = {"controller": ("force",), "estimator": ("update", "neighbours", "target"),
           "channel": ("transmit", "deliver", "take_sent")}


def _check_methods(kind: str, name: str, cls: object) -> None:
    """A class of ``kind`` has the methods the runtimes call (a factory that
    is not a class is taken on trust)."""
    if not isinstance(cls, type):
        return
    missing = [m for m in METHODS[kind] if not callable(getattr(cls, m, None))]
    if missing:
        raise PluginError(f"{kind} {name!r}: {cls.__name__} has no "
                          f"{', '.join(m + '()' for m in missing)} (every {kind} needs "
                          f"{', '.join(m + '()' for m in METHODS[kind])})")


def _config_of(kind: str, name: str, cls: object, config: type | None) -> type | None:
    """The config dataclass: given, or the class's ``config`` attribute."""
    config = config if config is not None else getattr(cls, "config", None)
    if config is not None and not (isinstance(config, type)
                                   and dataclasses.is_dataclass(config)):
        raise PluginError(f"{kind} {name!r}: its config must be a dataclass type, "
                          f"got {config!r}")
    if config is None:
        return None
    bare = [f.name for f in dataclasses.fields(config)
            if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING]
    if bare:
        raise PluginError(f"{kind} {name!r}: its config {config.__name__} gives no default "
                          f"for {', '.join(bare)}; a scenario may leave out any key of the "
                          "table, so each field needs one (spec(DEFAULT, DOC, ...))")
    from auvhunt.scenarios.checks import settable  # beside the checks it answers for

    try:
        hints = typing.get_type_hints(config)
        odd = [f"{f.name} ({hints[f.name]!r})" for f in dataclasses.fields(config)
               if not settable(hints[f.name])]
    except (NameError, TypeError) as exc:
        raise PluginError(f"{kind} {name!r}: the types of its config {config.__name__} do "
                          f"not resolve: {exc}") from None
    if odd:
        raise PluginError(f"{kind} {name!r}: its config {config.__name__} has fields a "
                          f"scenario cannot set: {', '.join(odd)} (give bool, int, float, "
                          "str, list[...], tuple[...], X | None or a dataclass of those)")
    return config


def _entry_points() -> tuple[dict[str, dict[str, Plugin]], list[str]]:
    """Every installed plugin, by kind and name (the class is imported here:
    the config dataclass is needed to read the scenario), and a line for
    each entry point ignored because it takes a built-in's name."""
    from importlib.metadata import entry_points

    found: dict[str, dict[str, Plugin]] = {k: {} for k in KINDS}
    refused: list[str] = []
    for kind, group in GROUPS.items():
        for ep in entry_points(group=group):
            dist = ep.dist.name if ep.dist is not None else None
            version = ep.dist.version if ep.dist is not None else None
            if ep.name in _BUILTIN[kind]:  # a package cannot replace a built-in method
                refused.append(f"{kind} {ep.name!r} of package {dist} {version} (entry point "
                               f"{ep.value}) is ignored: {ep.name!r} is a built-in's name; "
                               "give the plugin another")
                continue
            try:
                cls = ep.load()
                _check_methods(kind, ep.name, cls)
                config = _config_of(kind, ep.name, cls, None)
            except Exception as exc:  # a broken package must not hide the others
                found[kind][ep.name] = Plugin(
                    kind, ep.name, ep.value, None, dist, version,
                    f"{kind} {ep.name!r} (package {dist}, entry point {ep.value}): "
                    f"cannot load: {exc}")
                continue
            found[kind][ep.name] = Plugin(kind, ep.name, cls, config, dist, version)
    return found, refused


# Set by a launcher for its nodes: the package of each installed plugin
# ("controller:pursuit=auvhunt-pursuit 0.1.0,..."), so that a node on a host
# without it names what to install.
PACKAGES_ENV = "AUVHUNT_PLUGIN_PACKAGES"


def packages_text(registry: Registry | None = None) -> str:
    """The value of PACKAGES_ENV for this process's installed plugins."""
    reg = registry or REGISTRY
    return ",".join(f"{p.kind}:{p.name}={p.package} {p.version}" for kind in KINDS
                    for p in reg.installed()[kind].values())


def unknown_text(kind: str, name: str, choices: tuple[str, ...]) -> str:
    """Why ``name`` is not a choice, with the nearest one and where plugins come from."""
    import os

    given = dict(item.split("=", 1) for item in os.environ.get(PACKAGES_ENV, "").split(",")
                 if "=" in item)
    if f"{kind}:{name}" in given:
        return (f"{name!r} is the {kind} of the package {given[f'{kind}:{name}']} on the "
                "launching host, which is not installed on this one")
    near = difflib.get_close_matches(name, choices, n=1)
    hint = f" (did you mean {near[0]!r}?)" if near else ""
    return (f"{name!r} is not one of {', '.join(choices)}{hint}; a plugin {kind} is "
            f"registered by ah.register_{kind} or by an installed package's entry "
            f"point in group {GROUPS[kind]}: is that package installed on this host?")


def setting_key(kind: str) -> str:
    """The scenario key that chooses a ``kind`` (``fleet.controller``, ...)."""
    return _KEYS[kind]


# The registry of this process: plugins are per process, like the modules
# Python has imported; a script adds to it, installed packages are read lazily.
REGISTRY = Registry()
