"""A study's folder as a researcher uses it: one writer at a time, a resume
that refuses a table it cannot trust, more seeds that extend a study, a
--force that leaves nothing of the old study, study.json's history, axis
values compared as a run sees them. In this process (the fast tier)."""

from __future__ import annotations

import csv
import fcntl
import json
import os
import warnings
from pathlib import Path

import pytest

import auvhunt as ah
import auvhunt.studies.study as study_module
from auvhunt.studies import folder
from auvhunt.studies.study import StudyError, make_study, run_study
from tests.conftest import ROOT, STATIC


@pytest.fixture(autouse=True)
def _no_git(monkeypatch: pytest.MonkeyPatch) -> None:
    """study.json asks git for the commit, a process; not here."""
    monkeypatch.setattr(folder, "_git_commit", lambda: "test")


def small(seeds: list[int]):
    sc = ah.load(STATIC, {"run.steps": 6, "run.settle_steps": 0})
    return make_study(sc, {"channel.loss_probability": [0.0, 0.5]}, None, seeds)


def rows(out: Path) -> list[dict[str, str]]:
    with open(out / "runs.csv", newline="") as fh:
        return list(csv.DictReader(fh))


def test_a_second_writer_is_refused_with_the_holders_pid(tmp_path: Path) -> None:
    out = tmp_path / "s"
    run_study(small([0]), jobs=1, progress=False, out=out)
    before = (out / "runs.csv").read_bytes()
    with open(out / folder.LOCK, "w") as held:  # another run holds the folder
        fcntl.flock(held, fcntl.LOCK_EX | fcntl.LOCK_NB)
        held.write("4242\n")
        held.flush()
        with pytest.raises(StudyError, match=r"another run \(pid 4242\) is writing"):
            run_study(small([0, 1]), jobs=1, progress=False, out=out, resume=True)
    assert (out / "runs.csv").read_bytes() == before
    # the holder is gone (its lock with it; the file stays): the folder is free
    assert (out / folder.LOCK).exists()
    run_study(small([0, 1]), jobs=1, progress=False, out=out, resume=True)
    assert len(rows(out)) == 4 and not (out / folder.LOCK).exists()


