"""In-process runtime: determinism, golden results, the record, the hunt itself."""

from __future__ import annotations

import io
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import msgpack
import numpy as np
import pytest

import auvhunt as ah
from auvhunt.engine.record import Record
from auvhunt.scenarios.schema import load
from auvhunt.studies.metrics import path_lengths
from tests.conftest import DYNAMIC, ROOT, STATIC


def _bytes(rec: Record) -> bytes:
    buf = io.BytesIO()
    rec.write_to(buf)
    return buf.getvalue()


def test_same_seed_same_record_different_seed_differs() -> None:
    a = ah.run(load(STATIC, ["run.seed=3"])).record
    b = ah.run(load(STATIC, ["run.seed=3"])).record
    c = ah.run(load(STATIC, ["run.seed=4"])).record
    assert _bytes(a) == _bytes(b)
    assert _bytes(a) != _bytes(c)


@pytest.mark.process
def test_monte_carlo_workers_give_the_one_process_results() -> None:
    """Forked workers (their own collector setting, results back in seed
    order) change nothing but the time taken."""
    sc = load(ROOT / "scenarios" / "acoustic_static.toml", ["run.steps=30"])

    def runs(jobs: int) -> list[dict]:
        out = ah.monte_carlo(sc, 4, ["hap-iapf"], jobs=jobs, progress=False).results["hap-iapf"]
        return [{k: v for k, v in m.items() if k != "compute_time_s"} for m in out]

    one = runs(1)
    assert [m["seed"] for m in one] == [0, 1, 2, 3]
    assert runs(2) == one


