"""Ctrl-C during a launch, in this process (``cli.main``, the launch
replaced by one that is interrupted): exit 130, a line that names what was
kept, and nothing of an earlier run passed off as this one's. No process
is started (the fast tier)."""

from __future__ import annotations

from pathlib import Path

import pytest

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


def test_an_interrupt_of_a_relaunch_leaves_nothing_of_the_run_before(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The same run launched again into its folder and interrupted before
    the recorder wrote: the earlier run's record is not passed off as this
    one's (nor its metrics made from it)."""
    import auvhunt as ah
    from auvhunt.fleet import launcher

    out = tmp_path / "run"
    ah.run(ah.load(STATIC, {"run.steps": 4})).save(out)

    def interrupted(*_: object, **__: object) -> None:
        raise KeyboardInterrupt

    monkeypatch.setattr(launcher, "launch", interrupted)
    r = cli_run("launch", str(STATIC), "--set", "run.steps=4", "--out", str(out))
    assert r.returncode == 130, r.stderr
    assert "before the first tick: no record" in r.stderr, r.stderr
    assert not (out / "record.msgpack").exists() and not (out / "metrics.json").exists()
