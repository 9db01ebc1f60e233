"""Replays of a record: MCAP for Foxglove, an animation, the shipped layout."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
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
    # /events and /telemetry only when the run has some (a launched run's telemetry)
    assert sorted(topics.values()) == ["/commands", "/metrics", "/packets", "/scene"]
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


def read_mcap(path: Path) -> tuple[dict[str, str], dict[str, list[tuple[int, object]]]]:
    """An MCAP file's metadata and its messages by topic (log time, the
    message: JSON decoded, protobuf (foxglove.Log) decoded by its schema)."""
    from mcap.reader import make_reader
    from mcap_protobuf.decoder import DecoderFactory

    with open(path, "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        meta = {k: v for m in reader.iter_metadata() if m.name == "auvhunt"
                for k, v in m.metadata.items()}
        topics: dict[str, list[tuple[int, object]]] = {}
        for _schema, channel, message, *decoded in reader.iter_decoded_messages(
                topics=["/events"]):
            topics.setdefault(channel.topic, []).append((message.log_time, decoded[0]))
        fh.seek(0)
        for _schema, channel, message in make_reader(fh).iter_messages():
            if channel.topic != "/events":
                data = (json.loads(message.data) if channel.message_encoding == "json"
                        else message.data)
                topics.setdefault(channel.topic, []).append((message.log_time, data))
    return meta, topics


def test_export_keeps_the_runs_metadata_events_commands_and_packets(tmp_path: Path) -> None:
    from auvhunt.engine.record import Record
    from auvhunt.scenarios.schema import digest

    sc = load(ROOT / "scenarios" / "deploy_faults.toml")
    ah.run(sc).save(tmp_path)
    rec = Record.read(tmp_path / "record.msgpack")
    assert ah.export(tmp_path / "record.msgpack", tmp_path / "run.mcap") == len(rec.ticks)
    meta, topics = read_mcap(tmp_path / "run.mcap")
    assert meta["scenario"] == "deploy_faults" and meta["seed"] == "0"
    assert meta["scenario_digest"] == digest(sc) and meta["runtime"] == "in-process"
    assert meta["log_time"] == "simulated time" and meta["auvhunt_version"]
    assert json.loads(meta["scenario_values"])["fleet"]["count"] == 8
    events = [e for t in rec.ticks for e in t.events]
    assert {e["event"] for e in events} >= {"agent_lost", "collision"}
    logs = [log for _, log in topics["/events"]]
    assert [log.name for log in logs] == [e["event"] for e in events]
    assert logs[0].message.startswith(f"tick {events[0]['tick']}: {events[0]['event']}")
    commands = [d for _, d in topics["/commands"]]
    assert [c["accel_mps2"] for c in commands] == [t.accel for t in rec.ticks]
    fates = [d["fates"] for _, d in topics["/packets"]]
    assert [len(f) for f in fates] == [len(t.fates) for t in rec.ticks]
    assert "telemetry" not in meta and "/telemetry" not in topics  # none in-process


@pytest.mark.process
def test_export_of_a_launched_run_is_on_its_wall_clock(tmp_path: Path) -> None:
    from auvhunt.engine.record import Record

    sc = load(ROOT / "scenarios" / "deploy_faults.toml", {"run.clock": "lockstep"})
    fleet = ah.launch(sc, out=tmp_path / "fleet")
    record = tmp_path / "fleet" / "record.msgpack"
    ah.export(record, tmp_path / "run.mcap")
    meta, topics = read_mcap(tmp_path / "run.mcap")
    assert meta["run_id"] == fleet.run_id and meta["runtime"] == "distributed"
    assert meta["log_time"] == "wall clock"
    foot = Record.read(record).footer
    assert foot is not None
    span = (round(foot["first_tick_wall"] * 1e9), round(foot["end_wall"] * 1e9))
    times = [t for msgs in topics.values() for t, _ in msgs]
    assert span[0] <= min(times) <= max(times) <= span[1]
    names = [log.name for _, log in topics["/events"]]
    assert "fault" in names and "agent_lost" in names  # the launcher's and the world's
    lines = (tmp_path / "fleet" / "telemetry.jsonl").read_text().splitlines()
    assert len(topics["/telemetry"]) == len(lines)
    # the same launch cut short (its record without the footer): still the launch's
    cut = Record.read(record)
    cut.footer = None
    cut.write(record)
    ah.export(record, tmp_path / "cut.mcap")
    meta, _ = read_mcap(tmp_path / "cut.mcap")
    assert meta["run_id"] == fleet.run_id
    assert meta["runtime"] == "distributed, cut short (no footer)"
    assert meta["log_time"].startswith("simulated time (the footer of a launch")



def test_the_animation_marks_lost_auvs_contacts_and_ids(tmp_path: Path) -> None:
    from PIL import Image

    from auvhunt.engine.record import Record

    ah.run(load(ROOT / "scenarios" / "deploy_faults.toml")).save(tmp_path)
    rec = Record.read(tmp_path / "record.msgpack")
    assert not all(rec.ticks[-1].active)  # agent 3 is lost
    assert any(e["event"] == "collision" for t in rec.ticks for e in t.events)
    out = tmp_path / "run.gif"
    assert ah.animate(tmp_path / "record.msgpack", out) == len(rec.ticks)

    def red_pixels(k: int) -> int:
        with Image.open(out) as im:
            im.seek(k)
            rgb = np.asarray(im.convert("RGB"), dtype=int)
        return int(((rgb[:, :, 0] > 200) & (rgb[:, :, 1] < 60) & (rgb[:, :, 2] < 60)).sum())

    # the first frame has the target's red star only; the last also the red
    # ring of each contact
    assert red_pixels(len(rec.ticks) - 1) > red_pixels(0) + 10


def test_export_replaces_its_own_file_but_no_other(record: Path, tmp_path: Path,
                                                   capsys) -> None:
    """An earlier export at ``--mcap`` is replaced (a rerun); a bus recording
    (nothing can make it again) or a file that is not MCAP is kept, exit 2,
    unless ``--force``."""
    from mcap.writer import Writer

    from auvhunt.api.files import _an_export

    out = tmp_path / "run.mcap"
    assert main(["export", str(record), "--mcap", str(out)]) == 0
    assert _an_export(out)
    assert main(["export", str(record), "--mcap", str(out)]) == 0
    bus = tmp_path / "bus.mcap"
    with open(bus, "wb") as fh:
        w = Writer(fh)
        w.start("auvhunt-bus", "auvhunt")
        w.add_metadata("auvhunt bus", {"run": "r"})
        w.finish()
    bus_bytes = bus.read_bytes()
    other = tmp_path / "notes.mcap"
    other.write_text("not MCAP")
    for path in (bus, other):
        held = path.read_bytes()
        capsys.readouterr()
        assert main(["export", str(record), "--mcap", str(path)]) == 2
        err = capsys.readouterr().err
        assert f"--mcap {path}: the file is there and is not an export" in err, err
        assert path.read_bytes() == held
    assert main(["export", str(record), "--mcap", str(bus), "--force"]) == 0
    assert bus.read_bytes() != bus_bytes and _an_export(bus)
