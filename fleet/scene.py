"""Foxglove scenes of a run: live (the viewer node) and from a record (MCAP).

Both build the same messages from the same tick entries, on the same
channels (``docs/distributed.md`` lists them):

- ``/scene`` (``foxglove.SceneUpdate``, frame ``world``, metres, z up): one
  entity per AUV (a sphere of the hull radius, labelled with its id; grey
  once lost), the target (red), each obstacle (a cylinder of its radius and
  a line ring at the safety distance), the packets delivered at the tick (a
  line from sender to receiver) and what each AUV's controller believed (a
  small sphere where it put each neighbour and the target).
- ``/metrics`` (JSON): per tick the formation error (distance from the
  fleet's centroid to the target, m), the ring radius spread (m), the share
  of the tick's settled receptions that were delivered, the live AUVs.

Built on the Foxglove SDK (``foxglove-sdk``: its WebSocket server for the
live view, its MCAP writer for replay); imported only when used.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

SCENE_TOPIC, METRICS_TOPIC = "/scene", "/metrics"
METRICS_SCHEMA = {
    "type": "object", "title": "auvhunt tick metrics",
    "properties": {
        "tick": {"type": "integer"}, "t_s": {"type": "number"},
        "formation_error_m": {"type": "number",
                              "description": "fleet centroid to target (m)"},
        "ring_radius_std_m": {"type": "number",
                              "description": "spread of the distances to the target (m)"},
        "delivered_share": {"type": ["number", "null"],
                            "description": "delivered share of the tick's settled receptions"},
        "live_auvs": {"type": "integer"}}}
FRAME = "world"
RING_POINTS = 48


def tick_metrics(entry: dict[str, Any], n: int) -> dict[str, Any]:
    """The ``/metrics`` message of a tick entry."""
    pos = np.asarray(entry["pos"], dtype=float).reshape(n, 2)
    live = np.asarray(entry["active"], dtype=bool)
    target = np.asarray(entry["target"], dtype=float)
    hunters = pos[live] if live.any() else pos
    radii = np.linalg.norm(hunters - target, axis=1)
    fates = entry.get("fates", [])
    delivered = sum(1 for f in fates if f[3] == 0)
    return {"tick": entry["tick"], "t_s": entry["t"],
            "formation_error_m": float(np.linalg.norm(hunters.mean(axis=0) - target)),
            "ring_radius_std_m": float(radii.std()),
            "delivered_share": delivered / len(fates) if fates else None,
            "live_auvs": int(live.sum())}


class SceneBuilder:
    """Turns tick entries of one run into ``SceneUpdate`` messages."""

    def __init__(self, header: dict[str, Any]) -> None:
        sc = header["scenario"]
        self.n = int(header["count"])
        self.body_m = float(sc["fleet"].get("body_radius_m", 0.5))
        self.safety_m = float(sc["world"]["safety_distance_m"])
        self.radii = [float(o["radius_m"]) for o in sc["obstacles"]]
        self.ids: list[str] = []  # the entity ids of the latest update

    def update(self, entry: dict[str, Any]) -> Any:
        from foxglove.messages import (
            Color,
            CylinderPrimitive,
            LinePrimitive,
            LinePrimitiveLineType,
            Point3,
            Pose,
            SceneEntity,
            SceneUpdate,
            SpherePrimitive,
            TextPrimitive,
            Timestamp,
            Vector3,
        )

        n = self.n
        stamp = Timestamp.from_epoch_secs(float(entry["t"]))
        pos = np.asarray(entry["pos"], dtype=float).reshape(n, 2)
        active = entry["active"]

        def pose(x: float, y: float, z: float = 0.0) -> Any:
            return Pose(position=Vector3(x=x, y=y, z=z))

        def sphere(x: float, y: float, d: float, color: Any) -> Any:
            return SpherePrimitive(pose=pose(x, y), size=Vector3(x=d, y=d, z=d), color=color)

        ids: list[str] = []  # the entities of this update, in order

        def entity(eid: str, **kw: Any) -> Any:
            ids.append(eid)
            return SceneEntity(timestamp=stamp, frame_id=FRAME, id=eid, **kw)

        blue, grey = Color(r=0.2, g=0.45, b=0.9, a=1.0), Color(r=0.5, g=0.5, b=0.5, a=1.0)
        ents = []
        for i in range(n):
            x, y = pos[i].tolist()
            ents.append(entity(f"auv/{i}", spheres=[
                sphere(x, y, 2 * self.body_m, blue if active[i] else grey)],
                texts=[TextPrimitive(pose=pose(x, y, 1.0), billboard=True, font_size=14.0,
                                     scale_invariant=True, text=str(i),
                                     color=Color(r=1, g=1, b=1, a=1))]))
        tx, ty = entry["target"]
        ents.append(entity("target", spheres=[sphere(tx, ty, 1.5, Color(r=0.9, g=0.15,
                                                                         b=0.1, a=1.0))]))
        obstacles = np.asarray(entry["obstacles"], dtype=float).reshape(-1, 2)
        for j, (ox, oy) in enumerate(obstacles.tolist()):
            r = self.radii[j] if j < len(self.radii) else 0.0
            ring = [Point3(x=ox + self.safety_m * math.cos(a), y=oy + self.safety_m * math.sin(a))
                    for a in np.linspace(0, 2 * math.pi, RING_POINTS + 1).tolist()]
            ents.append(entity(f"obstacle/{j}", cylinders=[CylinderPrimitive(
                pose=pose(ox, oy, 0.5), size=Vector3(x=2 * r, y=2 * r, z=1.0),
                bottom_scale=1.0, top_scale=1.0, color=Color(r=0.4, g=0.3, b=0.2, a=0.9))],
                lines=[LinePrimitive(type=LinePrimitiveLineType.LineStrip, thickness=2.0,
                                     scale_invariant=True, points=ring,
                                     color=Color(r=1.0, g=0.6, b=0.0, a=1.0))]))
        links = []
        for f in entry.get("fates", []):
            if f[3] == 0 and f[0] < n and f[2] < n:
                (ax, ay), (bx, by) = pos[f[0]].tolist(), pos[f[2]].tolist()
                links += [Point3(x=ax, y=ay), Point3(x=bx, y=by)]
        ents.append(entity("links", lines=[LinePrimitive(
            type=LinePrimitiveLineType.LineList, thickness=1.0, scale_invariant=True,
            points=links, color=Color(r=0.3, g=0.9, b=0.4, a=0.6))] if links else []))
        for i, belief in enumerate(entry.get("beliefs", [])):
            neighbours, target = belief
            dots = [sphere(x, y, 0.6, Color(r=0.6, g=0.8, b=1.0, a=0.5))
                    for _, x, y in neighbours]
            if len(target) == 2:
                dots.append(sphere(target[0], target[1], 0.6, Color(r=1.0, g=0.5, b=0.5,
                                                                      a=0.5)))
            ents.append(entity(f"belief/{i}", spheres=dots))
        self.ids = ids
        return SceneUpdate(entities=ents)


def export_mcap(record_path: Path, out: Path) -> int:
    """Write a record's ticks as an MCAP file (the ``/scene`` and ``/metrics``
    channels, log time = simulated time); returns the ticks written."""
    import foxglove
    from foxglove.channels import SceneUpdateChannel

    from auvhunt.engine.record import Record

    rec = Record.read(record_path)
    builder = SceneBuilder(rec.header)
    ctx = foxglove.Context()
    with foxglove.open_mcap(out, allow_overwrite=True, context=ctx):
        scene = SceneUpdateChannel(SCENE_TOPIC, context=ctx)
        metrics = foxglove.Channel(METRICS_TOPIC, schema=METRICS_SCHEMA,
                                   message_encoding="json", context=ctx)
        for tick in rec.ticks:
            entry = tick.record()  # the form the live viewer gets too
            t_ns = int(round(float(tick.t) * 1e9))
            scene.log(builder.update(entry), log_time=t_ns)
            metrics.log(tick_metrics(entry, builder.n), log_time=t_ns)
    return len(rec.ticks)


def layout() -> str:
    """A Foxglove layout for these channels: the 3D scene beside plots of
    the formation error and the delivered share (docs/foxglove-layout.json)."""
    import foxglove.layouts as fl

    def plot(path: str, label: str) -> Any:
        return fl.PlotPanel(config=fl.PlotConfig(
            paths=[fl.PlotSeries(value=f"{METRICS_TOPIC}.{path}", label=label)],
            x_axis_val="timestamp"))
    return fl.Layout(content=fl.SplitContainer(direction="row", items=[
        fl.SplitItem(proportion=2, content=fl.ThreeDeePanel(config=fl.ThreeDeeConfig(
            follow_tf=FRAME))),
        fl.SplitItem(proportion=1, content=fl.SplitContainer(direction="column", items=[
            fl.SplitItem(proportion=1, content=plot("formation_error_m",
                                                    "formation error (m)")),
            fl.SplitItem(proportion=1, content=plot("delivered_share", "delivered share")),
        ])),
    ])).to_json()
