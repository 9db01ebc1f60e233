"""The viewer node: a running fleet, live in Foxglove.

Reads what the recorder reads (the world's tick entries on ``rec``, the
channel's fates on ``chan``) and serves each complete tick as a Foxglove
WebSocket server (protocol ``foxglove.websocket.v1``) on ``--port``: the
``/scene`` and ``/metrics`` channels of auvhunt.fleet.scene. It puts nothing
on the fleet's keys and has no liveliness token, so the fleet neither waits
for it nor notices it leave; it may join a run already going. It ends a
moment after the world's 'end'.
"""

from __future__ import annotations

import dataclasses
import time

from auvhunt.engine.record import record_header
from auvhunt.fleet.bus import NodeOptions, open_bus, say
from auvhunt.fleet.scene import (
    METRICS_SCHEMA,
    METRICS_TOPIC,
    SCENE_TOPIC,
    SceneBuilder,
    tick_metrics,
)
from auvhunt.messages import (
    ChannelReport,
    MessageError,
    Refuse,
    Rejoin,
    Sizes,
    Start,
    TickEntry,
    control_from_wire,
)
from auvhunt.scenarios.schema import Scenario

LINGER_S = 1.0  # after the end, so a client gets the last tick


def main(sc: Scenario, opts: NodeOptions, host: str, port: int) -> int:
    """Serve run ``opts.run_id`` on ws://HOST:PORT until the world ends it."""
    import foxglove
    from foxglove.channels import SceneUpdateChannel

    n, sizes = sc.fleet.count, Sizes(sc.fleet.count, len(sc.obstacles))
    builder = SceneBuilder(record_header(sc))
    ctx = foxglove.Context()
    server = foxglove.start_server(name=f"auvhunt {opts.run_id}", host=host, port=port,
                                   context=ctx)
    say("viewer", 0, "info", f"Foxglove WebSocket server on ws://{host}:{server.port}")
    scene = SceneUpdateChannel(SCENE_TOPIC, context=ctx)
    metrics = foxglove.Channel(METRICS_TOPIC, schema=METRICS_SCHEMA, message_encoding="json",
                               context=ctx)
    try:
        with open_bus(opts, "viewer") as bus:
            bus.listen("rec", "chan", "ctl")
            bus.announce(token=False)
            world: dict[int, TickEntry] = {}
            chan: dict[int, ChannelReport] = {}
            while True:
                tag, _key, payload, _ = bus.get()
                try:
                    if tag == "ctl":
                        if not isinstance(control_from_wire(payload, sizes),
                                          Start | Rejoin | Refuse):
                            time.sleep(LINGER_S)  # the world's 'end' or 'abort'
                            return 0
                        continue
                    if tag == "rec":
                        entry = TickEntry.from_wire(payload, sizes)
                        world[entry.tick] = entry
                    elif tag == "chan":
                        rep = ChannelReport.from_wire(payload, sizes)
                        chan[rep.tick] = rep
                except MessageError:
                    bus.counts.drop()
                    continue
                for tick in sorted(t for t in world if world[t].final or t in chan):
                    entry = world.pop(tick)
                    part = chan.pop(tick, None)
                    if part is not None:
                        entry = dataclasses.replace(entry, fates=part.fates)
                    scene.log(builder.update(entry))
                    metrics.log(tick_metrics(entry, n))
    finally:
        server.stop()
