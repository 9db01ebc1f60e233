"""Scenario schema: every bad input is a one-line error naming file, key and value."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

from auvhunt.scenarios.schema import ScenarioError, describe, from_dict, load, to_dict
from tests.conftest import DYNAMIC, ROOT, STATIC, write


def _error(path: Path, *overrides: str) -> str:
    with pytest.raises(ScenarioError) as exc:
        load(path, list(overrides))
    msg = str(exc.value)
    assert "\n" not in msg
    return msg


def test_presets_load_with_table1_values() -> None:
    sc = load(STATIC)
    assert (sc.fleet.count, sc.fleet.sensing_range_m, sc.fleet.max_speed_mps,
            sc.fleet.min_speed_mps) == (8, 10.0, 3.0, 0.1)
    assert (sc.target.start_m, sc.target.sensing_range_m, sc.target.escape_speed_mps) == (
        [100.0, 110.0], 20.0, 1.697)
    assert sc.target.cruise_velocity_mps == [-0.3, -0.5]
    assert sc.controller.hap_iapf.obstacle_range_m == 8.0
    assert sc.task.hunt_radius_m == 10.0
    assert [o.center_m for o in sc.obstacles] == [[80.0, 70.0], [80.0, 90.0]]
    dyn = load(DYNAMIC)
    speeds = sorted(round((o.velocity_mps[0] ** 2 + o.velocity_mps[1] ** 2) ** 0.5, 3)
                    for o in dyn.obstacles)
    assert speeds == [0.3, 1.2]
    assert dyn.metrics.path_window == [20, 60]


def test_unknown_key_names_file_key_and_nearest(tmp_path: Path) -> None:
    p = write(tmp_path, "[fleet]\ncout = 8\n")
    msg = _error(p)
    assert str(p) in msg and "fleet.cout" in msg and "'count'" in msg


def test_misspelt_section_is_rejected(tmp_path: Path) -> None:
    msg = _error(write(tmp_path, "[flet]\ncount = 8\n"))
    assert "flet" in msg and "'fleet'" in msg


def test_misspelt_override_is_rejected() -> None:
    msg = _error(STATIC, "fleet.max_sped_mps=2")
    assert "fleet.max_sped_mps" in msg and "max_speed_mps" in msg


def test_wrong_type(tmp_path: Path) -> None:
    msg = _error(write(tmp_path, '[fleet]\ncount = "eight"\n'))
    assert "fleet.count" in msg and '"eight"' in msg and "integer" in msg


def test_negative_range(tmp_path: Path) -> None:
    msg = _error(write(tmp_path, "[fleet]\nsensing_range_m = -5.0\n"))
    assert "fleet.sensing_range_m" in msg and "-5.0" in msg


def test_vmin_above_vmax(tmp_path: Path) -> None:
    msg = _error(write(tmp_path, "[fleet]\nmin_speed_mps = 4.0\nmax_speed_mps = 3.0\n"))
    assert "fleet.min_speed_mps" in msg and "4" in msg and "3" in msg


def test_start_inside_obstacle(tmp_path: Path) -> None:
    text = "[[obstacles]]\ncenter_m = [2.0, 2.0]\nradius_m = 2.0\n"
    msg = _error(write(tmp_path, text))
    assert "obstacles[0].center_m" in msg and "[2.0, 2.0]" in msg


def test_missing_file(tmp_path: Path) -> None:
    msg = _error(tmp_path / "nope.toml")
    assert "nope.toml" in msg and "not found" in msg


def test_bad_choice_suggests(tmp_path: Path) -> None:
    msg = _error(write(tmp_path, '[fleet]\ncontroller = "hap-iaf"\n'))
    assert "fleet.controller" in msg and "'hap-iapf'" in msg


def test_not_toml(tmp_path: Path) -> None:
    msg = _error(write(tmp_path, "[fleet\ncount = 8\n"))
    assert "not valid TOML" in msg


def test_a_file_not_utf8_is_named_not_a_traceback(tmp_path: Path) -> None:
    """A record given for a scenario, or a comment in Latin-1."""
    p = tmp_path / "latin1.toml"
    p.write_bytes("# caf\u00e9\n[fleet]\ncount = 8\n".encode("latin-1"))
    msg = _error(p)
    assert str(p) in msg and "not UTF-8 text (byte 5" in msg


def test_override_changes_value_and_type_checks() -> None:
    assert load(STATIC, ["fleet.count=12"]).fleet.count == 12
    assert load(STATIC, ["fleet.controller=apf"]).fleet.controller == "apf"
    assert "fleet.count" in _error(STATIC, "fleet.count=1.5")


def test_round_trip_through_dict() -> None:
    sc = load(DYNAMIC)
    again = from_dict(to_dict(sc), sc.source)
    assert again == sc


@pytest.mark.parametrize("bad", [
    "[fleet]\nmin_speed_mps = 4.0\n",
    "[fleet]\ncount = 0\n",
    "[run]\ndt_s = 0.0\n",
    "[target]\nstart_m = [1.0]\n",
    "[metrics]\npath_window = [40, 20]\n",
    "[world.generate]\nobstacles = -2\n",                      # a negative count
    "[controller.hap-iapf]\nsweep_spacing_m = 4.0\nsweep_speed_mps = 3.0\n",  # >= V_max
    "[world.generate]\nobstacles = 150\nradius_m = [2.0, 6.0]\n",  # cannot fit
    "[world.generate]\nobstacles = 3\nclearance_m = 1.0\n",   # on the start grid
    "[world.generate]\nobstacles = 3\nradius_m = [3.0, 1.0]\n",
])
@pytest.mark.process
def test_cli_validate_bad_input_is_one_line_exit_2(tmp_path: Path, bad: str) -> None:
    p = write(tmp_path, bad)
    r = subprocess.run([sys.executable, "-m", "auvhunt", "validate", str(p)],
                       capture_output=True, text=True, timeout=60, cwd=ROOT)
    assert r.returncode == 2
    assert "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and str(p) in r.stderr


def test_every_key_is_documented() -> None:
    doc = (ROOT / "docs" / "scenarios.md").read_text(encoding="utf-8")
    documented = set(re.findall(r"^\| `([^`]+)` \|", doc, flags=re.M))
    keys = {row[0] for row in describe()}
    assert keys == documented, f"missing {keys - documented}, stale {documented - keys}"


def test_an_error_in_a_value_an_override_set_names_the_override() -> None:
    """The value is not in the file: the error says where it came from."""
    with pytest.raises(ScenarioError, match=r"paper_static.toml with --set fleet.cuont=8: "
                       r"fleet.cuont: unknown key \(did you mean 'count'\?\)"):
        load(STATIC, ["fleet.cuont=8"])
    with pytest.raises(ScenarioError, match=r"with --set fleet.start_positions_m=\[\[0, 0\]\]: "
                       r"fleet.start_positions_m: 1 positions"):
        load(STATIC, ["fleet.start_positions_m=[[0, 0]]"])


def test_a_cross_field_error_names_the_overrides_behind_it() -> None:
    """A check between keys names the overrides of the keys it read, whether
    its message names them or not, and no other override."""
    with pytest.raises(ScenarioError, match=r"^\S*paper_static.toml with --set "
                       r"fleet.max_speed_mps=0.05: fleet.min_speed_mps: V_min 0.1 exceeds "
                       r"fleet.max_speed_mps 0.05$"):
        load(STATIC, ["fleet.count=8", "fleet.max_speed_mps=0.05"])
    with pytest.raises(ScenarioError, match=r"^\S*paper_static.toml with --set "
                       r"fleet.body_radius_m=3 and --set fleet.safety_barrier=true: "
                       r"obstacles\[0\].radius_m: 2 m is no larger than a hull \(3 m\)"):
        load(STATIC, ["run.steps=10", "fleet.body_radius_m=3", "fleet.safety_barrier=true"])
    with pytest.raises(ScenarioError, match=r"with override fleet.max_speed_mps = 0.05: "
                       r"fleet.min_speed_mps: "):
        load(STATIC).replace({"fleet.max_speed_mps": 0.05})


def test_a_change_that_clashes_with_an_earlier_override_names_both() -> None:
    """A sweep's point on a scenario loaded with --set: the --set behind the
    other key of the check is named too, and one the check did not read is not."""
    base = load(STATIC, ["run.steps=10", "fleet.min_speed_mps=2"])
    with pytest.raises(ScenarioError, match=r"^\S*paper_static.toml with --set "
                       r"fleet.min_speed_mps=2 and --vary fleet.max_speed_mps=1: "
                       r"fleet.min_speed_mps: V_min 2 exceeds fleet.max_speed_mps 1$"):
        base.replace({"fleet.max_speed_mps": 1}, {"fleet.max_speed_mps":
                                                   "--vary fleet.max_speed_mps=1"})
    assert base.replace({"fleet.max_speed_mps": 3}).changed == {
        "run.steps": "--set run.steps=10", "fleet.min_speed_mps": "--set fleet.min_speed_mps=2",
        "fleet.max_speed_mps": "override fleet.max_speed_mps = 3"}


def test_an_error_in_the_files_own_value_names_the_file_alone(tmp_path: Path) -> None:
    msg = _error(write(tmp_path, "[fleet]\ncount = 0\n"), "run.steps=5")
    assert ": fleet.count: must be at least 1" in msg and "--set" not in msg


def test_a_run_name_must_be_able_to_name_a_folder() -> None:
    for bad in ("", " ", "a/b", "..", "a*b", "my run"):
        with pytest.raises(ScenarioError, match=r"run.name: .*give a name of letters, digits"):
            load(STATIC, {"run.name": bad})
    assert load(STATIC, {"run.name": "trial-3"}).run.name == "trial-3"
