"""Replays of a record: MCAP for Foxglove, an animation, the shipped layout."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

import auvhunt as ah
from auvhunt.cli import main
from auvhunt.scenarios.schema import load
from tests.conftest import ROOT, STATIC


@pytest.fixture(scope="module")
def record(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("rec")
    ah.run(load(STATIC, {"run.steps": 20})).save(out)
    return out / "record.msgpack"


def test_export_writes_one_scene_message_per_tick(record: Path, tmp_path: Path) -> None:
    from mcap.reader import make_reader

    from auvhunt.engine.record import Record

    out = tmp_path / "run.mcap"
    assert main(["export", str(record), "--mcap", str(out)]) == 0
    ticks = Record.read(record).ticks
    with open(out, "rb") as fh:
        reader = make_reader(fh)
        summary = reader.get_summary()
        topics = {c.id: c.topic for c in summary.channels.values()}
        schemas = {c.topic: summary.schemas[c.schema_id].name
                   for c in summary.channels.values()}
        times: dict[str, list[int]] = {}
        last_metrics = None
        for _schema, channel, message in reader.iter_messages():
            times.setdefault(channel.topic, []).append(message.log_time)
            if channel.topic == "/metrics":
                last_metrics = json.loads(message.data)
    assert sorted(topics.values()) == ["/metrics", "/scene"]
    assert schemas["/scene"] == "foxglove.SceneUpdate"
    assert len(times["/scene"]) == len(times["/metrics"]) == len(ticks)
    # log time is the simulated time of each tick, in ns
    assert times["/scene"] == [round(t.t * 1e9) for t in ticks]
    assert last_metrics["tick"] == ticks[-1].tick and last_metrics["live_auvs"] == 8


def test_a_scene_holds_every_auv_the_target_the_obstacles_and_beliefs(record: Path) -> None:
    from auvhunt.engine.record import Record
    from auvhunt.fleet.scene import SceneBuilder

    rec = Record.read(record)
    builder = SceneBuilder(rec.header)
    update = builder.update(rec.ticks[10])
    ids = sorted(builder.ids)
    assert ids == sorted([*(f"auv/{i}" for i in range(8)), "target", "obstacle/0",
                          "obstacle/1", "links", *(f"belief/{i}" for i in range(8))])
    assert len(update.encode()) > 1000


def test_animate_writes_one_frame_per_tick(record: Path, tmp_path: Path) -> None:
    from PIL import Image

    from auvhunt.engine.record import Record

    out = tmp_path / "run.gif"
    assert main(["plot", str(record), "--animate", str(out)]) == 0
    with Image.open(out) as im:
        assert im.n_frames == len(Record.read(record).ticks)


def test_bad_replay_arguments_are_exit_2(record: Path, tmp_path: Path, capsys) -> None:
    assert main(["export", str(tmp_path / "nope.msgpack"), "--mcap", "x.mcap"]) == 2
    assert main(["export", str(record), "--mcap", str(tmp_path / "x.json")]) == 2
    assert main(["plot", str(record), "--animate", str(tmp_path / "x.avi")]) == 2
    err = capsys.readouterr().err
    assert "nope.msgpack: file not found" in err and "give a .mcap file" in err
    assert "give a .gif or .mp4 file" in err


def test_the_shipped_layout_is_the_one_for_these_channels() -> None:
    from auvhunt.fleet.scene import layout

    shipped = json.loads((ROOT / "docs" / "foxglove-layout.json").read_text())
    assert shipped == json.loads(layout())
