"""Plugins: a researcher's own controller, estimator and channel model beside
the built-in ones, their tables, and the conformance check."""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

import auvhunt as ah
from auvhunt.agents.estimation import DeadReckoning
from auvhunt.channel.base import LOST_IMPAIRMENT, Channel, Transmission
from auvhunt.cli import main
from auvhunt.plugins import Belief, Scenario, spec
from auvhunt.scenarios.schema import ScenarioError, digest, from_dict, load, to_dict
from tests.conftest import STATIC


@dataclass(frozen=True)
class WanderConfig:
    gain: float = spec(0.4, "Gain on the offset to the believed target.", "1/s", lo=0.0)
    offsets_m: list[float] = spec([0.0, 0.0], "A fixed offset of the aim point.", "m")


class Wander:
    """Head for the believed target at a gain: the smallest real controller."""

    config = WanderConfig

    def __init__(self, sc: Scenario, rng: np.random.Generator) -> None:
        self.cfg = sc.controller.table("wander")

    def force(self, b: Belief) -> tuple[float, float]:
        dx, dy = (b.target_m - b.pos_m).tolist()
        ox, oy = self.cfg.offsets_m
        return self.cfg.gain * (dx + ox), self.cfg.gain * (dy + oy)


class NanController:
    def __init__(self, sc: Scenario, rng: np.random.Generator) -> None:
        pass

    def force(self, b: Belief) -> tuple[float, float]:
        return math.nan, 0.0


class Unseeded:
    """Draws from numpy's global generator, not the one it is given."""

    def __init__(self, sc: Scenario, rng: np.random.Generator) -> None:
        pass

    def force(self, b: Belief) -> tuple[float, float]:
        return float(np.random.normal()), float(np.random.normal())


@dataclass(frozen=True)
class SlowTrustConfig:
    horizon_s: float = spec(2.0, "Reports older than this are dropped.", "s", lo=0.0)


class SlowTrust(DeadReckoning):
    """Dead reckoning that forgets neighbours sooner."""

    config = SlowTrustConfig

    def __init__(self, agent_id: int, sc: Scenario) -> None:
        super().__init__(agent_id, sc)
        self.timeout_s = sc.estimation.table("slow-trust").horizon_s


class Deaf(Channel):
    """Every reception in range, every one lost."""

    def receptions(self, tx: Transmission) -> None:
        for r in tx.receivers:
            tx.windows[r] = (tx.start_s, tx.start_s)

    def decide(self, tx: Transmission, r: int) -> int:
        return LOST_IMPAIRMENT


@pytest.fixture
def plugins() -> Iterator[None]:
    ah.register_controller("wander", Wander)
    ah.register_controller("nan", NanController)
    ah.register_controller("unseeded", Unseeded)
    ah.register_estimator("slow-trust", SlowTrust)
    ah.register_channel("deaf", Deaf)
    yield
    for kind, name in (("controller", "wander"), ("controller", "nan"),
                       ("controller", "unseeded"), ("estimator", "slow-trust"),
                       ("channel", "deaf")):
        ah.unregister(kind, name)


def test_a_plugins_table_is_checked_by_its_config_dataclass(plugins: None) -> None:
    sc = load(STATIC, {"fleet.controller": "wander", "controller.wander.gain": 0.8})
    assert sc.controller.table("wander") == WanderConfig(gain=0.8)
    with pytest.raises(ScenarioError, match=r"paper_static.toml with override "
                       r"controller.wander.gian = 1.0: controller.wander.gian: "
                       r"unknown key \(did you mean 'gain'\?\)"):
        load(STATIC, {"controller.wander.gian": 1.0})
    with pytest.raises(ScenarioError, match="controller.wander.gain: must be at least 0"):
        load(STATIC, {"controller.wander.gain": -1.0})
    # a plugin's table name mistyped: named with its override, the nearest plugin
    with pytest.raises(ScenarioError, match=r"paper_static.toml with --set "
                       r"controller.wandr.gain=2: controller.wandr: unknown key \(did you "
                       r"mean 'wander'\?\)"):
        load(STATIC, ["controller.wandr.gain=2"])
    with pytest.raises(ScenarioError, match=r"controller.zzz: unknown key \(no controller of "
                       r"that name is built in or installed: hap-iapf, apf, oapf, wander"):
        load(STATIC, {"controller.zzz.gain": 2.0})
    with pytest.raises(ScenarioError, match=r"controller.wander.offsets_m\[1\]: expected a "
                       "number"):
        load(STATIC, ["controller.wander.offsets_m=[1, 'x']"])
    # a TOML file's table, round trip, and a digest that sees the value
    assert from_dict(to_dict(sc)) == sc
    assert digest(sc) != digest(sc.replace({"controller.wander.gain": 0.9}))


