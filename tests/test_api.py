"""The public Python API (auvhunt.api), as a script or a notebook uses it."""

from __future__ import annotations

import dataclasses
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

import auvhunt as ah
from auvhunt.engine import run_episode
from auvhunt.scenarios.schema import frame_airtime_s
from tests.conftest import ROOT, STATIC

ACOUSTIC = ROOT / "scenarios" / "acoustic_static.toml"


def test_load_takes_typed_overrides_and_replace_validates() -> None:
    sc = ah.load(STATIC, {"fleet.count": 12, "target.start_m": (90, 100)})
    assert sc.fleet.count == 12 and sc.target.start_m == [90.0, 100.0]
    sc2 = sc.replace({"channel.loss_probability": 0.3})
    assert sc2.channel.loss_probability == 0.3 and sc2.fleet.count == 12
    assert sc.channel.loss_probability == 0.0  # a new scenario; the old one is unchanged
    assert sc2 == ah.load(STATIC, ["fleet.count=12", "target.start_m=[90, 100]",
                                   "channel.loss_probability=0.3"])
    # a table merges key by key
    merged = sc.replace({"fleet": {"controller": "apf"}})
    assert merged.fleet.controller == "apf" and merged.fleet.count == 12


def test_replace_starts_from_the_files_values_not_the_derived_ones() -> None:
    """The TDMA slot of acoustic_static is derived from the frame's airtime:
    a replaced frame size gets its own slot, not the old one."""
    sc = ah.load(ACOUSTIC)
    big = sc.replace({"channel.frame_bytes": 64})
    assert big.channel.tdma_slot_s == pytest.approx(frame_airtime_s(big.channel) + 0.1)
    assert big.channel.tdma_slot_s > sc.channel.tdma_slot_s


@pytest.mark.parametrize("changes,key", [
    ({"fleet.cuont": 3}, "fleet.cuont: unknown key (did you mean 'count'?)"),
    ({"fleet.count": 0}, "fleet.count: must be at least 1, got 0"),
    ({"channel.loss_probability": "high"}, "channel.loss_probability: expected a number"),
    ({"fleet..count": 3}, "override 'fleet..count': expected a dotted key"),
])
def test_bad_overrides_raise_scenario_error_naming_the_key(changes: dict, key: str) -> None:
    with pytest.raises(ah.ScenarioError) as err:
        ah.load(STATIC).replace(changes)
    assert isinstance(err.value, ValueError)
    assert key in str(err.value) and "\n" not in str(err.value)


