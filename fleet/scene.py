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
live view, its MCAP writer for replay, ``recording.py``); imported only when
used.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from auvhunt.channel.base import DELIVERED
from auvhunt.engine.record import RecordHeader, obstacle_radii_m, scenario_number
from auvhunt.messages import JsonMap, TickEntry

if TYPE_CHECKING:
    from foxglove.layouts import PlotPanel
    from foxglove.messages import (
        Color,
        CylinderPrimitive,
        LinePrimitive,
        Pose,
        SceneEntity,
        SceneUpdate,
        SpherePrimitive,
        TextPrimitive,
    )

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


def tick_metrics(entry: TickEntry, n: int) -> JsonMap:
    """The ``/metrics`` message of a tick entry."""
    pos = np.asarray(entry.pos, dtype=float).reshape(n, 2)
    live = np.asarray(entry.active, dtype=bool)
    target = np.asarray(entry.target, dtype=float)
    hunters = pos[live] if live.any() else pos
    radii = np.linalg.norm(hunters - target, axis=1)
    fates = entry.fates
    delivered = sum(1 for f in fates.in_reach() if f.outcome == DELIVERED)
    return {"tick": entry.tick, "t_s": entry.t,
            "formation_error_m": float(np.linalg.norm(hunters.mean(axis=0) - target)),
            "ring_radius_std_m": float(radii.std()),
            "delivered_share": delivered / len(fates) if fates else None,
            "live_auvs": int(live.sum())}


class SceneBuilder:
    """Turns tick entries of one run into ``SceneUpdate`` messages."""

    def __init__(self, header: RecordHeader) -> None:
        self.n = header["count"]
        self.body_m = scenario_number(header, "fleet", "body_radius_m", 0.5)
        self.safety_m = scenario_number(header, "world", "safety_distance_m")
        self.radii = obstacle_radii_m(header)
        self.ids: list[str] = []  # the entity ids of the latest update

    def update(self, entry: TickEntry) -> SceneUpdate:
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
        stamp = Timestamp.from_epoch_secs(float(entry.t))
        pos = np.asarray(entry.pos, dtype=float).reshape(n, 2)
        active = entry.active

        def pose(x: float, y: float, z: float = 0.0) -> Pose:
            return Pose(position=Vector3(x=x, y=y, z=z))

        def sphere(x: float, y: float, d: float, color: Color) -> SpherePrimitive:
            return SpherePrimitive(pose=pose(x, y), size=Vector3(x=d, y=d, z=d), color=color)

        ids: list[str] = []  # the entities of this update, in order

        def entity(eid: str, spheres: list[SpherePrimitive] | None = None,
                   texts: list[TextPrimitive] | None = None,
                   cylinders: list[CylinderPrimitive] | None = None,
                   lines: list[LinePrimitive] | None = None) -> SceneEntity:
            ids.append(eid)
            return SceneEntity(timestamp=stamp, frame_id=FRAME, id=eid, spheres=spheres,
                               texts=texts, cylinders=cylinders, lines=lines)

        blue, grey = Color(r=0.2, g=0.45, b=0.9, a=1.0), Color(r=0.5, g=0.5, b=0.5, a=1.0)
        ents = []
        for i in range(n):
            x, y = pos[i].tolist()
            ents.append(entity(f"auv/{i}", spheres=[
                sphere(x, y, 2 * self.body_m, blue if active[i] else grey)],
                texts=[TextPrimitive(pose=pose(x, y, 1.0), billboard=True, font_size=14.0,
                                     scale_invariant=True, text=str(i),
                                     color=Color(r=1, g=1, b=1, a=1))]))
        tx, ty = entry.target
        ents.append(entity("target", spheres=[sphere(tx, ty, 1.5, Color(r=0.9, g=0.15,
                                                                         b=0.1, a=1.0))]))
        obstacles = np.asarray(entry.obstacles, dtype=float).reshape(-1, 2)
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
        for f in entry.fates.in_reach():
            if f.outcome == DELIVERED and f.sender < n and f.receiver < n:
                (ax, ay), (bx, by) = pos[f.sender].tolist(), pos[f.receiver].tolist()
                links += [Point3(x=ax, y=ay), Point3(x=bx, y=by)]
        ents.append(entity("links", lines=[LinePrimitive(
            type=LinePrimitiveLineType.LineList, thickness=1.0, scale_invariant=True,
            points=links, color=Color(r=0.3, g=0.9, b=0.4, a=0.6))] if links else []))
        for i, belief in enumerate(entry.beliefs):
            neighbours, target = belief
            dots = [sphere(x, y, 0.6, Color(r=0.6, g=0.8, b=1.0, a=0.5))
                    for _, x, y in neighbours]
            if len(target) == 2:
                dots.append(sphere(target[0], target[1], 0.6, Color(r=1.0, g=0.5, b=0.5,
                                                                      a=0.5)))
            ents.append(entity(f"belief/{i}", spheres=dots))
        self.ids = ids
        return SceneUpdate(entities=ents)


def layout() -> str:
    """A Foxglove layout for these channels: the 3D scene beside plots of
    the formation error and the delivered share (docs/foxglove-layout.json)."""
    import foxglove.layouts as fl

    def plot(path: str, label: str) -> PlotPanel:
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