def test_a_lock_taken_on_a_file_its_holder_just_removed_is_taken_again(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A writer that opened study.lock just before the holder ended (and
    removed it) would lock a file no one else sees, beside a third writer's
    new one: it locks the folder's file instead."""
    calls = []
    flock = fcntl.flock

    def holder_ends_first(fh, op: int) -> None:
        calls.append(op)
        if len(calls) == 1:  # between this writer's open and its lock
            (tmp_path / folder.LOCK).unlink()
        flock(fh, op)

    monkeypatch.setattr(folder.fcntl, "flock", holder_ends_first)
    with folder.FolderLock(tmp_path) as lock:
        assert lock._fh is not None and len(calls) == 2
        assert (tmp_path / folder.LOCK).stat().st_ino == os.fstat(lock._fh.fileno()).st_ino
        assert (tmp_path / folder.LOCK).read_text() == f"{os.getpid()}\n"
    assert not (tmp_path / folder.LOCK).exists()


def test_resume_refuses_a_table_with_a_run_twice_or_a_run_of_another_grid(
        tmp_path: Path) -> None:
    out = tmp_path / "s"
    run_study(small([0, 1]), jobs=1, progress=False, out=out)
    lines = (out / "runs.csv").read_text().splitlines(keepends=True)
    (out / "runs.csv").write_text("".join(lines + lines[1:2]))  # two writers' leftovers
    with pytest.raises(StudyError, match=r"holds 1 run\(s\) twice .* --force"):
        run_study(small([0, 1]), jobs=1, progress=False, out=out, resume=True)
    stray = lines[1].replace("0.0,hap-iapf,0,", "0.0,hap-iapf,7,", 1)  # seed 7: not its
    (out / "runs.csv").write_text("".join(lines + [stray]))
    with pytest.raises(StudyError, match=r"1 run\(s\) that are not points of this study"):
        run_study(small([0, 1]), jobs=1, progress=False, out=out, resume=True)


def test_a_row_cut_inside_a_quoted_cell_is_left_out_and_run_again(tmp_path: Path) -> None:
    """A crash while a row was written, the cut inside a quoted JSON cell
    (the events of a run): the row is not read, the resume runs it again and
    keeps the others as they were; a cell mangled in a whole line is one
    StudyError naming the file and line."""
    from auvhunt.studies.table import read_table

    out = tmp_path / "s"
    run_study(small([0, 1]), jobs=1, progress=False, out=out)
    whole = (out / "runs.csv").read_bytes()
    last = whole[whole.rindex(b"\n", 0, len(whole) - 1) + 1:]
    # the last row again, its events cell cut while written: '"[{""tick"": 3, '
    torn = last[:last.rindex(b",[]")] + b',"[{""tick"": 3, '
    head = whole[:len(whole) - len(last)]
    (out / "runs.csv").write_bytes(head + torn)
    assert len(read_table(out / "runs.csv", ["channel.loss_probability"])) == 3
    run_study(small([0, 1]), jobs=1, progress=False, out=out, resume=True)
    assert (out / "runs.csv").read_bytes().startswith(head)  # the others as they were
    again, before = rows(out)[-1], list(csv.DictReader(whole.decode().splitlines()))[-1]
    assert {k: v for k, v in again.items() if k != "compute_time_s"} == {
        k: v for k, v in before.items() if k != "compute_time_s"}  # the same run again
    lines = whole.decode().splitlines(keepends=True)
    (out / "runs.csv").write_text("".join([*lines[:2], lines[2].replace(",[]", ',"[,"', 1),
                                           *lines[3:]]))
    with pytest.raises(StudyError, match=r"runs.csv: line 3: a cell this table cannot"):
        read_table(out / "runs.csv", ["channel.loss_probability"])


def test_more_seeds_extend_a_study_and_the_history_keeps_every_command(
        tmp_path: Path) -> None:
    out = tmp_path / "s"
    run_study(small([0, 1]), jobs=1, progress=False, out=out, command="first")
    (out / "compare.md").write_text("of seeds 0-1\n")  # as `auvhunt compare` leaves it
    made: list[dict] = []
    with pytest.warns(study_module.StudyNote, match=r"removed compare\.md, drawn from the "
                      "table before these runs"):
        got = run_study(small([0, 1, 2, 3]), jobs=1, progress=False, out=out, resume=True,
                        command="second", on_row=made.append)
    assert not (out / "compare.md").exists()
    assert len(made) == 4 and len(got) == 8  # only seeds 2, 3 of both points ran
    assert [r["seed"] for r in rows(out)] == ["0", "1", "2", "3"] * 2
    prov = json.loads((out / "study.json").read_text())
    assert [h["command"] for h in prov["history"]] == ["first", "second"]
    assert prov["seeds"] == [0, 1, 2, 3] and prov["runs_done"] == prov["runs_total"] == 8
    assert prov["axis_values"]["channel.loss_probability"] == [0.0, 0.5]  # typed
    assert set(prov["versions"]) >= {"python", "numpy", "msgpack"} and prov["host"]
    assert prov["scenario"]["values"]["fleet"]["count"] == 8
    with pytest.raises(StudyError, match=r"holds another study \(seeds 0-3 there, 0 here: "
                       "more seeds extend a study"):  # fewer seeds: another one
        run_study(small([0]), jobs=1, progress=False, out=out, resume=True)


def test_resume_names_what_differs_from_the_study_there(tmp_path: Path) -> None:
    """Another scenario value or other axis values than the folder's study:
    the error names the key and both values, not a digest."""
    sc = ah.load(STATIC, {"run.steps": 4})
    out = tmp_path / "s"
    ah.sweep(sc, {"channel.loss_probability": [0, 0.3]}, runs=1, jobs=1, progress=False,
             out=out)
    with pytest.raises(ah.ArgumentError, match=r"holds another study \(scenario: fleet.count "
                       r"8 there, 6 here\)"):
        ah.sweep(sc.replace({"fleet.count": 6}), {"channel.loss_probability": [0, 0.3]},
                 runs=1, jobs=1, progress=False, out=out, resume=True)
    with pytest.raises(ah.ArgumentError, match=r"\(axes: channel.loss_probability = 0, 0.3; "
                       r"fleet.controller = hap-iapf there, channel.loss_probability = 0, "
                       r"0.1; fleet.controller = hap-iapf here\)"):
        ah.sweep(sc, {"channel.loss_probability": [0, 0.1]}, runs=1, jobs=1, progress=False,
                 out=out, resume=True)
    # the same values, or axes, in another order: the table's order is the study's
    with pytest.raises(ah.ArgumentError, match="another order: give them in the order of "
                       "the study there"):
        ah.sweep(sc, {"channel.loss_probability": [0.3, 0]}, runs=1, jobs=1, progress=False,
                 out=out, resume=True)
    two = tmp_path / "two"
    ah.sweep(sc, {"channel.loss_probability": [0], "fleet.estimator": ["last"]}, runs=1,
             jobs=1, progress=False, out=two)
    with pytest.raises(ah.ArgumentError, match="another order"):
        ah.sweep(sc, {"fleet.estimator": ["last"], "channel.loss_probability": [0]}, runs=1,
                 jobs=1, progress=False, out=two, resume=True)


def test_force_leaves_nothing_of_the_old_study(tmp_path: Path) -> None:
    out = tmp_path / "s"
    ah.sweep(ah.load(STATIC, {"run.steps": 6}), {"channel.loss_probability": [0.0, 0.5],
                                                 "fleet.estimator": ["last", "kalman"]},
             runs=1, jobs=1, progress=False, out=out)
    assert (out / "sweep_heatmap.png").exists() and (out / "sweep.md").exists()
    ah.monte_carlo(ah.load(STATIC, {"run.steps": 6}), runs=1, controllers=["apf"], jobs=1,
                   progress=False, out=out, force=True)
    left = sorted(p.name for p in out.iterdir())
    assert left == ["runs.csv", "runs.parquet", "study.json", "summary.json", "summary.md",
                    "summary.png"]


def test_a_study_that_ran_nothing_is_started_again_unasked(tmp_path: Path) -> None:
    """A study whose command ran no run (a Dask scheduler that never
    answered, an interrupt before the first row) holds nothing to lose: the
    same command again starts it, where one with runs asks for --resume."""
    out, sc = tmp_path / "s", ah.load(STATIC, {"run.steps": 6})
    ah.monte_carlo(sc, runs=1, controllers=["apf"], jobs=1, progress=False, out=out)
    table = out / "runs.csv"
    with pytest.raises(ah.ArgumentError, match="--resume"):
        ah.monte_carlo(sc, runs=1, controllers=["apf"], jobs=1, progress=False, out=out)
    table.write_text(table.read_text().splitlines()[0] + "\n")  # the header alone
    mc = ah.monte_carlo(sc, runs=1, controllers=["apf"], jobs=1, progress=False, out=out)
    assert len(mc.rows) == 1 and len(table.read_text().splitlines()) == 2


def test_axis_values_are_compared_as_a_run_sees_them() -> None:
    sc = ah.load(STATIC)
    with pytest.raises(StudyError, match="the value 0.0 is given twice"):
        make_study(sc, {"channel.loss_probability": [0, 0.0]}, None, [0])
    with pytest.raises(StudyError, match="given twice"):
        make_study(sc, {"channel.loss_probability": [0.1, 0.1]}, None, [0])
    with pytest.raises(StudyError, match="fleet.count=2, .*2 AUVs .* can never complete"):
        make_study(sc, {"fleet.count": [2, 8]}, None, [0])
    make_study(sc, {"target.start_m": [[100.0, 110.0], [100, 111]]}, None, [0])


def test_the_api_reads_seeds_as_the_command_line_does() -> None:
    sc = ah.load(STATIC, {"run.steps": 4})
    mc = ah.monte_carlo(sc, controllers=["apf"], seeds="3-4", jobs=1, progress=False)
    assert [r["seed"] for r in mc.rows] == [3, 4]
    with pytest.raises(ah.ArgumentError, match="is not a seed"):
        ah.monte_carlo(sc, seeds="0-x", jobs=1, progress=False)


def test_a_monte_carlo_folder_is_drawn_as_its_summary(tmp_path: Path) -> None:
    out = tmp_path / "mc"
    ah.monte_carlo(ah.load(STATIC, {"run.steps": 4}), runs=1, controllers=["apf"], jobs=1,
                   progress=False, out=out)
    (out / "summary.png").unlink()
    wrote, _ = ah.plot_study(out)
    assert wrote == [out / "summary.png"] and not (out / "sweep.png").exists()


def test_the_papers_values_stand_only_beside_the_papers_world() -> None:
    paper = ah.monte_carlo(ah.load(STATIC, {"run.seed": 5}), runs=1, controllers=["apf"],
                           jobs=1, progress=False)
    lossy = ah.monte_carlo(ah.load(STATIC, {"channel.loss_probability": 0.3}), runs=1,
                           controllers=["apf"], jobs=1, progress=False)
    assert paper.summary["paper_world"] and not lossy.summary["paper_world"]
    assert "paper = Table 4" in paper.markdown()
    assert "the paper columns are empty" in lossy.markdown()
    assert "| 112.2 |" not in lossy.markdown() and "| 112.2 |" in paper.markdown()  # its s


def test_a_run_is_not_written_over_another_seeds_run(tmp_path: Path) -> None:
    sc = ah.load(STATIC, {"run.steps": 4})
    ah.run(sc, seed=1).save(tmp_path)
    before = (tmp_path / "metrics.json").read_bytes()
    with pytest.raises(ah.ArgumentError, match=r"holds another run \(paper_static, hap-iapf, "
                                               r"seed 1\)"):
        ah.run(sc, seed=2).save(tmp_path)
    assert (tmp_path / "metrics.json").read_bytes() == before
    ah.run(sc, seed=1).save(tmp_path)  # the same run again
    ah.run(sc, seed=2).save(tmp_path, force=True)
    assert json.loads((tmp_path / "metrics.json").read_text())["seed"] == 2


def test_a_run_is_not_written_into_a_study_folder(tmp_path: Path) -> None:
    """``run --out`` or ``launch --out`` of a study's folder: refused unless
    ``force``, its table as it was."""
    sc = ah.load(STATIC, {"run.steps": 4})
    ah.monte_carlo(sc, runs=1, controllers=["apf"], jobs=1, progress=False, out=tmp_path)
    before = (tmp_path / "runs.csv").read_bytes()
    for launch in (False, True):
        with pytest.raises(ah.ArgumentError, match=r"holds a study \(runs.csv, study.json\), "
                                                   "not a run"):
            ah.check_run_out(tmp_path, sc, launch=launch)
    with pytest.raises(ah.ArgumentError, match="holds a study"):
        ah.run(sc).save(tmp_path)
    assert (tmp_path / "runs.csv").read_bytes() == before
    ah.run(sc).save(tmp_path, force=True)  # beside it, asked for
    assert (tmp_path / "runs.csv").read_bytes() == before
    ah.monte_carlo(sc, runs=1, controllers=["apf"], jobs=1, progress=False, out=tmp_path,
                   resume=True)  # the study there goes on


def test_a_study_takes_the_runs_or_the_seeds_not_both() -> None:
    sc = ah.load(STATIC, {"run.steps": 4})
    for call in (lambda: ah.monte_carlo(sc, runs=7, seeds=[5, 6], progress=False),
                 lambda: ah.sweep(sc, {"channel.loss_probability": [0]}, runs=2,
                                  seeds=[0, 1, 2, 3], progress=False)):
        with pytest.raises(ah.ArgumentError, match="and --seeds: give one"):
            call()
    mc = ah.monte_carlo(sc, seeds=[5, 6], controllers=["apf"], jobs=1, progress=False)
    assert [r["seed"] for r in mc.rows] == [5, 6]


def test_a_study_is_not_written_into_a_runs_folder(tmp_path: Path) -> None:
    """``montecarlo --out`` or ``sweep --out`` of a run's folder: refused
    unless ``force``, the run as it was."""
    sc = ah.load(STATIC, {"run.steps": 4})
    ah.run(sc).save(tmp_path)
    before = (tmp_path / "record.msgpack").read_bytes()
    with pytest.raises(ah.ArgumentError, match=r"holds a run \(metrics.json, record.msgpack\), "
                                               "not a study; give another --out, or --force"):
        ah.monte_carlo(sc, runs=1, controllers=["apf"], jobs=1, progress=False, out=tmp_path)
    assert not (tmp_path / "runs.csv").exists()
    ah.monte_carlo(sc, runs=1, controllers=["apf"], jobs=1, progress=False, out=tmp_path,
                   force=True)  # beside it, asked for
    assert (tmp_path / "record.msgpack").read_bytes() == before
    assert (tmp_path / "runs.csv").exists()


def test_a_run_is_not_written_over_a_run_of_other_values_or_over_a_launch(
        tmp_path: Path) -> None:
    """Same name, controller and seed, other values (``--set``): refused,
    naming what differs, the files as they were; the same values again are
    fine. An in-process run over a launched one (nodes.json) is refused, a
    launch over it is not."""
    sc = ah.load(STATIC, {"run.steps": 4})
    other = ah.load(STATIC, {"run.steps": 4, "fleet.count": 5,
                             "channel.loss_probability": 0.5})
    ah.run(other).save(tmp_path)
    before = (tmp_path / "record.msgpack").read_bytes()
    with pytest.raises(ah.ArgumentError, match=r"holds another run of paper_static \("
                       r"channel.loss_probability 0.5 there, 0.0 here; fleet.count 5 there, "
                       r"8 here\)"):
        ah.run(sc).save(tmp_path)
    assert (tmp_path / "record.msgpack").read_bytes() == before
    ah.run(other).save(tmp_path)  # the same run again
    launched = {**json.loads((tmp_path / "metrics.json").read_text()), "runtime": "distributed"}
    (tmp_path / "metrics.json").write_text(json.dumps(launched))  # as a launch writes them
    with pytest.raises(ah.ArgumentError, match="holds a launched run"):
        ah.run(other).save(tmp_path)
    ah.check_run_out(tmp_path, other, launch=True)  # a launch of it again
    with pytest.raises(ah.ArgumentError, match="holds another run of paper_static"):
        ah.check_run_out(tmp_path, sc, launch=True)
    ah.run(other).save(tmp_path, force=True)  # forced: an in-process run from now on
    ah.run(other).save(tmp_path)


def test_force_replaces_every_file_of_the_run_there_and_keeps_the_users(
        tmp_path: Path) -> None:
    """``--force`` over another run (here a launch's folder): the files a run
    or a launch writes are that run's and go, so that the folder holds one
    run; a file the user named there stays."""
    sc = ah.load(STATIC, {"run.steps": 4})
    ah.run(sc, seed=0).save(tmp_path)
    launch_only = ["scenario.toml", "nodes.json", "telemetry.jsonl", "faults.json"]
    for name in launch_only:
        (tmp_path / name).write_text("{}")
    (tmp_path / "logs").mkdir()
    (tmp_path / "logs" / "world.log").write_text("seed 0")
    (tmp_path / "notes.txt").write_text("mine")
    assert not ah.check_run_out(tmp_path, sc.replace({"run.seed": 0}), launch=True)
    assert ah.check_run_out(tmp_path, sc.replace({"run.seed": 2}), force=True)
    assert all((tmp_path / name).exists() for name in launch_only)  # the check removes nothing
    ah.run(sc, seed=2).save(tmp_path, force=True)
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "metrics.json", "notes.txt", "record.msgpack", "trajectory.png"]
    assert json.loads((tmp_path / "metrics.json").read_text())["seed"] == 2