def test_the_chosen_plugins_defaults_are_part_of_the_resolved_scenario(plugins: None) -> None:
    sc = load(STATIC, {"fleet.controller": "wander"})
    assert to_dict(sc)["controller"]["wander"] == {"gain": 0.4, "offsets_m": [0.0, 0.0]}
    # a plugin nobody chose adds nothing: the built-in worlds keep their digest
    assert "wander" not in to_dict(load(STATIC))["controller"]
    # what a run says the user set (metrics.json, titles; the controller is
    # named apart): not the defaults the choice filled in
    ep = ah.run(sc, seed=1)
    assert ep.metrics["overrides"] == {} and ep.metrics["controller"] == "wander"
    set_only = ah.run(load(STATIC, ["controller.wander.gain=0.9"]), seed=1)
    assert set_only.metrics["overrides"] == {"controller.wander.gain": "0.9"}


def test_registering_plugins_changes_no_built_in_scenario() -> None:
    before = {n: digest(load(STATIC.with_name(f"{n}.toml")))
              for n in ("paper_static", "paper_dynamic", "acoustic_static")}
    ah.register_controller("wander", Wander)
    try:
        after = {n: digest(load(STATIC.with_name(f"{n}.toml"))) for n in before}
    finally:
        ah.unregister("controller", "wander")
    assert after == before


def test_an_unknown_name_names_the_choices_and_where_plugins_come_from() -> None:
    with pytest.raises(ScenarioError) as err:
        load(STATIC, {"fleet.controller": "hap-iapff"})
    text = str(err.value)
    assert "fleet.controller: 'hap-iapff' is not one of hap-iapf, apf, oapf" in text
    assert "did you mean 'hap-iapf'?" in text and "auvhunt.controllers" in text
    with pytest.raises(ScenarioError, match="channel.model: 'deaf' is not one of ideal, "
                       "acoustic"):
        load(STATIC, {"channel.model": "deaf"})
    with pytest.raises(ScenarioError, match="controller.wander: unknown key"):
        load(STATIC, {"controller.wander.gain": 1.0})  # not registered here


@pytest.mark.parametrize(("args", "message"), [
    (("wander", Wander), "built in"), (("hap-iapf", Wander), "is built in"),
    (("a.b", Wander), "without dots"), (("x", 3), "expected a class"),
])
def test_register_refuses_what_it_cannot_serve(args: tuple, message: str) -> None:
    name, cls = args
    if name == "wander":  # a config that is no dataclass, or one with a bare field
        with pytest.raises(ah.ArgumentError, match="must be a dataclass type"):
            ah.register_controller(name, cls, config=dict)

        @dataclass(frozen=True)
        class Bare:
            gain: float
            horizon_s: float = spec(2.0, "A horizon.", "s")

        with pytest.raises(ah.ArgumentError, match=r"controller 'wander': its config Bare "
                           r"gives no default for gain; a scenario may leave out any key"):
            ah.register_controller(name, cls, config=Bare)
        return
    with pytest.raises(ah.ArgumentError, match=message):
        ah.register_controller(name, cls)


def test_keys_lists_a_plugins_keys_and_the_docs_table_keeps_the_built_in_ones(
        plugins: None) -> None:
    from auvhunt.scenarios.schema import keys_markdown

    listed = ah.keys_markdown()
    assert "| `controller.wander.gain` | 1/s | `0.4` | (registered controller 'wander') " \
           "Gain on the offset to the believed target. |" in listed
    assert "`estimation.slow-trust.horizon_s`" in listed
    assert "wander" not in keys_markdown()  # docs/scenarios.md: the built-in keys
    registered = [p.name for p in ah.list_plugins("controller") if p.package is None]
    assert registered == ["wander", "nan", "unseeded"]  # installed packages may add more