@pytest.mark.process
def test_the_cli_prints_the_apis_message(tmp_path: Path) -> None:
    with pytest.raises(ah.ScenarioError) as err:
        ah.load(STATIC, ["fleet.cuont=3"])  # as --set gives it
    r = subprocess.run([sys.executable, "-m", "auvhunt", "validate", str(STATIC), "--set",
                        "fleet.cuont=3"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2
    assert r.stderr == f"auvhunt: error: {err.value}\n"
    with pytest.raises(ah.ScenarioError, match=r"with override fleet.cuont = 3: fleet.cuont: "
                                               r"unknown key"):
        ah.load(STATIC, {"fleet.cuont": 3})  # a dict's override is named as the API's
    # a keyword's bad value is named by its flag, as the command line prints it
    with pytest.raises(ah.ScenarioError, match=r"with --seed -3: run.seed: must be at least 0"):
        ah.run(ah.load(STATIC), seed=-3)
    with pytest.raises(ah.ScenarioError, match=r"with --vary channel.los_probability=0.3: "
                                               r"channel.los_probability: unknown key"):
        ah.sweep(ah.load(STATIC), {"channel.los_probability": [0.3]}, runs=1,
                 out=tmp_path / "sweep")


def test_run_is_the_engines_episode_and_writes_nothing(tmp_path: Path,
                                                       monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    sc = ah.load(STATIC)
    ep = ah.run(sc, seed=3)
    assert ep.scenario.run.seed == 3 and ep.metrics["seed"] == 3
    engine = run_episode(dataclasses.replace(sc, run=dataclasses.replace(sc.run, seed=3)))
    assert ep.record.ticks == engine.record.ticks
    assert ep.metrics["completion_step"] == engine.completion_step is not None
    assert ep.metrics["steps"] == len(ep.record.ticks) - 1
    assert list(tmp_path.iterdir()) == []
    paths = ep.save(tmp_path / "ep")
    assert json.loads(paths[0].read_text())["completion_step"] == engine.completion_step
    assert ah.run(sc, seed=3, controller="apf").metrics["controller"] == "apf"


def test_monte_carlo_rows_and_summary() -> None:
    sc = ah.load(STATIC, {"run.steps": 41})
    mc = ah.monte_carlo(sc, runs=3, controllers=["hap-iapf", "apf"], jobs=1, progress=False)
    assert [(r["controller"], r["seed"]) for r in mc.rows] == [
        ("hap-iapf", 0), ("hap-iapf", 1), ("hap-iapf", 2), ("apf", 0), ("apf", 1), ("apf", 2)]
    row = mc.rows[4]
    m = mc.results["apf"][1]
    assert row["channel.delivered"] == m["channel"]["delivered"] > 0
    assert row["path_length_m"] == m["path_length_m"]
    assert row["formation.max_gap_deg"] == m["formation"]["max_gap_deg"]
    s = mc.summary["controllers"]["apf"]
    assert s["runs"] == 3 and mc.summary["first_seed"] == 0 and mc.summary["jobs"] == 1
    assert s["path_length_m"]["mean"] == pytest.approx(
        sum(r["path_length_m"] for r in mc.rows[3:]) / 3)
    assert "| apf | 3 |" in mc.markdown()


def test_summary_md_shows_a_median_with_its_half_and_compute_per_100_runs() -> None:
    """Completion steps of an even count of runs: the median of 72 and 73
    is 72.5 in summary.md, not 72 (round half to even)."""
    import copy

    from auvhunt.studies.montecarlo import summary_markdown

    mc = ah.monte_carlo(ah.load(STATIC), seeds=[0, 1], controllers=["hap-iapf"], jobs=1,
                        progress=False)
    summ = copy.deepcopy(mc.summary)
    steps = summ["controllers"]["hap-iapf"]["completion_step"]
    steps.update(mean=72.5, median=72.5, ci95=[71.5, 73.5])
    assert "| 72.5 (72.5) [71.5, 73.5] |" in summary_markdown(summ)
    steps.update(median=72.0)
    assert "| 72.5 (72) [71.5, 73.5] |" in summary_markdown(summ)
    # compute time per 100 runs whatever the count, as Table 4 gives its 100
    summ["controllers"]["hap-iapf"]["compute_time_s"] = {"total": 0.2, "mean": 0.1}
    text = summary_markdown(summ)
    assert "| compute s per 100 runs ours | paper |" in text
    row = next(line for line in text.splitlines() if line.startswith("| hap-iapf | 2 |"))
    assert row.endswith("| 10.000 | 119.8 |"), row
    assert "2 of these seeds are among 0-299" in text
    far = ah.monte_carlo(ah.load(STATIC),
                         seeds=[2000], controllers=["hap-iapf"], jobs=1, progress=False)
    assert far.summary["seeds_chosen_on"] == 0 and "chosen on" not in summary_markdown(
        far.summary)


@pytest.mark.parametrize("kwargs,msg", [
    ({"runs": 0}, "--runs: must be an integer of at least 1"),
    ({"jobs": -1}, "--jobs: must be an integer of at least 0"),
    ({"controllers": ["hap-iapf", "hap-iapf"]}, "names one twice"),
    ({"controllers": ["hap-iapf", ""]}, "--controllers: '' is not one of"),
    ({"controllers": "apf"}, "expected a list of names"),
])
def test_bad_study_arguments_raise_argument_error(kwargs: dict, msg: str) -> None:
    with pytest.raises(ah.ArgumentError, match=msg):
        ah.monte_carlo(ah.load(STATIC), **{"runs": 2, "progress": False, **kwargs})


@pytest.mark.process  # with out=, study.json asks git for the commit
def test_sweep_writes_nothing_unless_asked(tmp_path: Path,
                                          monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    sc = ah.load(STATIC, {"run.steps": 30})
    sw = ah.sweep(sc, vary={"channel.loss_probability": [0, 0.3]}, runs=2, jobs=1,
                  progress=False)
    assert list(tmp_path.iterdir()) == []
    assert [p["values"] for p in sw.points] == [{"channel.loss_probability": 0},
                                               {"channel.loss_probability": 0.3}]
    assert [(r["channel.loss_probability"], r["seed"]) for r in sw.rows] == [
        (0, 0), (0, 1), (0.3, 0), (0.3, 1)]
    assert sw.rows[0]["channel.lost_impairment"] == 0 < sw.rows[2]["channel.lost_impairment"]
    with pytest.raises(ah.ScenarioError, match="channel.loss_probability"):
        ah.sweep(sc, vary={"channel.loss_probability": [0.1, 1.5]}, runs=2, jobs=1)
    with pytest.raises(ah.ArgumentError, match="vary"):
        ah.sweep(sc, vary={"channel.loss_probability": 0.3}, runs=2)
    from auvhunt.studies.study import StudyNote

    with pytest.warns(StudyNote, match="fleet.estimator has one value"):
        ah.sweep(sc, vary={"fleet.estimator": ["last"]}, runs=1, jobs=1, progress=False,
                 out=tmp_path / "sw")
    assert sorted(p.name for p in (tmp_path / "sw").iterdir()) == [
        "runs.csv", "runs.parquet", "study.json", "sweep.json", "sweep.md", "sweep.png"]
    # the same rows, typed, in both tables
    import pyarrow.parquet as pq

    table = pq.read_table(tmp_path / "sw" / "runs.parquet").to_pylist()
    with pytest.warns(StudyNote):
        written = ah.sweep(sc, vary={"fleet.estimator": ["last"]}, runs=1, jobs=1,
                           progress=False).rows
    assert [r["seed"] for r in table] == [0] and table[0]["fleet.estimator"] == "last"
    assert table[0]["path_length_m"] == written[0]["path_length_m"]
    assert isinstance(table[0]["completed"], bool) and table[0]["events"] == "[]"


@pytest.mark.process  # study.json asks git for the commit
def test_reproduce_is_a_resumable_study_per_case(tmp_path: Path) -> None:
    out = tmp_path / "rp"
    index = ah.reproduce(out, runs=2, jobs=1, progress=False)
    assert index == out / "README.md" and "`CASE/study.json`" in index.read_text()
    whole = {}
    for case in ("paper_static", "paper_dynamic"):
        prov = json.loads((out / case / "study.json").read_text())
        assert prov["seeds"] == [0, 1] and prov["runs_done"] == prov["runs_total"] == 6
        assert prov["axes"] == {"fleet.controller": ["hap-iapf", "apf", "oapf"]}
        whole[case] = json.loads((out / f"{case}_summary.json").read_text())
    # a rerun into the folder is refused before anything is written
    before = (out / "paper_dynamic" / "runs.csv").read_bytes()
    with pytest.raises(ah.ArgumentError, match="paper_static: already holds a study"):
        ah.reproduce(out, runs=2, jobs=1, progress=False)
    with pytest.raises(ah.ArgumentError, match="holds another study"):
        ah.reproduce(out, runs=1, jobs=1, progress=False, resume=True)  # fewer seeds
    assert (out / "paper_dynamic" / "runs.csv").read_bytes() == before
    # cut short: the last two runs of one case lost; resume makes just those
    table = out / "paper_dynamic" / "runs.csv"
    lines = table.read_text().splitlines(keepends=True)
    table.write_text("".join(lines[:-2]))
    ah.reproduce(out, runs=2, jobs=1, progress=False, resume=True)
    assert table.read_bytes().count(b"\n") == before.count(b"\n")
    for case, summ in whole.items():
        again = json.loads((out / f"{case}_summary.json").read_text())
        for c, s in summ["controllers"].items():
            s.pop("compute_time_s"), again["controllers"][c].pop("compute_time_s")
            assert again["controllers"][c] == s


def _alive(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except FileNotFoundError:
        return False


@pytest.mark.process
def test_launch_runs_the_fleet_and_leaves_no_process(tmp_path: Path) -> None:
    sc = ah.load(STATIC, {"channel.loss_probability": 0.3})
    told: list[tuple[str, dict[str, int], bool]] = []

    def started(run_id: str, nodes: dict[str, int]) -> None:  # every node running then
        told.append((run_id, nodes, all(_alive(pid) for pid in nodes.values())))
        with pytest.raises(ah.ArgumentError, match=f"launch {run_id} is writing into it now"):
            ah.launch(sc, seed=3, out=tmp_path / "fleet", force=True)
        with pytest.raises(ah.ArgumentError, match=f"launch {run_id} is writing into it now"):
            ah.check_run_out(tmp_path / "fleet", sc, force=True)  # an in-process run's check
    stale = tmp_path / "fleet" / "logs" / "agent9.log"  # a node log of an earlier run there
    stale.parent.mkdir(parents=True)
    stale.write_text("an earlier run\n")
    fl = ah.launch(sc, seed=3, out=tmp_path / "fleet", on_start=started)
    assert told == [(fl.run_id, fl.nodes, True)]
    assert not stale.exists() and (tmp_path / "fleet" / "logs" / "world.log").exists()
    assert len(fl.nodes) == 11 and not any(_alive(pid) for pid in fl.nodes.values())
    assert fl.record.ticks == ah.run(sc, seed=3).record.ticks
    assert fl.metrics["runtime"] == "distributed" and fl.metrics["seed"] == 3
    written = json.loads((tmp_path / "fleet" / "metrics.json").read_text())
    assert written["completion_step"] == fl.metrics["completion_step"]
    # the nodes loaded what the script built, every value written out
    assert ah.load(tmp_path / "fleet" / "scenario.toml") == sc.replace({"run.seed": 3})


@pytest.mark.process
def test_a_failed_launch_raises_and_leaves_no_process(tmp_path: Path) -> None:
    from auvhunt.fleet.launcher import launch

    res = launch(ah.load(STATIC), tmp_path, start_timeout_s=2.0, skip=("channel",))
    assert res.world_rc == 1 and "missing channel" in res.errors["world"]
    assert not any(_alive(pid) for pid in res.nodes.values())
    with pytest.raises(ah.ArgumentError, match="run-id"):
        ah.launch(ah.load(STATIC), out=tmp_path / "part", nodes="agents:0-3")


@pytest.mark.process
def test_the_example_script_runs(tmp_path: Path) -> None:
    ah.certs(ah.load(STATIC), tmp_path / "certs")  # as a run of the tour before leaves
    r = subprocess.run([sys.executable, "examples/api_tour.py", str(tmp_path)], cwd=ROOT,
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert "record equal to the in-process one: True" in r.stdout
    assert "loss 0: success" in r.stdout and "hap-iapf: success" in r.stdout
    assert re.search(r"secure mode \(\d+ certificates\): record equal: True", r.stdout)


@pytest.mark.process
def test_importing_auvhunt_starts_nothing_and_leaves_matplotlib_alone() -> None:
    code = ("import sys, matplotlib; before = matplotlib.rcParams._get('backend'); "
            "import auvhunt, auvhunt.studies.plots; "
            "print(sorted(m for m in ('zenoh', 'filterpy', 'matplotlib.pyplot', 'pettingzoo', "
            "'gymnasium') "
            "if m in sys.modules), matplotlib.rcParams._get('backend') == before)")
    env = {k: v for k, v in os.environ.items() if k != "MPLBACKEND"}
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       timeout=60, env=env)
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == ["[]", "True"]


def test_every_call_the_api_doc_names_is_there() -> None:
    """Each `ah.NAME` in docs/api.md (and each name of auvhunt.__all__)
    resolves on `import auvhunt as ah`."""
    doc = (ROOT / "docs" / "api.md").read_text()
    named = set(re.findall(r"`ah\.(\w+)", doc)) | set(ah.__all__)
    missing = sorted(n for n in named if not hasattr(ah, n))
    assert not missing, missing


def test_a_summarys_intervals_stay_inside_what_the_values_can_be() -> None:
    """A 95 % interval of few, spread runs is cut at 0 for counts, at 1 for
    shares and at the run length for steps: no negative deflection count,
    no share above 1, no time to capture past the end of the run."""
    from auvhunt.studies.montecarlo import stats, summarise

    mc = ah.monte_carlo(ah.load(STATIC), seeds=[0, 1, 2], controllers=["apf"], jobs=1,
                        progress=False)
    results = [dict(m) for m in mc.results["apf"]]
    for m, deflections, no_fix in zip(results, (0.0, 0.0, 0.3), (0.95, 1.0, 0.1),
                                      strict=True):
        m["heading_deflections"] = deflections
        m["target_aoi_s"] = {**m["target_aoi_s"], "no_fix_share": no_fix}
    results[0]["completed"], results[0]["completion_step"] = True, 60
    for m in results[1:]:
        m["completed"], m["completion_step"] = False, None
    s = summarise(results, 100)  # type: ignore[arg-type]
    assert stats([0.0, 0.0, 0.3])["ci95"][0] < 0  # the plain normal interval
    assert stats([60.0, 100.0, 100.0])["ci95"][1] > 100  # the same
    assert s["completion_step_censored"]["ci95"][1] == 100.0  # failures: the run length
    assert s["heading_deflections"]["ci95"][0] == 0.0
    assert s["target_no_fix_share"]["ci95"][1] == 1.0
    assert s["heading_deflections"]["mean"] == pytest.approx(0.1)


def test_an_out_that_is_a_file_is_an_argument_error(tmp_path: Path) -> None:
    """What writes into a folder refuses a file there, or above it, by name."""
    afile = tmp_path / "afile"
    afile.write_text("mine")
    sc = ah.load(STATIC, {"run.steps": 30})
    ep = ah.run(sc)
    record = tmp_path / "record.msgpack"
    ep.record.write(record)
    calls = [(ah.check_run_out, {"sc": sc}), (ep.save, {}),
             (ah.monte_carlo, {"sc": sc, "runs": 1, "jobs": 1, "progress": False}),
             (ah.reproduce, {"runs": 1, "jobs": 1, "progress": False})]
    for out in (afile, afile / "sub"):
        for call, kw in calls:
            with pytest.raises(ah.ArgumentError, match="is a file, not a folder"):
                call(out=out, **kw)
        with pytest.raises(ah.ArgumentError, match="is a file, not a folder"):
            ah.plot_record(record, out)
    mc = ah.monte_carlo(sc, runs=1, jobs=1, progress=False)
    with pytest.raises(ah.ArgumentError, match="is a file, not a folder"):
        mc.save(afile / "sub")
    with pytest.raises(ah.ArgumentError, match="is a file, not a folder"):
        ah.export(record, afile / "x.mcap")
    assert afile.read_text() == "mine"