def _alive(pid: int) -> bool:
    """Running (a zombie waiting for its reaper counts as ended)."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except FileNotFoundError:
        return False
    return fields[0] != "Z"


@pytest.mark.process
def test_monte_carlo_workers_end_with_their_parent() -> None:
    """A worker stuck for good (as pool replacements made during an interrupt
    were, on a lock nobody releases) ends when its parent does: the parent
    here is killed outright while its worker sleeps."""
    code = ("import multiprocessing as mp, os, time\n"
            "from auvhunt.studies.montecarlo import _worker_init\n"
            "def stuck(parent):\n"
            "    _worker_init(parent)\n"
            "    time.sleep(600)\n"
            "w = mp.get_context('fork').Process(target=stuck, args=(os.getpid(),))\n"
            "w.start()\n"
            "print(w.pid, flush=True)\n"
            "time.sleep(600)\n")
    p = subprocess.Popen([sys.executable, "-c", code], cwd=ROOT, stdout=subprocess.PIPE,
                         text=True)
    worker = 0
    try:
        assert p.stdout is not None
        worker = int(p.stdout.readline())
        time.sleep(0.5)  # the worker has made its request by now
        assert _alive(worker)
        p.kill()
        p.wait(timeout=10)
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline and _alive(worker):
            time.sleep(0.05)
        assert not _alive(worker)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
        if worker and _alive(worker):
            os.kill(worker, signal.SIGKILL)


def test_golden_seed0() -> None:
    """Regression guard: change these only with a reason in the commit message."""
    m = ah.run(load(STATIC)).metrics
    assert (m["completed"], m["completion_step"], m["steps"]) == (True, 72, 82)
    # over the steps' moves (world/safety.py); 3.660 m at the ticks alone
    assert m["min_obstacle_distance_m"] == pytest.approx(3.628, abs=1e-3)
    m = ah.run(load(DYNAMIC)).metrics
    assert m["completed"] and m["completion_step"] == 74


def test_path_window_counts_the_moves_of_its_steps_inclusive() -> None:
    # One AUV moving 3 m per step along x: steps 20-40 are 21 moves, 63 m, the
    # bound the paper's Table 2 reaches (62.9 m); a second one moves 1 m a step.
    k = np.arange(101, dtype=float)
    pos = np.stack([np.stack([3 * k, 0 * k], axis=1), np.stack([k, k * 0], axis=1)], axis=1)
    assert path_lengths(pos, [20, 40]).tolist() == [63.0, 21.0]
    assert path_lengths(pos, [20, 60]).tolist() == [123.0, 41.0]
    # Past the end of a 100-step run: the moves that exist (steps 90-99).
    assert path_lengths(pos, [90, 120]).tolist() == [30.0, 10.0]
    assert path_lengths(pos, [0, -1]).tolist() == [0.0, 0.0]


def test_record_round_trip_and_truncation(tmp_path: Path) -> None:
    ep = ah.run(load(STATIC, ["run.seed=1"]))
    path = tmp_path / "record.msgpack"
    ep.record.write(path)
    back = Record.read(path)
    assert back.header["seed"] == 1 and len(back.ticks) == len(ep.record.ticks)
    assert np.array_equal(back.positions, ep.record.positions)
    # a run cut short leaves a readable prefix
    raw = path.read_bytes()
    path.write_bytes(raw[: len(raw) * 2 // 3])
    part = Record.read(path)
    assert 0 < len(part.ticks) < len(back.ticks)
    assert np.array_equal(part.positions, back.positions[: len(part.ticks)])
    assert part.cut and not back.cut  # the file ends inside an object
    ep.record.write(path)
    whole = path.read_bytes()
    path.write_bytes(whole[:_end_of(whole, 10)])
    assert not Record.read(path).cut  # cut at an object's end: an interrupted run's file


def _end_of(data: bytes, objects: int) -> int:
    """The offset where the first ``objects`` msgpack objects of ``data`` end."""
    import io

    u = msgpack.Unpacker(io.BytesIO(data), raw=False)
    for _ in range(objects):
        next(u)
    return u.tell()


def test_short_runs_have_no_window_path_and_unfinished_no_path_to_completion() -> None:
    """A run that ends before the window's last move (steps 20-40: the
    positions up to 41) has no window path (not 0 m, nor the path of part of
    the window), one that does not complete no path to completion; the
    summary line says '-'."""
    m = ah.run(load(STATIC, ["run.steps=10"])).metrics
    assert m["path_length_m"] is None and m["path_to_completion_m"] is None
    assert "path -;" in ah.summary_line(m)
    for steps, whole in ((30, False), (40, False), (41, True)):
        m = ah.run(load(STATIC, [f"run.steps={steps}"])).metrics
        assert (m["path_length_m"] is not None) == whole, steps
        assert m["path_to_completion_m"] is None


def test_record_rejects_other_files(tmp_path: Path) -> None:
    p = tmp_path / "x.msgpack"
    p.write_bytes(b"hello")
    with pytest.raises(ValueError):
        Record.read(p)


@pytest.mark.parametrize("path", [STATIC, DYNAMIC])
def test_fleet_hunts_and_keeps_safe(path: Path) -> None:
    done = 0
    for seed in range(6):
        m = ah.run(load(path, [f"run.seed={seed}"])).metrics
        assert m["min_obstacle_distance_m"] >= 3.0, (path.name, seed)
        if m["completed"]:
            done += 1
            f = m["formation"]
            assert f["max_gap_deg"] <= 60 and f["radius_std_m"] <= 0.5, (path.name, seed)
    assert done >= 5  # the rate itself is test_acceptance's


def test_metrics_agree_with_the_record() -> None:
    ep = ah.run(load(STATIC))
    m, rec = ep.metrics, ep.record
    assert (m["scenario"], m["controller"], m["seed"]) == ("paper_static", "hap-iapf", 0)
    assert m["steps"] == len(rec.ticks) - 1
    assert m["completed"] == (m["completion_step"] is not None)
    # the run stops settle_steps after completion
    assert m["steps"] == m["completion_step"] + 10
    pos = rec.positions
    # the least over each step's straight moves: no more than at the ticks,
    # and what 401 points along every move give (to 1 mm)
    d = np.linalg.norm(pos[:, :, None, :] - rec.obstacles[:, None, :, :], axis=3)
    r = pos[:, :, None, :] - rec.obstacles[:, None, :, :]
    s = np.linspace(0.0, 1.0, 401)[:, None, None, None, None]
    rel = r[:-1] + s * (r[1:] - r[:-1])
    sampled = float(np.sqrt((rel * rel).sum(axis=-1)).min())
    assert m["min_obstacle_distance_m"] <= d.min()
    assert m["min_obstacle_distance_m"] == pytest.approx(sampled, abs=1e-3)
    assert 0 < m["path_length_m"] <= 3.0 * 21 + 1e-9  # V_max x 21 moves of steps 20-40
    assert m["compute_time_s"] > 0
    f = m["formation"]
    r = np.linalg.norm(pos[-1] - rec.targets[-1], axis=1)
    assert f["radius_mean_m"] == pytest.approx(r.mean()) and f["radius_std_m"] == pytest.approx(
        r.std())
    no_obstacles = ah.run(load(STATIC, ["obstacles=[]"])).metrics
    assert no_obstacles["min_obstacle_distance_m"] is None


def test_success_interval_is_wilsons() -> None:
    """The success rate's 95 % interval is the Wilson score interval: for
    0 of 10 the textbook upper bound 0.2775; for others scipy's Wilson."""
    from scipy.stats import binomtest

    from auvhunt.studies.montecarlo import wilson95

    assert wilson95(0, 10) == [0.0, pytest.approx(0.27753, abs=1e-5)]
    for k, n in ((86, 100), (21, 100), (100, 100), (1, 2), (7, 40)):
        ci = binomtest(k, n).proportion_ci(method="wilson")
        assert wilson95(k, n) == [pytest.approx(ci.low), pytest.approx(ci.high)]
    assert wilson95(0, 0) is None