def test_a_drawn_world_and_an_older_record_are_the_same_run_again(tmp_path: Path) -> None:
    """The record holds the world a run drew, and a record of a version
    without some key holds no value for it: neither is another run."""
    import msgpack

    sc = ah.load(ROOT / "scenarios" / "worlds_open.toml", {"run.steps": 4})
    ah.run(sc).save(tmp_path)
    ah.run(sc).save(tmp_path)  # the same drawn world again
    rec = tmp_path / "record.msgpack"
    objs = list(msgpack.Unpacker(open(rec, "rb"), raw=False))
    del objs[0]["scenario"]["metrics"]  # as a record made before [metrics] was
    rec.write_bytes(b"".join(msgpack.packb(o) for o in objs))
    ah.run(sc).save(tmp_path)


def test_a_study_of_a_changed_scenario_says_what_changed(tmp_path: Path) -> None:
    from auvhunt.studies.sweep import caption

    sc = ah.load(STATIC, {"fleet.count": 5, "run.steps": 4})
    ah.sweep(sc, {"channel.loss_probability": [0.0, 0.5]}, runs=1, jobs=1, progress=False,
             out=tmp_path)
    prov = json.loads((tmp_path / "study.json").read_text())
    assert prov["scenario"]["overrides"] == {"fleet.count": "5", "run.steps": "4"}
    assert prov["command"].startswith("python ")
    assert "fleet.count=5" in caption(tmp_path)
    # a figure made from a changed tree says so, the commit cut to 12 digits
    for made, shown in (("0123456789abcdef" * 2, "(0123456789ab)"),
                        ("0123456789abcdef+changes", "(0123456789ab+changes)")):
        prov["git_commit"] = made
        (tmp_path / "study.json").write_text(json.dumps(prov))
        assert caption(tmp_path).endswith(shown)


