"""The command line as a user runs it: real processes, real files, exit codes."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.conftest import ROOT, STATIC

pytestmark = pytest.mark.process  # every test here runs the command as a user does


def auvhunt(*args: str, timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "auvhunt", *args], capture_output=True,
                          text=True, timeout=timeout, cwd=ROOT)


def test_run_writes_metrics_record_and_figure(tmp_path: Path) -> None:
    out = tmp_path / "run"
    r = auvhunt("run", str(STATIC), "--controller", "apf", "--seed", "2", "--out", str(out),
                "--set", "run.steps=30")
    assert r.returncode == 0, r.stderr
    m = json.loads((out / "metrics.json").read_text())
    assert (m["controller"], m["seed"], m["steps"]) == ("apf", 2, 30)
    assert (out / "trajectory.png").stat().st_size > 10_000
    assert "apf" in r.stdout and str(out) in r.stdout
    r = auvhunt("plot", str(out / "record.msgpack"), "--out", str(tmp_path / "fig"))
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "fig" / "detail.png").stat().st_size > 10_000


def test_montecarlo_summary(tmp_path: Path) -> None:
    out = tmp_path / "mc"
    r = auvhunt("montecarlo", str(STATIC), "--runs", "4", "--controllers", "hap-iapf,apf",
                "--jobs", "2", "--out", str(out), "--no-progress")
    assert r.returncode == 0, r.stderr
    s = json.loads((out / "summary.json").read_text())
    h = s["controllers"]["hap-iapf"]
    assert h["runs"] == 4 and 0 <= h["success_rate"] <= 1
    for key in ("completion_step", "path_length_m", "heading_deflections"):
        assert set(h[key]) >= {"mean", "median", "ci95"}
    assert set(h["min_obstacle_distance_m"]) == {"min", "mean"}
    assert set(h["compute_time_s"]) == {"total", "mean"}
    assert s["jobs"] == 2 and 0 < s["wall_time_s"] < 600
    assert f"in {s['wall_time_s']:.2f} s on 2 process(es)" in r.stdout
    md = (out / "summary.md").read_text()
    assert "| hap-iapf |" in md and "| apf |" in md and "64" in md  # paper value beside ours
    # seeds 0-3: among those the gains were chosen on, and it says so
    assert s["seeds_chosen_on"] == 4
    assert "4 of these seeds are among 0-299, which the presets' gains were chosen on" in md
    low, high = h["success_ci95"]
    assert 0 <= low <= h["success_rate"] <= high <= 1 and high - low > 0.2  # 4 runs: wide
    assert f"| hap-iapf | 4 | {h['success_rate']:.2f} [{low:.2f}, {high:.2f}] |" in md


def test_sweep_runs_every_point_of_the_grid(tmp_path: Path) -> None:
    out = tmp_path / "sweep"
    r = auvhunt("sweep", str(STATIC), "--vary", "channel.loss_probability=0,0.5",
                "--vary", "fleet.estimator=kalman,last", "--runs", "3", "--jobs", "2",
                "--set", "run.steps=60", "--out", str(out), "--no-progress")
    assert r.returncode == 0, r.stderr
    points = json.loads((out / "sweep.json").read_text())
    # axis values keep their TOML types
    assert [tuple(p["values"].values()) for p in points] == [
        (0, "kalman"), (0, "last"), (0.5, "kalman"), (0.5, "last")]
    for p in points:
        h = p["summary"]["controllers"]["hap-iapf"]
        assert h["runs"] == 3
        assert h["completion_step_censored"]["mean"] <= 60  # the fixed --set holds
        lost = h["channel"]["lost_impairment"]
        assert (lost > 0) == (p["values"]["channel.loss_probability"] == 0.5)
    # the points differ only by their values: the same seeds everywhere
    assert {p["summary"]["seeds"] for p in points} == {"0-2"}
    table = (out / "runs.csv").read_text().splitlines()
    assert len(table) == 1 + 4 * 3
    assert table[0].startswith("channel.loss_probability,fleet.estimator,fleet.controller,seed,")
    assert table[1].startswith("0,kalman,hap-iapf,0,")  # in grid order once complete
    assert table[-1].startswith("0.5,last,hap-iapf,2,")
    prov = json.loads((out / "study.json").read_text())
    assert prov["fixed_overrides"] == {"run.steps": "60"} and prov["seeds"] == [0, 1, 2]
    assert prov["runs_done"] == prov["runs_total"] == 12 and prov["finished"]
    assert "--vary channel.loss_probability=0,0.5" in prov["command"]
    md = (out / "sweep.md").read_text()
    assert md.count("| hap-iapf | 3 |") == 4 and "| 0.5 | last |" in md
    assert (out / "sweep.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert f"{out}/sweep.png" in r.stdout and "ran 12 run(s)" in r.stdout


def test_a_controller_axis_runs_each_controller(tmp_path: Path) -> None:
    out = tmp_path / "c"
    r = auvhunt("sweep", str(STATIC), "--vary", "fleet.controller=hap-iapf,apf", "--runs",
                "2", "--set", "run.steps=41", "--out", str(out), "--no-progress")
    assert r.returncode == 0, r.stderr
    rows = list(csv.DictReader((out / "runs.csv").open()))
    assert [(x["fleet.controller"], x["controller"]) for x in rows] == [
        ("hap-iapf", "hap-iapf"), ("hap-iapf", "hap-iapf"), ("apf", "apf"), ("apf", "apf")]
    paths = {x["controller"]: x["path_length_m"] for x in rows if x["seed"] == "0"}
    assert paths["hap-iapf"] != paths["apf"]  # different runs, not the same one twice
    one = auvhunt("sweep", str(STATIC), "--vary", "fleet.estimator=last", "--runs", "1",
                  "--set", "run.steps=20", "--out", str(tmp_path / "one"), "--no-progress")
    assert one.returncode == 0 and "note: --vary fleet.estimator has one value" in one.stderr
    # --set fleet.controller counts when nothing varies it
    m = auvhunt("montecarlo", str(STATIC), "--runs", "2", "--set", "fleet.controller=apf",
                "--set", "run.steps=40", "--out", str(tmp_path / "m"), "--no-progress")
    assert m.returncode == 0, m.stderr
    assert {x["controller"] for x in csv.DictReader((tmp_path / "m" / "runs.csv").open())} == {
        "apf"}


def test_sweep_figure_draws_a_line_per_other_value_over_the_first_axis() -> None:
    from auvhunt.studies.plots import sweep_series

    def point(loss: str, est: str, c: dict) -> dict:
        return {"values": {"channel.loss_probability": loss, "fleet.estimator": est},
                "summary": {"controllers": c}}

    def ctl(rate: float, capture: float) -> dict:
        return {"success_rate": rate, "success_ci95": [rate / 2, (1 + rate) / 2],
                "completion_step_censored": {"mean": capture,
                                             "ci95": [capture - 1, capture + 1]}}

    rows = [point("0", "kalman", {"hap-iapf": ctl(0.9, 70)}),
            point("0", "last", {"hap-iapf": ctl(0.2, 95)}),
            point("0.5", "kalman", {"hap-iapf": ctl(0.6, 85)}),
            point("0.5", "last", {"hap-iapf": ctl(0.0, 100)})]
    xs, lines = sweep_series(rows, ["channel.loss_probability", "fleet.estimator"])
    assert xs == ["0", "0.5"]
    assert list(lines) == ["estimator kalman", "estimator last"]
    assert [(p["x"], p["success"], p["capture"]) for p in lines["estimator last"]] == [
        ("0", 0.2, 95), ("0.5", 0.0, 100)]
    assert lines["estimator kalman"][1]["success_ci95"] == [0.3, 0.8]
    # two controllers on one axis: a line per controller
    two = [{"values": {"fleet.estimator": e},
            "summary": {"controllers": {"hap-iapf": ctl(0.9, 70), "apf": ctl(0.1, 98)}}}
           for e in ("last", "kalman")]
    xs, lines = sweep_series(two, ["fleet.estimator"])
    assert xs == ["last", "kalman"] and list(lines) == ["hap-iapf", "apf"]
    # a numeric axis typed out of order is drawn in order, not as a zigzag
    zig = [point(v, "kalman", {"hap-iapf": ctl(r, 80)}) for v, r in
           ((0.5, 0.2), (0, 0.9), (0.25, 0.6))]
    xs, lines = sweep_series(zig, ["channel.loss_probability", "fleet.estimator"])
    assert xs == ["0", "0.25", "0.5"]
    assert [p["success"] for p in lines["estimator kalman"]] == [0.9, 0.6, 0.2]


def test_sweep_values_with_commas_inside_brackets() -> None:
    from auvhunt.studies.study import grid
    from auvhunt.studies.sweep import split_values

    assert split_values("[100.0, 110.0],[150.0, 150.0]") == ["[100.0, 110.0]",
                                                            "[150.0, 150.0]"]
    assert split_values("0, 0.1 ,0.3") == ["0", "0.1", "0.3"]
    assert grid([("a", [1, 2]), ("b", ["x"])]) == [{"a": 1, "b": "x"}, {"a": 2, "b": "x"}]


def _no_wall_time(obj: object) -> object:
    """``obj`` without its compute_time_s entries (wall-clock, not results)."""
    if isinstance(obj, dict):
        return {k: _no_wall_time(v) for k, v in obj.items() if k != "compute_time_s"}
    if isinstance(obj, list):
        return [_no_wall_time(v) for v in obj]
    return obj


def _table(out: Path) -> list[dict[str, str]]:
    """runs.csv's rows without the wall-clock column, sorted."""
    rows = [{k: v for k, v in r.items() if k != "compute_time_s"}
            for r in csv.DictReader((out / "runs.csv").open())]
    return sorted(rows, key=lambda r: sorted(r.items()))


