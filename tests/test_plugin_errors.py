"""A plugin that goes wrong: a force() that raises or gives no velocity, a
class without its kind's methods, a config field a scenario cannot set, a
key that is not there. Each is named (controller, seed, AUV, tick; file,
key, value), and a study keeps the runs it finished."""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest

import auvhunt as ah
from auvhunt.plugins import Belief, Scenario, spec
from auvhunt.scenarios.schema import ScenarioError, from_dict, load, to_dict
from tests.cli_inproc import _keep_warnings, cli_run  # noqa: F401 (an autouse fixture)
from tests.conftest import STATIC
from tests.test_plugins import plugins  # noqa: F401 (the fixture: wander and the others)


class Broken:
    """A controller whose force() gives what ``Broken.out`` says, or raises."""

    out: object = None

    def __init__(self, sc: Scenario, rng: np.random.Generator) -> None:
        pass

    def force(self, b: Belief) -> object:
        if isinstance(Broken.out, str) and Broken.out == "raise":
            raise ZeroDivisionError("my bug\non two lines")
        return Broken.out


@pytest.mark.parametrize(("out", "said"), [
    ("raise", r"force\(\) raised ZeroDivisionError: my bug on two lines$"),
    ((1.0, 2.0, 3.0), r"force\(\) gave \(1.0, 2.0, 3.0\), not a finite velocity"),
    (None, r"force\(\) gave None, not a finite velocity"),
    (("1", "2"), r"force\(\) gave \('1', '2'\), not a finite velocity"),
    (np.zeros((2, 1)), r"force\(\) gave array\(\[\[0.\], \[0.\]\]\), not a"),
])
def test_a_controller_that_raises_or_gives_no_velocity_is_named(
        out: object, said: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Whatever a plugin's force() does wrong, the error names the
    controller, the seed, the AUV and the tick; the command line says it in
    one line (exit 1: the controller's code, not the input)."""
    monkeypatch.setattr(Broken, "out", out)
    ah.register_controller("broken", Broken)
    try:
        with pytest.raises(ah.ControllerError, match=r"controller 'broken', seed 3: AUV 0 at "
                           r"tick 0: " + said):
            ah.run(load(STATIC, {"fleet.controller": "broken"}), seed=3)
        r = cli_run("run", str(STATIC), "--controller", "broken", "--out",
                    str(tmp_path / "run"))
        err = r.stderr
        assert r.returncode == 1
        assert err.startswith("auvhunt: error: controller 'broken', seed 0: AUV 0 at tick 0")
        assert err.count("\n") == 1 and "Traceback" not in err
    finally:
        ah.unregister("controller", "broken")


def test_a_controller_that_fails_to_be_made_or_gives_a_speed_beyond_floats_is_named(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A plugin's constructor that raises, and a velocity whose components
    are finite but whose speed is not: one line naming the controller, the
    seed and the AUV, exit 1, as a force() that raises."""
    class Unmade(Broken):
        def __init__(self, sc: Scenario, rng: np.random.Generator) -> None:
            raise ValueError("no such mode")

    ah.register_controller("unmade", Unmade)
    ah.register_controller("broken", Broken)
    monkeypatch.setattr(Broken, "out", (1e308, 1e308))
    try:
        r = cli_run("run", str(STATIC), "--controller", "unmade", "--out", str(tmp_path / "a"))
        assert r.returncode == 1 and r.stderr == (
            "auvhunt: error: controller 'unmade', seed 0: AUV 0: making it raised "
            "ValueError: no such mode\n"), r.stderr
        with pytest.raises(ah.ControllerError, match=r"AUV 0 at tick 0: force\(\) gave "
                           r"\(1e\+308, 1e\+308\), not a finite velocity"):
            ah.run(load(STATIC, {"fleet.controller": "broken"}), seed=3)
    finally:
        ah.unregister("controller", "unmade")
        ah.unregister("controller", "broken")


class Writer(Broken):
    """Changes its belief in place after it has its answer."""

    def force(self, b: Belief) -> object:
        b.pos_m += 0.5
        return (0.0, 0.0)


def test_a_controller_that_changes_its_belief_in_place_is_named() -> None:
    """The arrays a plugin is given are read-only: changing one would change
    what its AUV steers and reports by (and in-process the target fix every
    AUV shares), silently; now it is an error naming the controller."""
    ah.register_controller("writer", Writer)
    try:
        with pytest.raises(ah.ControllerError, match=r"controller 'writer', seed 0: AUV 0 at "
                           r"tick 0: force\(\) raised ValueError: .*read-only"):
            ah.run(load(STATIC, {"fleet.controller": "writer"}))
    finally:
        ah.unregister("controller", "writer")


@pytest.mark.process  # the study's worker pool
def test_a_study_whose_controller_fails_keeps_its_runs_and_says_how_to_complete_it(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(Broken, "out", "raise")
    ah.register_controller("broken", Broken)
    try:
        args = ["montecarlo", str(STATIC), "--controllers", "hap-iapf,broken", "--seeds",
                "0-3", "--jobs", "2", "--no-progress", "--out", str(tmp_path / "mc"),
                "--set", "run.steps=5"]
        r = cli_run(*args)
        err = r.stderr
        assert r.returncode == 1 and err.startswith("auvhunt: error: controller 'broken', "
                                                    "seed "), err
        assert "force() raised ZeroDivisionError: my bug on two lines" in err
        assert "finished run(s) kept in" in err and "--resume completes the study" in err
        assert err.count("\n") == 1 and "Traceback" not in err
        monkeypatch.setattr(Broken, "out", (0.0, 0.0))  # mended
        assert cli_run(*args, "--resume").returncode == 0
        rows = (tmp_path / "mc" / "runs.csv").read_text().splitlines()
        assert len(rows) == 1 + 2 * 4  # the header, both controllers on the 4 seeds
    finally:
        ah.unregister("controller", "broken")


def test_a_class_without_the_methods_of_its_kind_is_refused() -> None:
    class NoForce:
        def __init__(self, sc: Scenario, rng: np.random.Generator) -> None:
            pass

    with pytest.raises(ah.ArgumentError, match=r"controller 'noforce': NoForce has no "
                       r"force\(\) \(every controller needs force\(\)\)"):
        ah.register_controller("noforce", NoForce)
    with pytest.raises(ah.ArgumentError, match=r"estimator 'nothing': NoForce has no "
                       r"update\(\), neighbours\(\), target\(\)"):
        ah.register_estimator("nothing", NoForce)


@pytest.mark.usefixtures("plugins")
def test_an_unknown_key_with_no_near_one_says_where_the_keys_are() -> None:
    with pytest.raises(ScenarioError, match=r"run.zzzzqq: unknown key \(the keys here: name, "
                       r"seed, steps"):
        load(STATIC, {"run.zzzzqq": 1})
    with pytest.raises(ScenarioError, match=r"controller.wander.lookahead_m: unknown key "
                       r"\(the keys here: gain, offsets_m\)"):
        load(STATIC, {"controller.wander.lookahead_m": 1})
    with pytest.raises(ScenarioError, match=r"fleet.zzzzqq: unknown key \(`auvhunt keys` "
                       r"lists every key"):
        load(STATIC, {"fleet.zzzzqq": 1})


@dataclass(frozen=True)
class PointConfig:
    aim_m: tuple[float, float] = spec((0.0, 0.0), "A point to head for.", "m", lo=-100.0)
    offsets_m: tuple[float, ...] = spec((), "Offsets, any number of them.", "m")
    cap_mps: float | None = field(default=None, metadata={"doc": "A speed cap, or none.",
                                                          "unit": "m/s", "lo": 0.0})


class Point:
    config = PointConfig

    def __init__(self, sc: Scenario, rng: np.random.Generator) -> None:
        self.cfg = sc.controller.table("point")

    def force(self, b: Belief) -> tuple[float, float]:
        return tuple((np.asarray(self.cfg.aim_m) - b.pos_m).tolist())  # type: ignore[return-value]


def test_a_plugins_tuple_and_optional_fields_are_checked_as_a_scenario_gives_them(
        tmp_path: Path) -> None:
    ah.register_controller("point", Point)
    try:
        sc = load(STATIC, ["fleet.controller=point", "controller.point.aim_m=[60, 70]",
                           "controller.point.cap_mps=2"])
        cfg = sc.controller.table("point")
        assert cfg.aim_m == (60.0, 70.0) and cfg.cap_mps == 2.0
        assert from_dict(to_dict(sc)) == sc
        assert load(STATIC, ["fleet.controller=point"]).controller.table("point").cap_mps is None
        for given, said in (("3", "aim_m: expected a list, got 3"),
                            ("'abc'", 'aim_m: expected a list, got "abc"'),
                            ("[1, 2, 3]", "aim_m: expected a list of 2 values, got [1, 2, 3]"),
                            ("[1, 'x']", "aim_m[1]: expected a number"),
                            ("[-200, 0]", "aim_m[0]: must be at least -100")):
            with pytest.raises(ScenarioError, match=re.escape(f"controller.point.{said}")):
                load(STATIC, [f"controller.point.aim_m={given}"])
        with pytest.raises(ScenarioError, match=re.escape(
                "controller.point.offsets_m: expected a list, got 3")):
            load(STATIC, ["controller.point.offsets_m=3"])
        # left at its None, the field is not written: the default comes back,
        # in the round trip and in the file a launch gives its nodes
        from auvhunt.fleet.launcher import write_scenario

        plain = load(STATIC, ["fleet.controller=point"])
        assert from_dict(to_dict(plain)) == plain
        write_scenario(plain, tmp_path / "scenario.toml")
        assert to_dict(load(tmp_path / "scenario.toml")) == to_dict(plain)
        assert load(tmp_path / "scenario.toml").controller.table("point").cap_mps is None
        with pytest.raises(ScenarioError, match=r"controller.point.cap_mps: expected a "
                           r'number, got "hello"'):
            load(STATIC, ["controller.point.cap_mps='hello'"])
        with pytest.raises(ScenarioError, match=r"controller.point.cap_mps: must be at least 0"):
            load(STATIC, ["controller.point.cap_mps=-1"])
        ep = ah.run(load(STATIC, ["fleet.controller=point", "controller.point.aim_m=[60, 70]",
                                  "run.steps=3"]))
        assert len(ep.record.ticks) == 4
    finally:
        ah.unregister("controller", "point")


def test_a_config_field_a_scenario_cannot_set_is_refused_at_registration() -> None:
    @dataclass(frozen=True)
    class Odd:
        table: dict = field(default_factory=dict)
        gain: float = spec(1.0, "A gain.", "1/s")

    with pytest.raises(ah.ArgumentError, match=r"controller 'odd': its config Odd has fields "
                       r"a scenario cannot set: table \(<class 'dict'>\)"):
        ah.register_controller("odd", Point, config=Odd)


def test_an_installed_class_without_its_kinds_methods_is_refused_by_name(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """An entry point whose class has no force(): the package's plugin is
    named with what it lacks when a scenario asks for it."""
    import importlib.metadata

    from auvhunt.scenarios.registry import REGISTRY

    (tmp_path / "auvhunt_noforce.py").write_text(
        "class NoForce:\n    def __init__(self, sc, rng):\n        pass\n", encoding="utf-8")
    monkeypatch.syspath_prepend(str(tmp_path))
    fake = importlib.metadata.EntryPoint("noforce", "auvhunt_noforce:NoForce",
                                         "auvhunt.controllers")
    monkeypatch.setattr(importlib.metadata, "entry_points",
                        lambda group: [fake] if group == "auvhunt.controllers" else [])
    REGISTRY.refresh()
    try:
        with pytest.raises(ScenarioError, match=r"fleet.controller: controller 'noforce' "
                           r"\(package None, entry point auvhunt_noforce:NoForce\): cannot "
                           r"load: controller 'noforce': NoForce has no force\(\)"):
            load(STATIC, {"fleet.controller": "noforce"})
    finally:
        monkeypatch.undo()
        REGISTRY.refresh()