def test_a_column_empty_in_every_run_keeps_its_type_in_parquet(tmp_path: Path) -> None:
    pq = pytest.importorskip("pyarrow.parquet")
    short = {"run.steps": 3, "run.settle_steps": 0}
    ah.monte_carlo(ah.load(STATIC, short), runs=1, controllers=["apf"], jobs=1,
                   progress=False, out=tmp_path / "a")
    schema = pq.read_table(tmp_path / "a" / "runs.parquet").schema
    assert str(schema.field("safety.first_safety_breach_tick").type) == "int64"
    assert str(schema.field("completion_step").type) in ("int64", "double")
    assert not [f.name for f in schema if str(f.type) == "null"]


def test_points_that_are_the_same_runs_are_named() -> None:
    from auvhunt.studies.study import StudyNote

    sc = ah.load(STATIC)
    with pytest.warns(StudyNote, match=r"apf: the points controller.hap-iapf.comms_aware=false "
                                       r"and controller.hap-iapf.comms_aware=true are the same"):
        make_study(sc, {"controller.hap-iapf.comms_aware": [False, True]},
                   ["hap-iapf", "apf"], [0])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        make_study(sc, {"channel.loss_probability": [0.0, 0.3]}, ["hap-iapf", "apf"], [0])


def test_a_key_the_chosen_channel_or_estimator_never_reads_gives_the_same_runs() -> None:
    """An acoustic key varied on the ideal channel, a Kalman key with the
    dead-reckoning estimator: named as the same runs; on the acoustic
    channel and with the Kalman tracks, distinct points."""
    from auvhunt.studies.study import StudyNote

    sc = ah.load(STATIC)
    assert (sc.channel.model, sc.fleet.estimator) == ("ideal", "dead-reckoning")
    for key, values in (("channel.source_level_db", [90.0, 110.0]),
                        ("estimation.neighbour_accel_std_mps2", [0.5, 1.0])):
        with pytest.warns(StudyNote, match=rf"the points {key}=\S+ and {key}=\S+ are the "
                          r"same runs \(hap-iapf, the ideal channel and the dead-reckoning"):
            make_study(sc, {key: values}, None, [0])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        make_study(sc.replace({"channel.model": "acoustic"}),
                   {"channel.source_level_db": [90.0, 110.0]}, None, [0])
        make_study(sc.replace({"fleet.estimator": "kalman"}),
                   {"estimation.neighbour_accel_std_mps2": [0.5, 1.0]}, None, [0])