def test_paired_difference_interval_covers_the_true_difference() -> None:
    """Newcombe's method 10 for paired success rates: it swaps sign with the
    pair, holds 0 when every pair agrees, and covers the true difference in
    about 95 % of 2000 simulated 100-seed studies (seeded), also near 1."""
    from auvhunt.studies.montecarlo import paired_difference95

    x = [True] * 90 + [False] * 10
    y = [True] * 85 + [False] * 5 + [True] * 3 + [False] * 7
    d, lo, hi = paired_difference95(x, y)
    assert d == pytest.approx(0.02) and lo < 0.02 < hi
    assert paired_difference95(y, x) == pytest.approx((-d, -hi, -lo))
    same = paired_difference95(x, x)
    assert same[0] == 0.0 and same[1] < 0.0 < same[2] < 0.06
    rng = np.random.default_rng(7)
    for cells in ((0.80, 0.12, 0.03, 0.05), (0.93, 0.05, 0.01, 0.01)):
        true = cells[1] - cells[2]
        hits = 0
        for _ in range(2000):
            a, b, c, dd = rng.multinomial(100, cells)
            x = [True] * (a + b) + [False] * (c + dd)
            y = [True] * a + [False] * b + [True] * c + [False] * dd
            _, lo, hi = paired_difference95(x, y)
            hits += lo <= true <= hi
        assert 0.93 <= hits / 2000 <= 0.985, (cells, hits)
    with pytest.raises(ValueError):
        paired_difference95([True], [True, False])


def test_figures_label_auvs_by_their_ids() -> None:
    """One numbering for everything a user sees: ids 0 .. n-1, as in metrics and logs."""
    from matplotlib.figure import Figure

    from auvhunt.studies.plots import draw_trajectories

    rec = ah.run(load(STATIC, ["run.steps=5"])).record
    ax = Figure().subplots()
    draw_trajectories(ax, rec)
    labels = [line.get_label() for line in ax.get_lines() if line.get_label().startswith("AUV")]
    assert labels == [f"AUV {i}" for i in range(8)]