def test_a_registered_controller_runs_and_its_keys_are_a_study_axis(plugins: None) -> None:
    sc = load(STATIC, {"fleet.controller": "wander"})
    ep = ah.run(sc, seed=0)
    assert ep.metrics["controller"] == "wander" and ep.metrics["steps"] > 0
    faster = ah.run(sc.replace({"controller.wander.gain": 1.5}), seed=0)
    assert faster.record.ticks_bytes() != ep.record.ticks_bytes()  # the key is read
    sw = ah.sweep(sc, vary={"controller.wander.gain": [0.4, 1.5]}, runs=2, jobs=1,
                  controllers=["wander"], progress=False)
    by_gain = {r["controller.wander.gain"]: r for r in sw.rows if r["seed"] == 0}
    assert set(by_gain) == {0.4, 1.5}  # typed values, not strings
    assert by_gain[0.4]["path_length_m"] == pytest.approx(ep.metrics["path_length_m"])
    assert by_gain[1.5]["path_length_m"] == pytest.approx(faster.metrics["path_length_m"])


def test_a_plugin_estimator_and_channel_take_their_place(plugins: None) -> None:
    ep = ah.run(load(STATIC, {"fleet.estimator": "slow-trust",
                              "estimation.slow-trust.horizon_s": 0.5}), seed=0)
    plain = ah.run(load(STATIC), seed=0)
    assert ep.record.ticks_bytes() != plain.record.ticks_bytes()
    deaf = ah.run(load(STATIC, {"channel.model": "deaf"}), seed=0).metrics["channel"]
    assert deaf["sent"] > 0 and deaf["delivered"] == 0
    assert deaf["lost_impairment"] == deaf["sent"] * 7  # every packet at every other AUV


def test_a_controller_that_gives_nan_stops_the_run_naming_it(plugins: None) -> None:
    with pytest.raises(ah.ControllerError, match=r"controller 'nan', seed 0: AUV 0 at tick "
                       r"0: force\(\) gave \(nan, 0.0\), not a finite velocity"):
        ah.run(load(STATIC, {"fleet.controller": "nan"}), seed=0)


@pytest.mark.process
def test_montecarlo_runs_the_scenario_files_own_controller_beside_the_papers(
        plugins: None, tmp_path: Path) -> None:
    """A scenario file that chooses a plugin's controller: `auvhunt
    montecarlo` without --controllers runs it beside the paper's three."""
    import csv

    text = STATIC.read_text().replace('controller = "hap-iapf"', 'controller = "wander"', 1)
    scenario = tmp_path / "wander.toml"
    scenario.write_text(text)
    out = tmp_path / "mc"
    assert main(["montecarlo", str(scenario), "--runs", "1", "--jobs", "1", "--no-progress",
                 "--out", str(out)]) == 0
    with open(out / "runs.csv", newline="") as fh:
        ran = [row["fleet.controller"] for row in csv.DictReader(fh)]
    assert ran == ["hap-iapf", "apf", "oapf", "wander"]


@pytest.mark.process
def test_a_resume_refuses_other_values_of_a_plugin_on_an_axis(plugins: None,
                                                              tmp_path: Path) -> None:
    """A plugin's controller on the controller axis: its table (defaults
    filled in) is in study.json, and a resume under other values of it (a
    new version of the package, another default) is another study."""
    import json

    @dataclass(frozen=True)
    class Bolder:
        gain: float = spec(0.9, "Gain on the offset to the believed target.", "1/s", lo=0.0)
        offsets_m: list[float] = spec([0.0, 0.0], "A fixed offset of the aim point.", "m")

    sc = load(STATIC, {"run.steps": 5})
    kw = {"runs": 1, "controllers": ["hap-iapf", "wander"], "jobs": 1, "progress": False,
          "out": tmp_path / "s"}
    ah.monte_carlo(sc, **kw)
    tables = json.loads((tmp_path / "s" / "study.json").read_text())["plugin_tables"]
    assert tables == {"controller.wander": {"gain": 0.4, "offsets_m": [0.0, 0.0]}}
    ah.unregister("controller", "wander")
    ah.register_controller("wander", Wander, Bolder)
    with pytest.raises(ah.ArgumentError, match=r"holds another study \(the plugins' tables: "
                       r"controller.wander.gain 0.4 there, 0.9 here\)"):
        ah.monte_carlo(sc, resume=True, **kw)


def test_the_cli_names_an_unknown_controller(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["run", str(STATIC), "--controller", "pursuitt"]) == 2
    err = capsys.readouterr().err
    assert "fleet.controller: 'pursuitt' is not one of hap-iapf, apf, oapf" in err
    assert len(err.strip().splitlines()) == 1