@pytest.mark.timing
def test_a_second_writer_into_a_running_study_exits_2_and_changes_nothing(
        tmp_path: Path) -> None:
    """`auvhunt sweep A --out cc & auvhunt sweep A --out cc --resume`: the
    second is refused with the first's PID; the first's table is whole."""
    args = ["sweep", str(STATIC), "--vary", "channel.loss_probability=0,0.3", "--runs", "30",
            "--jobs", "1", "--no-progress", "--out", str(tmp_path / "cc")]
    first = subprocess.Popen([sys.executable, "-m", "auvhunt", *args], cwd=ROOT,
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        lock = tmp_path / "cc" / "study.lock"
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and first.poll() is None:
            if lock.exists() and lock.read_text().strip():
                break
            time.sleep(0.02)
        assert first.poll() is None, "the first sweep ended before the second began"
        second = auvhunt(*args, "--resume", timeout=120)
        out, err = first.communicate(timeout=300)
    finally:
        if first.poll() is None:
            first.kill()
            first.communicate()
    assert second.returncode == 2 and f"another run (pid {first.pid})" in second.stderr
    assert len(second.stderr.strip().splitlines()) == 1
    assert first.returncode == 0, err
    table = _table(tmp_path / "cc")
    assert len(table) == 60 and len({(r["channel.loss_probability"], r["seed"])
                                     for r in table}) == 60


@pytest.mark.timing
def test_an_interrupted_sweep_resumes_into_the_uninterrupted_table(tmp_path: Path) -> None:
    args = ["sweep", str(STATIC), "--vary", "channel.loss_probability=0,0.3",
            "--vary", "fleet.estimator=kalman,last", "--runs", "6", "--jobs", "2",
            "--no-progress"]
    cut = tmp_path / "cut"
    # its own process group, as a terminal's foreground job: Ctrl-C reaches
    # the workers too
    p = subprocess.Popen([sys.executable, "-m", "auvhunt", *args, "--out", str(cut)],
                         cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         start_new_session=True)
    try:
        table = cut / "runs.csv"
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and p.poll() is None:  # a few runs in, not all
            if table.exists() and len(table.read_text().splitlines()) > 6:
                break
            time.sleep(0.02)
        os.killpg(p.pid, signal.SIGINT)
        _, err = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
            p.communicate()
    assert p.returncode == 130, err
    assert f"in {cut}/runs.csv" in err and "--resume" in err
    assert "Traceback" not in err and err.count("\n") == 1, err  # the workers say nothing
    before = (cut / "runs.csv").read_bytes()
    n_before = len(_table(cut))
    assert 5 <= n_before < 24
    prov = json.loads((cut / "study.json").read_text())  # the command's end and its rows
    assert prov["runs_done"] == n_before and prov["finished"] is None
    assert prov["history"][-1]["cut_short"] is True and prov["history"][-1]["finished"]
    # the same command again, without --resume: refused, nothing touched
    again = auvhunt(*args, "--out", str(cut))
    assert again.returncode == 2 and "--resume" in again.stderr
    assert len(again.stderr.strip().splitlines()) == 1
    assert (cut / "runs.csv").read_bytes() == before
    # a cut study can be drawn as it is
    fig = auvhunt("plot", str(cut), "--out", str(tmp_path / "fig"))
    assert fig.returncode == 0 and f"partial: {n_before} of 24 runs" in fig.stdout
    # --resume runs only what is missing, into the table a whole sweep writes
    done = auvhunt(*args, "--out", str(cut), "--resume")
    assert done.returncode == 0, done.stderr
    assert f"ran {24 - n_before} run(s); {n_before} were in the table already" in done.stdout
    whole = tmp_path / "whole"
    assert auvhunt(*args, "--out", str(whole)).returncode == 0
    assert _table(cut) == _table(whole)
    assert _no_wall_time(json.loads((cut / "sweep.json").read_text())) == _no_wall_time(
        json.loads((whole / "sweep.json").read_text()))
    # --force starts again
    forced = auvhunt(*args[:-3], "--runs", "1", "--jobs", "1", "--out", str(cut), "--force")
    assert forced.returncode == 0 and len(_table(cut)) == 4


def test_bad_input_keeps_earlier_results(tmp_path: Path) -> None:
    out = tmp_path / "run"
    assert auvhunt("run", str(STATIC), "--out", str(out), "--set", "run.steps=5").returncode == 0
    before = (out / "metrics.json").read_bytes()
    r = auvhunt("run", str(STATIC), "--out", str(out), "--set", "fleet.count=-1")
    assert r.returncode == 2
    assert (out / "metrics.json").read_bytes() == before


def test_output_cut_by_a_closed_pipe_is_no_error(tmp_path: Path) -> None:
    """`auvhunt run ... | head -1`: the reader is gone before the summary is
    printed (here at once, `| true`); no traceback, exit 0, files written."""
    r = subprocess.run(["bash", "-c", f"set -o pipefail; {sys.executable} -m auvhunt run "
                        f"{STATIC} --out {tmp_path / 'r'} | true"],
                       capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert (r.returncode, r.stderr) == (0, "")
    assert (tmp_path / "r" / "metrics.json").exists()


def test_an_in_process_run_says_it_ignores_the_realtime_clock(tmp_path: Path) -> None:
    r = auvhunt("run", str(STATIC), "--set", "run.clock=realtime", "--set", "run.steps=5",
                "--out", str(tmp_path / "run"))
    assert r.returncode == 0, r.stderr
    assert 'run.clock = "realtime" applies to `auvhunt launch`' in r.stderr
    r = auvhunt("run", str(STATIC), "--set", "run.steps=5", "--out", str(tmp_path / "ls"))
    assert r.returncode == 0 and "run.clock" not in r.stderr
