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
from auvhunt.cli import main
from auvhunt.plugins import Belief, Scenario, spec
from auvhunt.scenarios.schema import ScenarioError, from_dict, load, to_dict
from tests.conftest import STATIC
from tests.test_plugins import plugins  # noqa: F401 (the fixture: wander and the others)


class Broken:
    """A controller whose force() gives what ``Broken.out`` says, or raises."""

    out: object = None

    def __init__(self, sc: Scenario, rng: np.random.Generator) -> None:
        pass

    def force(self, b: Belief) -> object:
        if isinstance(Broken.out, str) and Broken.out == "raise":
            raise ZeroDivisionError("my bug")
        return Broken.out


@pytest.mark.parametrize(("out", "said"), [
    ("raise", r"force\(\) raised ZeroDivisionError: my bug"),
    ((1.0, 2.0, 3.0), r"force\(\) gave \(1.0, 2.0, 3.0\), not a finite velocity"),
    (None, r"force\(\) gave None, not a finite velocity"),
    (("1", "2"), r"force\(\) gave \('1', '2'\), not a finite velocity"),
    (np.zeros((2, 1)), r"force\(\) gave array\(\[\[0.\], \[0.\]\]\), not a"),
])
def test_a_controller_that_raises_or_gives_no_velocity_is_named(
        out: object, said: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    """Whatever a plugin's force() does wrong, the error names the
    controller, the seed, the AUV and the tick; the command line says it in
    one line (exit 1: the controller's code, not the input)."""
    monkeypatch.setattr(Broken, "out", out)
    ah.register_controller("broken", Broken)
    try:
        with pytest.raises(ah.ControllerError, match=r"controller 'broken', seed 3: AUV 0 at "
                           r"tick 0: " + said):
            ah.run(load(STATIC, {"fleet.controller": "broken"}), seed=3)
        assert main(["run", str(STATIC), "--controller", "broken", "--out",
                     str(tmp_path / "run")]) == 1
        err = capsys.readouterr().err
        assert err.startswith("auvhunt: error: controller 'broken', seed 0: AUV 0 at tick 0")
        assert err.count("\n") == 1 and "Traceback" not in err
    finally:
        ah.unregister("controller", "broken")


@pytest.mark.process  # the study's worker pool
def test_a_study_whose_controller_fails_keeps_its_runs_and_says_how_to_complete_it(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.setattr(Broken, "out", "raise")
    ah.register_controller("broken", Broken)
    try:
        args = ["montecarlo", str(STATIC), "--controllers", "hap-iapf,broken", "--seeds",
                "0-3", "--jobs", "2", "--no-progress", "--out", str(tmp_path / "mc"),
                "--set", "run.steps=5"]
        assert main(args) == 1
        err = capsys.readouterr().err
        assert err.startswith("auvhunt: error: controller 'broken', seed "), err
        assert "force() raised ZeroDivisionError: my bug" in err
        assert "finished run(s) kept in" in err and "--resume completes the study" in err
        assert err.count("\n") == 1 and "Traceback" not in err
        monkeypatch.setattr(Broken, "out", (0.0, 0.0))  # mended
        assert main([*args, "--resume"]) == 0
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
    cap_mps: float | None = field(default=None, metadata={"doc": "A speed cap, or none.",
                                                          "unit": "m/s", "lo": 0.0})


class Point:
    config = PointConfig

    def __init__(self, sc: Scenario, rng: np.random.Generator) -> None:
        self.cfg = sc.controller.table("point")

    def force(self, b: Belief) -> tuple[float, float]:
        return tuple((np.asarray(self.cfg.aim_m) - b.pos_m).tolist())  # type: ignore[return-value]


def test_a_plugins_tuple_and_optional_fields_are_checked_as_a_scenario_gives_them() -> None:
    ah.register_controller("point", Point)
    try:
        sc = load(STATIC, ["fleet.controller=point", "controller.point.aim_m=[60, 70]",
                           "controller.point.cap_mps=2"])
        cfg = sc.controller.table("point")
        assert cfg.aim_m == (60.0, 70.0) and cfg.cap_mps == 2.0
        assert from_dict(to_dict(sc)) == sc
        assert load(STATIC, ["fleet.controller=point"]).controller.table("point").cap_mps is None
        for given, said in (("3", "aim_m: expected a list of 2 values, got 3"),
                            ("'abc'", 'aim_m: expected a list of 2 values, got "abc"'),
                            ("[1, 2, 3]", "aim_m: expected a list of 2 values, got [1, 2, 3]"),
                            ("[1, 'x']", "aim_m[1]: expected a number"),
                            ("[-200, 0]", "aim_m[0]: must be at least -100")):
            with pytest.raises(ScenarioError, match=re.escape(f"controller.point.{said}")):
                load(STATIC, [f"controller.point.aim_m={given}"])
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
