"""Ctrl-C during a launch, in this process (``cli.main``, the launch
replaced by one that is interrupted): exit 130, a line that names what was
kept, and nothing of an earlier run passed off as this one's. No process
is started (the fast tier)."""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import pytest

from auvhunt.engine.record import Record
from tests.cli_inproc import _keep_warnings, cli_run  # noqa: F401 (an autouse fixture)
from tests.conftest import STATIC


def test_an_interrupt_before_the_first_tick_names_no_record(tmp_path: Path,
                                                            monkeypatch: pytest.MonkeyPatch
                                                            ) -> None:
    """Ctrl-C while the fleet starts: no record was written, and the line
    says so instead of naming one."""
    from auvhunt import api

    def interrupted(*_: object, out: Path, **__: object) -> None:
        out.mkdir()
        raise KeyboardInterrupt

    monkeypatch.setattr(api, "launch", interrupted)
    r = cli_run("launch", str(STATIC), "--out", str(tmp_path / "run"))
    assert r.returncode == 130, r.stderr
    assert "before the first tick: no record" in r.stderr and "record.msgpack" not in r.stderr
    r = cli_run("launch", str(STATIC), "--nodes", "agents:4-7", "--connect",
                "tcp/127.0.0.1:7447", "--run-id", "r", "--out", str(tmp_path / "part"))
    assert r.returncode == 130 and "the record is on the recorder's host" in r.stderr, r.stderr
    # the world's part with the hub writes the record (the recorder is in it)
    r = cli_run("launch", str(STATIC), "--nodes", "world,agents:0-3", "--hub", "--listen",
                "tcp/127.0.0.1:7447", "--run-id", "r", "--out", str(tmp_path / "hub"))
    assert r.returncode == 130 and "before the first tick: no record" in r.stderr, r.stderr
    monkeypatch.undo()
    r = cli_run("launch", str(STATIC), "--connect", "tcp/127.0.0.1:7447", "--run-id", "r",
                "--out", str(tmp_path / "part"))  # every node, and so the world: --listen
    assert r.returncode == 2 and ("--listen: no --nodes (world,channel,recorder,agents) runs "
                                  "the world") in r.stderr, r.stderr


