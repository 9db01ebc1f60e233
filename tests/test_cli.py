"""The command line as a user runs it: real processes, real files, exit codes."""

from __future__ import annotations

import json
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
    low, high = h["success_ci95"]
    assert 0 <= low <= h["success_rate"] <= high <= 1 and high - low > 0.2  # 4 runs: wide
    assert f"| hap-iapf | 4 | {h['success_rate']:.2f} [{low:.2f}, {high:.2f}] |" in md


def test_sweep_runs_every_point_of_the_grid(tmp_path: Path) -> None:
    out = tmp_path / "sweep"
    r = auvhunt("sweep", str(STATIC), "--vary", "channel.loss_probability=0,0.5",
                "--vary", "fleet.estimator=kalman,last", "--runs", "3", "--jobs", "2",
                "--set", "run.steps=60", "--out", str(out), "--no-progress")
    assert r.returncode == 0, r.stderr
    rows = json.loads((out / "sweep.json").read_text())
    # axis values keep their TOML types
    assert [tuple(row["values"].values()) for row in rows] == [
        (0, "kalman"), (0, "last"), (0.5, "kalman"), (0.5, "last")]
    for row in rows:
        h = row["summary"]["controllers"]["hap-iapf"]
        assert h["runs"] == 3
        assert h["completion_step_censored"]["mean"] <= 60  # the fixed --set holds
        lost = h["channel"]["lost_impairment"]
        assert (lost > 0) == (row["values"]["channel.loss_probability"] == 0.5)
        assert 0 < row["wall_time_s"] < 600
    # the points differ only by their values: the same seeds everywhere
    assert {row["summary"]["first_seed"] for row in rows} == {0}
    assert len((out / "sweep.jsonl").read_text().splitlines()) == 4
    md = (out / "sweep.md").read_text()
    assert md.count("| hap-iapf | 3 |") == 4 and "| 0.5 | last |" in md
    assert (out / "sweep.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert f"{out}/sweep.png" in r.stdout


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
    assert list(lines) == ["fleet.estimator=kalman", "fleet.estimator=last"]
    assert [(p["x"], p["success"], p["capture"]) for p in lines["fleet.estimator=last"]] == [
        ("0", 0.2, 95), ("0.5", 0.0, 100)]
    assert lines["fleet.estimator=kalman"][1]["success_ci95"] == [0.3, 0.8]
    # two controllers on one axis: a line per controller
    two = [{"values": {"fleet.estimator": e},
            "summary": {"controllers": {"hap-iapf": ctl(0.9, 70), "apf": ctl(0.1, 98)}}}
           for e in ("last", "kalman")]
    xs, lines = sweep_series(two, ["fleet.estimator"])
    assert xs == ["last", "kalman"] and list(lines) == ["hap-iapf", "apf"]


def test_sweep_values_with_commas_inside_brackets() -> None:
    from auvhunt.studies.sweep import grid, split_values

    assert split_values("[100.0, 110.0],[150.0, 150.0]") == ["[100.0, 110.0]",
                                                            "[150.0, 150.0]"]
    assert split_values("0, 0.1 ,0.3") == ["0", "0.1", "0.3"]
    assert grid([("a", [1, 2]), ("b", ["x"])]) == [{"a": 1, "b": "x"}, {"a": 2, "b": "x"}]


def test_interrupted_sweep_keeps_its_finished_points(tmp_path: Path) -> None:
    out = tmp_path / "sweep"
    p = subprocess.Popen([sys.executable, "-m", "auvhunt", "sweep", str(STATIC),
                          "--vary", "channel.loss_probability=0,0.1,0.2,0.3", "--runs", "20",
                          "--out", str(out), "--no-progress"], cwd=ROOT,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        log = out / "sweep.jsonl"
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and p.poll() is None:
            if log.exists() and log.read_text().endswith("\n"):
                break
            time.sleep(0.05)
        p.send_signal(signal.SIGINT)
        _, err = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            p.kill()
            p.communicate()
    assert p.returncode == 130, err
    assert f"{out}/sweep.jsonl" in err
    rows = [json.loads(line) for line in log.read_text().splitlines()]
    assert 1 <= len(rows) < 4 and rows[0]["values"] == {"channel.loss_probability": 0}
    assert rows[0]["summary"]["controllers"]["hap-iapf"]["runs"] == 20
    # what a cut sweep found can still be drawn
    r = auvhunt("plot", str(log), "--out", str(tmp_path / "fig"))
    assert r.returncode == 0, r.stderr
    assert f"({len(rows)} points)" in r.stdout
    assert (tmp_path / "fig" / "sweep.png").read_bytes()[:4] == b"\x89PNG"


def test_sweep_checks_every_point_before_running(tmp_path: Path) -> None:
    out = tmp_path / "sweep"
    # the second value of the axis is invalid: nothing runs, nothing is written
    r = auvhunt("sweep", str(STATIC), "--vary", "channel.loss_probability=0.1,1.5",
                "--runs", "2", "--out", str(out))
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    assert "channel.loss_probability" in r.stderr and "1.5" in r.stderr
    assert str(STATIC.name) in r.stderr
    assert not out.exists()


def test_bad_arguments_exit_2_one_line(tmp_path: Path) -> None:
    cases = [
        ("montecarlo", str(STATIC), "--runs", "3", "--controllers", "hap-iapf,bogus"),
        ("montecarlo", str(STATIC), "--runs", "0"),
        ("run", str(tmp_path / "missing.toml")),
        ("run", str(STATIC), "--set", "fleet.coutn=3"),
        ("run", str(STATIC), "--set", "nonsense"),
        ("plot", str(tmp_path / "missing.msgpack")),
        ("launch", str(STATIC), "--set", "fleet.cout=3"),
        ("node", "agent", "--scenario", str(STATIC), "--run-id", "x", "--id", "99"),
        ("node", "world", "--scenario", str(tmp_path / "missing.toml"), "--run-id", "x"),
        ("sweep", str(STATIC), "--vary", "fleet.cuont=4,6"),
        ("sweep", str(STATIC), "--vary", "fleet.count"),
        ("sweep", str(STATIC)),
        ("plot", str(tmp_path / "cut.jsonl")),
        ("launch", str(STATIC), "--nodes", "agents:4-9", "--run-id", "x", "--connect",
         "tcp/127.0.0.1:7447"),
        ("launch", str(STATIC), "--nodes", "wrold", "--run-id", "x"),
        ("montecarlo", str(STATIC), "--runs", "2", "--jobs", "-1"),
        ("sweep", str(STATIC), "--vary", "fleet.estimator=last", "--jobs", "-1"),
        ("reproduce", "--runs", "2", "--jobs", "-1"),
        ("montecarlo", str(STATIC), "--runs", "2", "--controllers", "hap-iapf,"),
        ("montecarlo", str(STATIC), "--runs", "2", "--controllers", "apf,apf"),
    ]
    # a sweep log whose second line was cut mid-write: named with its line
    (tmp_path / "cut.jsonl").write_text('{"values": {}, "summary": {"controllers": {}}}\n'
                                        '{"values": {"a": ')
    for args in cases:
        r = auvhunt(*args, timeout=60)
        assert r.returncode == 2, (args, r.stderr)
        assert "Traceback" not in r.stderr
        assert len(r.stderr.strip().splitlines()) == 1, r.stderr
        if args[0] == "plot" and args[1].endswith(".jsonl"):
            assert "cut.jsonl line 2: not a sweep point" in r.stderr
        if "--jobs" in args:
            assert "--jobs: must be at least 0" in r.stderr
        if "hap-iapf," in args:
            assert "an empty name" in r.stderr


def test_bad_node_options_are_named_before_any_session_opens(tmp_path: Path) -> None:
    node = ("node", "agent", "--id", "0", "--scenario", str(STATIC), "--run-id", "x")
    cases = [
        (("--connect", "notanendpoint"), "--connect 'notanendpoint': expected PROTOCOL/ADDRESS"),
        (("--connect", "tcp/127.0.0.1"), "--connect 'tcp/127.0.0.1': expected tcp/HOST:PORT"),
        (("--listen", "tcp/127.0.0.1:70000"), "--listen 'tcp/127.0.0.1:70000'"),
        (("--cfg", "nonsense"), "--cfg 'nonsense': expected KEY:VALUE"),
        (("--cfg", 'mode:"peer"x'), "--cfg 'mode:\"peer\"x': not JSON5"),
        (("--cfg", "no/such/key:1"), "--cfg 'no/such/key:1': unknown key"),
        (("--zenoh-config", str(tmp_path / "none.json5")), f"--zenoh-config {tmp_path}"),
    ]
    for extra, message in cases:
        r = auvhunt(*node, *extra, timeout=30)
        assert r.returncode == 2, (extra, r.stderr)
        assert r.stderr.strip().splitlines() == [r.stderr.strip()], r.stderr
        assert message in r.stderr, (message, r.stderr)


def test_bad_input_keeps_earlier_results(tmp_path: Path) -> None:
    out = tmp_path / "run"
    assert auvhunt("run", str(STATIC), "--out", str(out), "--set", "run.steps=5").returncode == 0
    before = (out / "metrics.json").read_bytes()
    r = auvhunt("run", str(STATIC), "--out", str(out), "--set", "fleet.count=-1")
    assert r.returncode == 2
    assert (out / "metrics.json").read_bytes() == before


def test_help_everywhere() -> None:
    for cmd in ("run", "launch", "node", "montecarlo", "sweep", "reproduce", "validate",
                "plot", "keys"):
        r = auvhunt(cmd, "--help", timeout=60)
        assert r.returncode == 0 and "usage" in r.stdout
    # the defaults are shown
    r = auvhunt("montecarlo", "--help", timeout=60)
    flat = " ".join(r.stdout.split())
    assert "(default: 100)" in flat and "(default: hap-iapf,apf,oapf)" in flat
    assert "(default: 20.0)" in " ".join(auvhunt("launch", "--help").stdout.split())


def test_output_cut_by_a_closed_pipe_is_no_error(tmp_path: Path) -> None:
    """`auvhunt run ... | head -1`: the reader is gone before the summary is
    printed (here at once, `| true`); no traceback, exit 0, files written."""
    r = subprocess.run(["bash", "-c", f"set -o pipefail; {sys.executable} -m auvhunt run "
                        f"{STATIC} --out {tmp_path / 'r'} | true"],
                       capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert (r.returncode, r.stderr) == (0, "")
    assert (tmp_path / "r" / "metrics.json").exists()


def test_launch_in_parts_names_what_is_missing() -> None:
    """A part of a fleet spread over machines is checked before any node
    starts: the option that is wrong or missing is named with its value."""
    base = ("launch", str(STATIC), "--out", "/nonexistent/never-written")
    cases = {
        ("--nodes", "agents:4-9", "--run-id", "x", "--connect", "tcp/127.0.0.1:7447"):
            "'agents:4-9': agent ids go from 0 to 7 (fleet.count = 8)",
        ("--nodes", "agents:4-7", "--connect", "tcp/127.0.0.1:7447"): "--run-id",
        ("--nodes", "agents:4-7", "--run-id", "x"): "--connect: --nodes 'agents:4-7' has no world",
        ("--nodes", "world,channel", "--run-id", "x"): "--listen: --nodes 'world,channel' runs",
        ("--nodes", "world", "--run-id", "x", "--listen", "tcp/0.0.0.0:0"): "fixed port",
    }
    for args, words in cases.items():
        r = auvhunt(*base, *args, timeout=60)
        assert r.returncode == 2 and words in r.stderr, (args, r.stderr)


def test_an_in_process_run_says_it_ignores_the_realtime_clock(tmp_path: Path) -> None:
    r = auvhunt("run", str(STATIC), "--set", "run.clock=realtime", "--set", "run.steps=5",
                "--out", str(tmp_path / "run"))
    assert r.returncode == 0, r.stderr
    assert 'run.clock = "realtime" applies to `auvhunt launch`' in r.stderr
    r = auvhunt("run", str(STATIC), "--set", "run.steps=5", "--out", str(tmp_path / "ls"))
    assert r.returncode == 0 and "run.clock" not in r.stderr