def test_the_keys_called_unread_by_a_built_in_model_change_no_run() -> None:
    """What ``runs_key`` leaves out must not matter: each key of
    ACOUSTIC_ONLY changed on the ideal channel, and of KALMAN_ONLY with
    the dead-reckoning estimator, gives the record of the unchanged run
    (and the same keys change the acoustic or Kalman run, so the check can
    fail)."""
    from auvhunt.studies.study import ACOUSTIC_ONLY, KALMAN_ONLY

    sc = ah.load(STATIC, ["run.steps=12", "run.settle_steps=12"])
    other = {"preset": "micromodem-fsk", "frame_bytes": 128, "carrier_khz": 12.0,
             "bandwidth_hz": 2000.0, "bitrate_bps": 80.0, "source_level_db": 120.0,
             "modulation": "bfsk", "preamble_s": 0.5, "spreading": 2.0, "fading": "rayleigh",
             "shadowing_std_db": 6.0, "shipping": 1.0, "wind_mps": 20.0,
             "sound_speed_mps": 0.0, "temperature_c": 25.0, "salinity_ppt": 30.0,
             "depth_m": 500.0}
    assert set(other) == set(ACOUSTIC_ONLY)
    ref = ah.run(sc).record.ticks_bytes()
    for key, value in other.items():
        assert ah.run(sc.replace({f"channel.{key}": value})).record.ticks_bytes() == ref, key
    acoustic = sc.replace({"channel.model": "acoustic", "channel.mac": "tdma"})
    assert ah.run(acoustic.replace({"channel.source_level_db": 40.0})).record.ticks_bytes() \
        != ah.run(acoustic).record.ticks_bytes()
    for key in KALMAN_ONLY:
        assert ah.run(sc.replace({f"estimation.{key}": 3.0})).record.ticks_bytes() == ref, key
    kalman = sc.replace({"fleet.estimator": "kalman"})
    assert ah.run(kalman.replace({"estimation.neighbour_accel_std_mps2": 3.0})).record \
        .ticks_bytes() != ah.run(kalman).record.ticks_bytes()