def test_the_check_counts_a_built_ins_keys_in_the_scenarios_tables() -> None:
    """A built-in's keys are the scenario's own: hap-iapf's table, or the
    section the built-in estimators share; each is documented."""
    from auvhunt.api.plugins import _keys_documented
    from auvhunt.scenarios.docs import describe
    from auvhunt.scenarios.registry import REGISTRY

    table = [r for r in describe() if r[0].startswith("controller.hap-iapf.")]
    item = _keys_documented("controller", REGISTRY.get("controller", "hap-iapf"))
    assert item.ok and item.reason == (f"built in: {len(table)} keys in "
                                       "[controller.hap-iapf] (auvhunt keys)")
    assert len(table) > 20
    kalman = _keys_documented("estimator", REGISTRY.get("estimator", "kalman"))
    assert kalman.ok and "keys in [estimation], shared by the built-in estimators" in \
        kalman.reason


def test_the_check_of_an_unknown_name_or_scenario_exits_2(
        capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    assert main(["check", "controller", "hap-iapff"]) == 2
    said = capsys.readouterr()
    assert said.out == "" and said.err.startswith(
        "auvhunt: error: 'hap-iapff' is not one of hap-iapf, apf, oapf")
    assert said.err.count("\n") == 1
    bad = tmp_path / "bad.toml"
    bad.write_text('[fleet]\ncount = "eight"\n')
    for scenario, names in ((bad, "bad.toml: fleet.count"), (tmp_path / "nope.toml", "nope.toml")):
        assert main(["check", "controller", "apf", "--scenario", str(scenario)]) == 2
        said = capsys.readouterr()
        assert said.out == "" and said.err.count("\n") == 1, said
        assert said.err.startswith("auvhunt: error: ") and names in said.err, said.err


def test_an_entry_point_with_a_built_in_name_is_ignored_and_said(
        monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    import importlib.metadata

    from auvhunt.scenarios.registry import REGISTRY

    fake = importlib.metadata.EntryPoint("apf", "auvhunt_bad:Fake", "auvhunt.controllers")
    monkeypatch.setattr(importlib.metadata, "entry_points",
                        lambda group: [fake] if group == "auvhunt.controllers" else [])
    REGISTRY.refresh()
    try:
        assert main(["plugins"]) == 0
        err = capsys.readouterr().err
        assert "controller 'apf' of package None None (entry point auvhunt_bad:Fake) is " \
            "ignored: 'apf' is a built-in's name" in err
        assert REGISTRY.get("controller", "apf").builtin  # the built-in runs
    finally:
        monkeypatch.undo()
        REGISTRY.refresh()


def test_a_launch_of_a_plugin_registered_by_script_is_refused_before_any_node(
        plugins: None, tmp_path: Path) -> None:
    """No node could find it: refused before a process starts (this test may
    start none), naming the key and where a node looks."""
    with pytest.raises(ah.ArgumentError, match=r"fleet.controller = 'wander': registered in "
                       r"this process only; a launched node finds a plugin through an "
                       r"installed package's entry point \(group auvhunt.controllers"):
        ah.launch(load(STATIC, {"fleet.controller": "wander"}), out=tmp_path / "f")
    assert not (tmp_path / "f").exists()


@pytest.mark.process
def test_the_check_fails_a_broken_plugin_with_one_line_per_item(plugins: None) -> None:
    nan = ah.check_plugin("controller", "nan", launch=False)
    assert not nan.ok
    lines = nan.text().splitlines()
    assert lines[0] == "controller 'nan': fails"
    assert lines[3].startswith("FAIL output finite and within V_max and a_max: controller "
                               "'nan', seed 0: AUV 0 at tick 0")
    assert len(lines) == 1 + 5 and all(line.startswith("FAIL") for line in lines[4:])
    unseeded = ah.check_plugin("controller", "unseeded")
    failed = {i.name: i.reason for i in unseeded.items if not i.ok}
    assert "two runs of seed 0 differ" in failed["deterministic for a seed"]
    assert "registered in this process only" in \
        failed["a launched fleet's record equals the in-process one"]
    good = ah.check_plugin("controller", "wander", launch=False)
    assert good.ok, good.text()


def test_a_node_without_a_launchers_plugin_names_the_package(
        monkeypatch: pytest.MonkeyPatch) -> None:
    from auvhunt.scenarios.registry import PACKAGES_ENV

    monkeypatch.setenv(PACKAGES_ENV, "controller:stalker=auvhunt-stalker 0.2.0")
    with pytest.raises(ScenarioError, match="fleet.controller: 'stalker' is the controller "
                       "of the package auvhunt-stalker 0.2.0 on the launching host, which "
                       "is not installed on this one"):
        load(STATIC, {"fleet.controller": "stalker"})