def test_an_interrupt_of_a_relaunch_before_its_first_tick_keeps_the_run_before(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The same run launched again into its folder and interrupted before
    its recorder wrote a tick: the run from before is left as it was, and
    named as the run from before (not passed off as this one's); one that
    recorded a tick replaces it."""
    import auvhunt as ah
    from auvhunt.fleet import launcher

    out = tmp_path / "run"
    ah.run(ah.load(STATIC, {"run.steps": 4})).save(out)
    before = {p.name: p.read_bytes() for p in out.iterdir()}

    def interrupted(sc: object, folder: Path, *_: object, **__: object) -> None:
        for name in ("nodes.json", "scenario.toml", "telemetry.jsonl"):  # as a launch starts
            (folder / name).write_text("this launch's\n")
        (folder / "logs").mkdir()
        (folder / "logs" / "world.log").write_text("why this launch ended\n")
        raise KeyboardInterrupt

    monkeypatch.setattr(launcher, "launch", interrupted)
    r = cli_run("launch", str(STATIC), "--set", "run.steps=4", "--out", str(out))
    assert r.returncode == 130, r.stderr
    assert (f"interrupted before the first tick; every node stopped; the run from before "
            f"kept in {out} (record.msgpack, metrics.json, trajectory.png)") in r.stderr, r.stderr
    assert {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()} == before
    assert [p.name for p in out.iterdir() if p.is_dir()] == ["logs"]  # this launch's, kept
    (out / "logs" / "world.log").unlink()

    def one_tick_then_interrupted(sc: object, folder: Path, *_: object, **__: object) -> None:
        ah.run(ah.load(STATIC, {"run.steps": 1})).record.write(folder / "record.msgpack")
        raise KeyboardInterrupt

    monkeypatch.setattr(launcher, "launch", one_tick_then_interrupted)
    r = cli_run("launch", str(STATIC), "--set", "run.steps=4", "--out", str(out))
    assert r.returncode == 130 and "record so far in" in r.stderr, r.stderr
    assert "run from before" not in r.stderr
    assert not (out / ".run-before").exists()
    assert Record.read(out / "record.msgpack").header["scenario"]["run"]["steps"] == 1
    assert json.loads((out / "metrics.json").read_text())["partial"] is True


def test_what_a_killed_launch_set_aside_is_put_back_and_kept_from_an_in_process_run(
        tmp_path: Path) -> None:
    """A launcher killed (SIGKILL) before its first tick leaves the run from
    before in ``.run-before``: the next run into the folder puts it back
    first, and as it is a launch's (its nodes.json, even without its
    metrics), an in-process run does not replace it without --force."""
    import auvhunt as ah
    from auvhunt.api.episodes import set_aside

    out = tmp_path / "run"
    ah.run(ah.load(STATIC, {"run.steps": 4})).save(out)
    (out / "metrics.json").unlink()  # a launch killed (SIGKILL) left no metrics
    (out / "nodes.json").write_text('{"nodes": {}}\n')
    record = (out / "record.msgpack").read_bytes()
    set_aside(out)  # then the next launch was killed before its first tick
    assert sorted(p.name for p in out.iterdir()) == [".run-before"]
    (out / "nodes.json").write_text('{"nodes": {}}\n')
    r = cli_run("run", str(STATIC), "--set", "run.steps=4", "--out", str(out))
    assert r.returncode == 2 and "holds a launched run" in r.stderr, r.stderr
    assert (out / "record.msgpack").read_bytes() == record and not (out / ".run-before").exists()


def test_a_second_interrupt_while_the_metrics_so_far_are_made_leaves_them_made(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Ctrl-C twice: the second comes while the launch writes the metrics of
    the run so far; they are written all the same (the stop signals are
    held for that block, then given back)."""
    import os
    import signal

    import auvhunt as ah
    from auvhunt.api import outcome
    from auvhunt.fleet import launcher

    class SecondSignal(Exception):
        pass

    def raise_second(*_: object) -> None:
        raise SecondSignal

    def ticks_then_interrupted(sc: object, folder: Path, *_: object, **__: object) -> None:
        folder.mkdir(parents=True, exist_ok=True)
        ah.run(ah.load(STATIC, {"run.steps": 3})).record.write(folder / "record.msgpack")
        raise KeyboardInterrupt

    partial = outcome._partial_metrics

    def hit_again(*args: object) -> None:
        os.kill(os.getpid(), signal.SIGHUP)  # as a second Ctrl-C would come
        partial(*args)  # type: ignore[arg-type]

    monkeypatch.setattr(launcher, "launch", ticks_then_interrupted)
    monkeypatch.setattr(outcome, "_partial_metrics", hit_again)
    old = signal.signal(signal.SIGHUP, raise_second)
    try:
        r = cli_run("launch", str(STATIC), "--set", "run.steps=3", "--out", str(tmp_path / "r"))
        assert signal.getsignal(signal.SIGHUP) is raise_second  # given back
    finally:
        signal.signal(signal.SIGHUP, old)
    assert r.returncode == 130 and "metrics so far (partial)" in r.stderr, r.stderr
    assert json.loads((tmp_path / "r" / "metrics.json").read_text())["partial"] is True


def test_a_part_without_the_recorder_launched_again_leaves_only_its_own_files(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A host's part that records nothing (agents 4-7) run again into its
    folder: nothing is set aside to be put back (it never holds a record),
    so the folder holds this launch's files, not the last one's."""
    import auvhunt as ah
    from auvhunt.fleet import launcher

    out = tmp_path / "part"
    out.mkdir()
    (out / "nodes.json").write_text("the last launch's\n")

    def part_ran(sc: object, folder: Path, *_: object, **kw: object) -> launcher.Launched:
        (folder / "nodes.json").write_text("this launch's\n")
        return launcher.Launched(folder / "record.msgpack", {"agent 4": 1}, None, {}, "r")

    monkeypatch.setattr(launcher, "launch", part_ran)
    fl = ah.launch(ah.load(STATIC), out=out, nodes="agents:4-7", run_id="r",
                   connect=["tcp/127.0.0.1:7447"])
    assert fl.record is None and (out / "nodes.json").read_text() == "this launch's\n"
    assert sorted(p.name for p in out.iterdir()) == ["nodes.json"]


def test_a_part_without_the_recorder_warns_of_the_tls_sessions_refused_at_its_nodes(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The world's host (``--nodes world``, where outsiders knock) has no
    metrics to count what Zenoh refused there: its launch warns of it, and
    ``--strict`` exits 3."""
    from auvhunt.fleet import launcher

    def world_ran(sc: object, folder: Path, *_: object, **__: object) -> launcher.Launched:
        (folder / "logs").mkdir(parents=True)
        (folder / "logs" / "world.log").write_text(
            "2026-12-25T09:00:00.000001Z  WARN acc-0 ThreadId(05) zenoh_link_tls::unicast: "
            "received fatal alert: DecryptError. Hint: increase the system open file limit.\n")
        return launcher.Launched(folder / "record.msgpack", {"world": 1}, 0, {}, "r")

    monkeypatch.setattr(launcher, "launch", world_ran)
    args = ("launch", str(STATIC), "--nodes", "world", "--listen", "tcp/127.0.0.1:7447",
            "--run-id", "r")
    r = cli_run(*args, "--out", str(tmp_path / "a"))
    assert r.returncode == 0, r.stderr
    assert ("warning: Zenoh refused 1 TLS session(s) at this host's nodes (a certificate of "
            "another CA?), the earliest: world: received fatal alert: DecryptError") in r.stderr
    with warnings.catch_warnings():  # a warning is shown once per place in one process
        warnings.simplefilter("always")
        r = cli_run(*args, "--strict", "--out", str(tmp_path / "b"))
    assert r.returncode == 3 and "Zenoh refused 1 TLS session(s)" in r.stderr, r.stderr


def test_the_run_from_before_comes_back_on_every_way_a_launch_ends_without_a_tick(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Nodes that all end well yet leave no tick, or an error of any kind
    in the launcher: the run from before is put back, whole, and the first
    is an error that says so (no metrics made from the old record)."""
    import auvhunt as ah
    from auvhunt.fleet import launcher

    out = tmp_path / "run"
    ah.run(ah.load(STATIC, {"run.steps": 4})).save(out)
    before = {p.name: p.read_bytes() for p in out.iterdir()}

    def no_tick(sc: object, folder: Path, *_: object, **__: object) -> launcher.Launched:
        (folder / "nodes.json").write_text("this launch's\n")
        return launcher.Launched(folder / "record.msgpack", {"world": 1, "recorder": 2}, 0, {},
                                 "r")

    def fails(*_: object, **__: object) -> None:
        raise OSError(24, "Too many open files")

    sc = ah.load(STATIC, {"run.steps": 4})
    monkeypatch.setattr(launcher, "launch", no_tick)
    with pytest.raises(ah.FleetError, match="the recorder wrote no tick of the run; the run "
                                            "from before kept there"):
        ah.launch(sc, out=out)
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    monkeypatch.setattr(launcher, "launch", fails)
    with pytest.raises(OSError, match="Too many open files"):
        ah.launch(sc, out=out)
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before


def test_a_move_aside_cut_short_is_finished_and_a_failed_start_is_no_launched_run(
        tmp_path: Path) -> None:
    """A kill in the middle of setting aside (or putting back) leaves files
    in ``.run-before.part``: the next run into the folder puts them back.
    A launch that failed its start (nodes.json, a record with no tick)
    holds nothing an in-process run would drop: ``auvhunt run`` goes in."""
    import auvhunt as ah
    from auvhunt.api.episodes import take_back

    out = tmp_path / "run"
    ah.run(ah.load(STATIC, {"run.steps": 4})).save(out)
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    (out / ".run-before.part").mkdir()  # cut short after the record moved
    (out / "record.msgpack").rename(out / ".run-before.part" / "record.msgpack")
    assert take_back(out) is False
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    failed = tmp_path / "failed"
    failed.mkdir()
    (failed / "nodes.json").write_text('{"nodes": {}}\n')
    header_only = ah.run(ah.load(STATIC, {"run.steps": 4})).record
    header_only.ticks = []
    header_only.write(failed / "record.msgpack")
    r = cli_run("run", str(STATIC), "--set", "run.steps=4", "--out", str(failed))
    assert r.returncode == 0, r.stderr


def test_a_stop_that_comes_after_the_records_end_marks_nothing_partial(tmp_path: Path) -> None:
    """The metrics of a stopped launch are ``partial`` when its record has
    no footer (the run was cut), and not when the footer is in (the stop came
    after the end, and cut nothing)."""
    import msgpack

    import auvhunt as ah
    from auvhunt.api.outcome import interrupted
    from auvhunt.engine.record import footer_of
    from auvhunt.messages import End
    from auvhunt.scenarios.schema import load

    sc = load(STATIC, ["run.steps=8", "run.settle_steps=8"])
    rec = ah.run(sc).record
    for footer, partial in ((None, True), (footer_of(End(
            8, None, 0.1, [], 0, [0] * sc.fleet.count, [], {}, 1.0, 2.0,
            [0] * sc.fleet.count, [], {}), {}), False)):
        out = tmp_path / str(partial)
        out.mkdir()
        rec.write(out / "record.msgpack")
        if footer is not None:  # as the recorder ends a record (fleet/recorder_node.py)
            with open(out / "record.msgpack", "ab") as fh:
                fh.write(msgpack.packb({"footer": footer}))
        assert Record.read(out / "record.msgpack").footer == footer
        lines = [json.dumps({"tick": t, "tick_ms": 4.0 if t == 7 else 2.0,
                             "arrival_ms": {"0": 1.0 + t}, "late": [], "from": "world"})
                 for t in range(8)]
        lines.insert(3, json.dumps({"tick": 2, "outbox_ms": {"0": 0.5}, "from": "channel"}))
        (out / "telemetry.jsonl").write_text("\n".join(lines) + '\n{"tick": 8, "tick_')
        interrupted(sc, out)
        m = json.loads((out / "metrics.json").read_text())
        assert m["partial"] is partial
        if partial:  # the ticks' wall time from telemetry.jsonl, the cut line left out
            assert m["network"]["tick_ms"] == {"mean": 2.25, "p95": 4.0, "max": 4.0}
            assert m["network"]["command_arrival_ms"]["0"]["max"] == 8.0
