"""A replay of a run, one frame per tick (GIF by Pillow, MP4 by ffmpeg)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.patches import Circle

from auvhunt.channel.base import DELIVERED
from auvhunt.engine.record import Record, obstacle_radii_m, scenario_number
from auvhunt.studies.plots import LABELLED_AUVS, auv_colours

LOST = (0.55, 0.55, 0.55, 1.0)


def animation(rec: Record, path: str | Path, title: str = "", fps: int = 10,
              end: str = "") -> int:
    """A replay of the run, one frame per tick (GIF by Pillow, MP4 by ffmpeg,
    from the suffix): AUVs with trails and ids (grey with a cross once lost),
    the target and its track, obstacles with their safety rings, the tick's
    delivered packets as links, every collision so far as a red ring, a key
    to them; ``end`` (the outcome) on the last frame. The frame count."""
    from matplotlib.animation import FFMpegWriter, FuncAnimation, PillowWriter

    pos, tgt, obs = rec.positions, rec.targets, rec.obstacles
    radii = obstacle_radii_m(rec.header)
    safety = scenario_number(rec.header, "world", "safety_distance_m")
    n = pos.shape[1]
    colours = auv_colours(n)
    active = np.array([t.active for t in rec.ticks], dtype=bool)
    hits = [(t.tick, *pos[k, e["agent"]]) for k, t in enumerate(rec.ticks)
            for e in t.events if e["event"] == "collision" and "agent" in e]
    fig = Figure(figsize=(6, 6))
    ax = fig.subplots()
    every = np.concatenate([pos.reshape(-1, 2), tgt, obs.reshape(-1, 2)])
    lo, hi = every.min(axis=0) - 10, every.max(axis=0) + 10
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_aspect("equal")
    ax.grid(alpha=0.3)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    trails = [ax.plot([], [], lw=0.8, color=colours[i])[0] for i in range(n)]
    dots = ax.scatter(pos[0, :, 0], pos[0, :, 1], s=18, c=colours, zorder=3)
    lost = ax.plot([], [], "x", color="0.2", ms=7, zorder=4)[0]
    ids = [ax.text(0, 0, str(i), fontsize=6, zorder=5) for i in range(n)] \
        if n <= LABELLED_AUVS else []
    contacts = ax.plot([], [], "o", mfc="none", mec="red", ms=10, mew=1.2, zorder=4)[0]
    track = ax.plot([], [], "r--", lw=0.8)[0]
    target = ax.plot(*tgt[0], "r*", ms=12)[0]
    bodies = [Circle(obs[0, j], r, color="0.3", alpha=0.6) for j, r in enumerate(radii)]
    rings = [Circle(obs[0, j], safety, fill=False, ls="--", color="0.5", lw=0.6)
             for j in range(len(radii))]
    for patch in (*bodies, *rings):
        ax.add_patch(patch)
    links = ax.plot([], [], color="tab:green", lw=0.5, alpha=0.6)[0]
    label = ax.set_title(title, fontsize=8)
    _key(ax)

    def frame(k: int) -> list:
        for i, line in enumerate(trails):
            line.set_data(pos[: k + 1, i, 0], pos[: k + 1, i, 1])
        dots.set_offsets(pos[k])
        dots.set_facecolor([c if active[k, i] else LOST for i, c in enumerate(colours)])
        gone = ~active[k]
        lost.set_data(pos[k, gone, 0], pos[k, gone, 1])
        for i, text in enumerate(ids):
            text.set_position((pos[k, i, 0] + 0.8, pos[k, i, 1] + 0.8))
        tick = rec.ticks[k].tick
        contacts.set_data([x for t, x, _ in hits if t <= tick],
                          [y for t, _, y in hits if t <= tick])
        target.set_data([tgt[k, 0]], [tgt[k, 1]])
        track.set_data(tgt[: k + 1, 0], tgt[: k + 1, 1])
        for j in range(len(radii)):
            bodies[j].center = rings[j].center = tuple(obs[k, j])
        xs: list[float] = []
        ys: list[float] = []
        for f in rec.ticks[k].fates.in_reach():
            if f.outcome == DELIVERED and f.sender < n and f.receiver < n:
                xs += [pos[k, f.sender, 0], pos[k, f.receiver, 0], np.nan]
                ys += [pos[k, f.sender, 1], pos[k, f.receiver, 1], np.nan]
        links.set_data(xs, ys)
        shown = f"{title}  t = {rec.ticks[k].t:.0f} s".strip()
        label.set_text(shown + (f", {int(gone.sum())} lost" if gone.any() else "")
                       + (f"\n{end}" if end and k == len(rec.ticks) - 1 else ""))
        return [*trails, dots, lost, *ids, contacts, track, target, *bodies, *rings, links,
                label]

    frames = len(rec.ticks)
    anim = FuncAnimation(fig, frame, frames=frames, blit=False)
    writer = FFMpegWriter(fps=fps) if str(path).endswith(".mp4") else PillowWriter(fps=fps)
    anim.save(str(path), writer=writer, dpi=80)
    return frames


def _key(ax: Axes) -> None:
    """The legend of what a frame draws."""
    for style, text in ((dict(marker="o", ls="-", color="tab:blue", ms=4), "AUVs, their trails"),
                        (dict(marker="*", ls="--", color="r", ms=8), "target, its track"),
                        (dict(ls="-", color="tab:green"), "packet delivered this tick"),
                        (dict(marker="o", ls="none", mfc="none", mec="red", ms=8),
                         "collision so far"),
                        (dict(marker="x", ls="none", color="0.2"), "AUV lost")):
        ax.plot([], [], label=text, **style)  # type: ignore[arg-type]
    ax.legend(loc="lower right", fontsize=6)