def test_a_scripted_kill_loses_the_agent_at_its_tick_in_process() -> None:
    """``[[faults]] kind = "kill"``: in-process, the agent is lost at the tick
    (no brain, no packets from then on; its AUV holds its last command), as a
    distributed run loses it when its process is killed."""
    sc = load(STATIC, {"faults": [{"kind": "kill", "node": "agent 3", "at_tick": 30}],
                       "run.steps": 60, "run.settle_steps": 60})
    run = ah.run(sc)
    lost = [e for t in run.record.ticks for e in t.events if e["event"] == "agent_lost"]
    assert lost == [{"tick": 30, "event": "agent_lost", "agent": 3, "cause": "scripted"}]
    assert run.metrics["live_auvs"] == 7
    ticks = run.record.ticks
    assert ticks[29].active[3] and not ticks[30].active[3]
    # from tick 30 on nobody hears AUV 3, and its acceleration is its last command
    assert not any(f.sender == 3 for t in ticks[31:] for f in t.fates)
    assert all(t.accel[6:8] == ticks[29].accel[6:8] for t in ticks[30:-1])
    assert all(t.beliefs[3] == [[], []] for t in ticks[30:-1])
    plain = ah.run(load(STATIC, {"run.steps": 60, "run.settle_steps": 60})).record.ticks
    assert ticks[:30] == plain[:30]


def test_paired_runs_every_variant_on_the_same_seeds() -> None:
    from auvhunt.studies.paired import paired

    base = load(STATIC, {"run.steps": 8})
    res = paired(base, {"plain": ("hap-iapf", []),
                        "apf, lossy": ("apf", ["channel.loss_probability=0.5"])},
                 [3, 5], jobs=1)
    assert list(res) == ["plain", "apf, lossy"]
    assert [m["seed"] for m in res["apf, lossy"]] == [3, 5]
    assert res["apf, lossy"][1]["controller"] == "apf"
    one = ah.run(base.replace({"channel.loss_probability": 0.5}), seed=5, controller="apf")
    assert res["apf, lossy"][1]["channel"] == one.metrics["channel"]
    assert res["plain"][0]["path_length_m"] == ah.run(base, seed=3).metrics["path_length_m"]


def test_summary_counts_safe_success_and_says_nothing_for_an_old_table() -> None:
    from auvhunt.studies.montecarlo import rate_text, summarise

    base = ah.run(load(STATIC, {"run.steps": 8})).metrics
    runs = [{**base, "completed": c, "completed_safely": s,
             "safety": {**base["safety"], "hull_contacts": h}}
            for c, s, h in ((True, True, 0), (True, False, 2), (False, False, 0),
                            (True, True, 0))]
    s = summarise(runs, 100)
    assert s["success_rate"] == 0.75 and s["safe_success_rate"] == 0.5
    assert s["hull_contacts"]["mean"] == 0.5 and s["hull_contact_free_rate"] == 0.75
    assert rate_text(s, "safe_success").startswith("0.50 [")
    old = [{k: v for k, v in m.items() if k != "completed_safely"} for m in runs]
    s = summarise(old, 100)
    assert s["safe_success_rate"] is None and rate_text(s, "safe_success") == "-"


def test_compute_time_is_the_brains_cpu_time_not_the_wall_clock(monkeypatch) -> None:
    """A brain that waits (as it would for a core another process holds)
    adds nothing to ``compute_time_s``: 2 ms of sleep in each of 8 brains for
    83 ticks is 1.3 s of wall clock, not CPU time."""
    from auvhunt.agents.brain import Brain

    step = Brain.step

    def waiting(self, obs, inbox):
        time.sleep(0.002)
        return step(self, obs, inbox)

    monkeypatch.setattr(Brain, "step", waiting)
    m = ah.run(load(STATIC)).metrics
    assert m["steps"] == 82 and 0 < m["compute_time_s"] < 1.0