def test_the_same_runs_are_made_once_and_written_for_every_point(tmp_path: Path) -> None:
    from auvhunt.studies.study import StudyNote

    made: list[tuple[str, int]] = []
    real = study_module.episodes

    def counting(work, *args, **kw):  # type: ignore[no-untyped-def]
        made.extend((sc.fleet.controller, seed) for sc, seed in work)
        return real(work, *args, **kw)

    with pytest.warns(StudyNote), pytest.MonkeyPatch.context() as mp:
        mp.setattr(study_module, "episodes", counting)
        sw = ah.sweep(ah.load(STATIC), vary={"controller.hap-iapf.comms_aware": [False, True]},
                      controllers=["hap-iapf", "apf"], seeds=[0, 1], jobs=1, progress=False,
                      out=tmp_path / "s")
    # hap-iapf: 2 points x 2 seeds; apf: its 2 points are one, run once per seed
    assert sorted(made) == [("apf", 0), ("apf", 1)] + [("hap-iapf", 0)] * 2 + \
        [("hap-iapf", 1)] * 2
    apf = [r for r in sw.rows if r["controller"] == "apf"]
    assert len(apf) == 4 and len(sw.rows) == 8
    assert (sw.made, sw.ran) == (8, len(made)) == (8, 6)
    from auvhunt.cli.studies import _ran
    assert _ran(sw.made, len(sw.rows), ran=sw.ran) == (
        "ran 6 run(s) for 8 rows (points that are the same runs share them)")
    prov = json.loads((tmp_path / "s" / "study.json").read_text())
    assert (prov["runs_total"], prov["runs_done"], prov["distinct_runs_done"]) == (8, 8, 6)
    for seed in (0, 1):
        pair = [r for r in apf if r["seed"] == seed]
        assert {r["controller.hap-iapf.comms_aware"] for r in pair} == {False, True}
        assert pair[0]["path_length_m"] == pair[1]["path_length_m"]
