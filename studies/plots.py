"""Figures in the manner of the paper's Figs. 4-11, drawn from a record.

Figures are made as ``matplotlib.figure.Figure`` objects and saved straight
to files: no pyplot state and no backend is chosen, so importing this
module changes nothing for a notebook or a script that draws its own.
AUVs are labelled by their ids, 0 to n - 1, as in logs and metrics.
"""

from __future__ import annotations

import re
import textwrap
from collections.abc import Sequence
from pathlib import Path

import matplotlib
import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.patches import Circle

from auvhunt.engine.record import Record, obstacle_radii_m, scenario_number
from auvhunt.messages import Value
from auvhunt.studies.measures import obstacle_distances
from auvhunt.studies.montecarlo import as_number, value_text
from auvhunt.studies.results import ControllerSummary, SweepPoint

_CMAP = matplotlib.colormaps["tab10"]


LABELLED_AUVS = 32  # up to this fleet size, each AUV's id is written beside it


def _safety_m(rec: Record) -> float:
    return scenario_number(rec.header, "world", "safety_distance_m")


def auv_colours(n: int) -> list[tuple[float, float, float, float]]:
    """One colour per AUV, none repeated: tab10 up to 10, tab20 up to 20,
    beyond that evenly along turbo."""
    if n <= 10:
        return [_CMAP(i) for i in range(n)]
    if n <= 20:
        return [matplotlib.colormaps["tab20"](i) for i in range(n)]
    return [matplotlib.colormaps["turbo"](v) for v in np.linspace(0.05, 0.95, n)]


LEGEND_AUVS = 20  # up to this many AUVs, each has its line in a legend


def _lost_at(active: np.ndarray, i: int) -> list[int]:
    """The ticks at which AUV ``i`` went from active to lost."""
    return [k for k in range(1, len(active)) if active[k - 1, i] and not active[k, i]]


def _draw_tracks(ax: Axes, rec: Record) -> None:
    """Each AUV's track in its colour; where it was lost (``active`` false:
    its node gone) dashed and faint, with an x where it was lost."""
    pos = rec.positions
    n = pos.shape[1]
    active = np.array([t.active for t in rec.ticks], dtype=bool).reshape(len(rec.ticks), n)
    colours = auv_colours(n)
    for i in range(n):
        lost = _lost_at(active, i)
        # a large fleet: one legend line for all (a line per AUV would
        # cover the plot)
        label = (f"AUV {i}" if n <= LEGEND_AUVS
                 else f"AUVs 0-{n - 1} (colour by id)" if i == 0 else None)
        if label and lost and n <= LEGEND_AUVS:
            label += f" (lost at t = {rec.ticks[lost[0]].t:g} s"
            label += ")" if not active[-1, i] else ", back)"
        track = np.where(active[:, i, None], pos[:, i], np.nan)
        ax.plot(track[:, 0], track[:, 1], lw=1.0, color=colours[i], label=label)
        if lost:  # the lost ticks and the active ticks either side, so the lines join
            off = ~active[:, i]
            near = off | np.append(off[1:], False) | np.insert(off[:-1], 0, False)
            gone = np.where(near[:, None], pos[:, i], np.nan)
            ax.plot(gone[:, 0], gone[:, 1], "--", lw=0.9, color=colours[i], alpha=0.55)
            ax.plot(pos[lost, i, 0], pos[lost, i, 1], "x", ms=8, mew=2, color=colours[i])
        ax.plot(*pos[0, i], "o", ms=3, color=colours[i])
    if not active.all():
        ax.plot([], [], "kx--", lw=0.9, ms=7, alpha=0.7, label="lost (node gone): x, then dashed")


def draw_trajectories(ax: Axes, rec: Record, title: str = "") -> None:
    """The tracks, the target, the obstacles and the final ring, joining the
    AUVs active at the end (a lost AUV is not part of the formation)."""
    pos, tgt, obs = rec.positions, rec.targets, rec.obstacles
    radii = obstacle_radii_m(rec.header)
    safety = _safety_m(rec)
    _draw_tracks(ax, rec)
    ax.plot(tgt[:, 0], tgt[:, 1], "r--", lw=1.2, label="target")
    ax.plot(*tgt[-1], "r*", ms=12)
    moving = [j for j in range(len(radii)) if np.ptp(obs[:, j], axis=0).any()]
    for j, r in enumerate(radii):
        ax.plot(obs[:, j, 0], obs[:, j, 1], ":", color="0.4", lw=0.8,
                label="moving obstacle: path, faint at its start" if moving[:1] == [j]
                else None)
        for k in ([0, len(obs) - 1] if j in moving else [len(obs) - 1]):
            ax.add_patch(Circle(obs[k, j], r, color="0.3", alpha=0.6 if k else 0.25))
        ax.add_patch(Circle(obs[-1, j], safety, fill=False, ls="--", color="0.5", lw=0.6))
    final = pos[-1][np.asarray(rec.ticks[-1].active, dtype=bool)]
    # in order of bearing from their centre: a polygon that never crosses
    # itself (the ring around a captured target; a target outside the group
    # made a tangle of the order of bearing from it). Named for what it is:
    # the positions at the end, a capture or not (the title says which)
    centre = final.mean(axis=0) if len(final) else tgt[-1]
    ring = final[np.argsort(np.arctan2(*(final - centre).T[::-1]))]
    ax.fill(ring[:, 0], ring[:, 1], fill=False, ec="k", lw=0.8,
            label="active AUVs at the end, joined")
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(title)
    ax.grid(alpha=0.3)


def world_text(rec: Record) -> str:
    """'world drawn for seed 3: 14 obstacles, 6 of them moving' for a
    generated world; '' for the scenario's own."""
    drawn = rec.header.get("world_drawn")
    if not drawn:
        return ""
    table = drawn.get("generate")
    moving = table.get("moving_obstacles", 0) if isinstance(table, dict) else 0
    return (f"world drawn for seed {rec.header['seed']}: {drawn['obstacles_drawn']} obstacles"
            + (f", {moving} of them moving" if moving else ""))


def _wrapped(title: str, width: int) -> str:
    """A title's lines folded at ``width`` characters: a long list of
    overrides wraps instead of running off the figure's edges."""
    return "\n".join(textwrap.fill(line, width, break_on_hyphens=False)
                     for line in title.split("\n"))


def suptitle(fig: Figure, title: str) -> None:
    """The figure's title, folded to its width (about 10 characters an inch)."""
    fig.suptitle(_wrapped(title, int(fig.get_figwidth() * 10)))


def trajectory_figure(rec: Record, path: str | Path, title: str = "",
                      metadata: dict[str, str] | None = None) -> None:
    """Trajectories with obstacles and the final formation (cf. Figs. 4, 6, 8, 10);
    a drawn world says so under the title. ``metadata``: the PNG's text."""
    fig = Figure(figsize=(8.5, 6.5))
    ax = fig.subplots()
    world = world_text(rec)
    text = _wrapped(title, 72)
    draw_trajectories(ax, rec, text + (f"\n{world}" if world else ""))
    if text.count("\n") > 2:
        ax.title.set_fontsize(8)
    # beside the plot, not on it: wherever it sat inside, some world's paths
    # or obstacles ran under it
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0)
    fig.tight_layout()
    fig.savefig(path, dpi=120, metadata=metadata, bbox_inches="tight")  # the legend whole


def detail_figure(rec: Record, path: str | Path, title: str = "",
                  completion_step: int | None = None,
                  metadata: dict[str, str] | None = None) -> None:
    """Start, obstacle passage, centre-to-target distance, obstacle distances
    (cf. Figs. 5, 7, 9, 11)."""
    pos, tgt, obs = rec.positions, rec.targets, rec.obstacles
    t = np.array([k.t for k in rec.ticks])
    fig = Figure(figsize=(11, 9))
    axes = fig.subplots(2, 2)
    a, b, c, d = axes.ravel()
    cmap = _CMAP
    n = pos.shape[1]
    every = 1 if n <= LABELLED_AUVS else -(-n // 16)  # beyond 32 AUVs, 16 ids or so
    for i in range(n):
        a.plot(*pos[0, i], "o", color=cmap(i % 10), ms=6 if n <= LABELLED_AUVS else 3)
        if i % every == 0 or i == n - 1:
            a.annotate(str(i), pos[0, i], fontsize=7, xytext=(3, 3),
                       textcoords="offset points")
    a.set_xlabel("x (m)")
    a.set_ylabel("y (m)")
    span = np.ptp(pos[0], axis=0)
    # a block of starts much taller than wide (or wider than tall) fills the panel
    a.set_aspect("equal" if span.min() > 0 and span.max() / span.min() < 3 else "auto")
    a.set_title("(a) initial positions" + (f" (one id in {every} written)" if every > 1 else ""))
    a.grid(alpha=0.3)
    draw_trajectories(b, rec, "(b) passing the obstacles")
    if obs.shape[1]:
        cen = obs[:, :, :].reshape(-1, 2)
        b.set_xlim(cen[:, 0].min() - 25, cen[:, 0].max() + 25)
        b.set_ylim(cen[:, 1].min() - 25, cen[:, 1].max() + 25)
    err = np.linalg.norm(pos.mean(axis=1) - tgt, axis=1)
    c.plot(t, err, "k")
    c.axhline(1.0, color="r", ls="--", lw=0.8, label="1 m")
    if completion_step is not None:
        c.axvline(t[completion_step], color="g", ls=":", label=f"complete at {completion_step}")
    c.set_xlabel("time (s)")
    c.set_ylabel("formation centre to target (m)")
    c.set_yscale("log")
    c.legend()
    c.set_title("(c) formation centre to target")
    c.grid(alpha=0.3)
    if obs.shape[1]:
        dist = obstacle_distances(pos, obs)
        styles = ["-", "--", ":", "-."]
        for j in range(obs.shape[1]):
            for i in range(pos.shape[1]):
                d.plot(t, dist[:, i, j], styles[j % 4], color=cmap(i % 10), lw=0.8,
                       label=None if j else f"AUV {i}" if pos.shape[1] <= LEGEND_AUVS
                       else f"AUVs 0-{pos.shape[1] - 1}" if i == 0 else None)
        for j in range(obs.shape[1]):  # which line style is which obstacle
            d.plot([], [], styles[j % 4], color="k", lw=0.8, label=f"obstacle {j}")
        safety = _safety_m(rec)
        d.axhline(safety, color="r", lw=1, label=f"safety {safety:g} m")
        d.set_ylim(0, 40)
        d.legend(fontsize=6, ncol=2)
    d.set_xlabel("time (s)")
    d.set_ylabel("distance to obstacle centre (m)")
    d.set_title("(d) distance to each obstacle (line style = obstacle)")
    d.grid(alpha=0.3)
    suptitle(fig, title)
    fig.tight_layout()
    fig.savefig(path, dpi=110, metadata=metadata)


def _ci(s: ControllerSummary, *path: str) -> list[float]:
    """A summary's 95 % interval at ``path`` (NaNs when there is none)."""
    node: object = s
    for key in path:
        node = node.get(key) if isinstance(node, dict) else None
    ci = node.get("ci95") if isinstance(node, dict) else None
    return [float(v) for v in ci] if ci else [float("nan")] * 2


def short_label(key: str, value: Value) -> str:
    """'fleet.estimator=kalman' as a legend says it: 'estimator kalman', with
    the key's unit from the schema ('loss_probability 0.3')."""
    unit = key_unit(key)
    name = key.rsplit(".", 1)[-1]
    return f"{name} {value_text(value)}" + ("" if unit in ("-", "") else f" {unit}")


MARKERS = ("o", "^", "s", "D", "v", "P", "X", "*")


def _mean(s: ControllerSummary, *path: str) -> float:
    """A summary's mean at ``path`` (NaN when there is none)."""
    node: object = s
    for key in path:
        node = node.get(key) if isinstance(node, dict) else None
    value = node.get("mean") if isinstance(node, dict) else node
    return float("nan") if value is None else float(value)  # type: ignore[arg-type]


# The panels of a sweep figure: (key, title, y label); those whose entries
# have a ``<key>_ci95`` are drawn with their 95 % intervals. Panel (a) also
# draws the safe success rate, dashed, in each line's colour.
PANELS = (("success", "(a) success (solid) and safe success (dashed)",
           "rate (Wilson 95 %)"),
          ("capture", "(b) time to capture", "steps, failures = run length (95 % CI)"),
          ("hulls", "(c) hull contacts", "hull-on-hull contacts per run (95 % CI)"),
          ("delivered", "(d) packets delivered", "share of (packet, receiver) pairs"),
          ("neighbour", "(e) neighbour error", "neighbour RMSE (m, 95 % CI)"),
          ("aoi", "(f) age of the target fix (dotted, right: share with none)",
           "target AoI (s, 95 % CI)"),
          ("connected", "(g) communication graph", "share of ticks connected (95 % CI)"))


def sweep_series(rows: Sequence[SweepPoint], keys: list[str]
                 ) -> tuple[list[str], dict[str, list[dict]]]:
    """A sweep's points as lines over its first axis: the first axis's values
    (sorted when they are all numbers, in grid order otherwise), and per line
    (the other axes' values and the controller) one entry per value with its
    success rate, Wilson interval, time to capture (interval clipped to the
    run length) and the mechanism figures."""
    xs: list[str] = []
    lines: dict[str, list[dict]] = {}
    many = len({c for r in rows for c in r["summary"]["controllers"]}) > 1
    for row in rows:
        x = value_text(row["values"][keys[0]])
        if x not in xs:
            xs.append(x)
        rest = [short_label(k, row["values"][k]) for k in keys[1:]]
        steps = row["summary"].get("run_steps")
        for c, s in row["summary"]["controllers"].items():
            label = ", ".join([*rest, *([c] if many or not rest else [])])
            cap = s["completion_step_censored"]
            ci = cap["ci95"] or [float("nan")] * 2
            if steps is not None:
                ci = [max(0.0, ci[0]), min(float(steps), ci[1])]
            hulls = s.get("hull_contacts") or {}
            safe = s.get("safe_success_rate")
            lines.setdefault(label, []).append({
                "x": x, "success": s["success_rate"], "success_ci95": s["success_ci95"],
                "safe": float("nan") if safe is None else safe,
                "safe_ci95": s.get("safe_success_ci95") or [float("nan")] * 2,
                "hulls": _mean(s, "hull_contacts"),
                "hulls_ci95": hulls.get("ci95") or [float("nan")] * 2,
                "capture": cap["mean"], "capture_ci95": ci,
                "delivered": _mean(s, "channel", "delivery_ratio"),
                "neighbour": _mean(s, "estimation", "neighbour_rmse_m"),
                "neighbour_ci95": _ci(s, "estimation", "neighbour_rmse_m"),
                "aoi": _mean(s, "target_aoi_s"), "aoi_ci95": _ci(s, "target_aoi_s"),
                "aoi_n": (s.get("target_aoi_s") or {}).get("n", 0), "runs": s.get("runs", 0),
                "no_fix": _mean(s, "target_no_fix_share"),
                "connected": _mean(s, "connected_share"),
                "connected_ci95": _ci(s, "connected_share"),
                "second": value_text(row["values"][keys[1]]) if len(keys) > 1 else ""})
    nums = [as_number(x) for x in xs]
    if all(n is not None for n in nums):
        xs = sorted(xs, key=lambda x: float(x))
        for pts in lines.values():
            pts.sort(key=lambda p: float(p["x"]))
    return xs, lines


def key_unit(key: str) -> str:
    """A scenario key's unit from the schema ('-' when it has none)."""
    return _described(key)[0]


def _described(key: str) -> tuple[str, str]:
    """A key's (unit, meaning) from the schema, plugins' keys too; ('-', '')
    for a key it does not know."""
    from auvhunt.scenarios.schema import describe

    return next(((u, doc) for k, u, _, doc in describe(plugins=True) if k == key), ("-", ""))


def key_meaning(key: str, width: int = 56) -> str:
    """The first phrase of a key's meaning in the schema, for a figure:
    'Number of hunter AUVs n', 'A delivered packet is then lost with this
    probability' (a lead-in such as 'Impairment:' skipped); '' if none."""
    doc = re.sub(r"^\([^)]*\) ", "", _described(key)[1])  # a plugin's origin
    head, colon, rest = doc.partition(": ")
    if colon and len(head) <= 16 and not rest.startswith("'"):
        doc = rest
    phrase = re.split(r"[:;] |(?<!eq)\. | \((?!\d)|\.$", doc, maxsplit=1)[0].strip()
    if len(phrase) > width:
        phrase = phrase[:width].rsplit(" ", 1)[0] + " ..."
    return phrase[:1].upper() + phrase[1:]


def axis_label(key: str) -> str:
    """A scenario key as an axis says it: its meaning from the schema, the
    unit, and the key a user types ('Hard range limit (m)' over
    'channel.range_m')."""
    unit = key_unit(key)
    meaning = key_meaning(key)
    head = meaning + ("" if unit in ("-", "") else f" ({unit})")
    return f"{head}\n{key}" if meaning else (key if unit in ("-", "") else f"{key} ({unit})")


def _over_fewer_runs(ax: Axes, x: np.ndarray, y: np.ndarray, pts: list[dict]) -> None:
    """A point's mean age of the target fix is over the runs that had a fix:
    where some never had one, the point says over how many ('n=2')."""
    for xi, yi, p in zip(x, y, pts, strict=True):
        if 0 < p["aoi_n"] < p["runs"] and np.isfinite(yi):
            ax.annotate(f"n={p['aoi_n']}", (xi, yi), fontsize=7, xytext=(3, 3),
                        textcoords="offset points")


def sweep_figure(rows: Sequence[SweepPoint], keys: list[str], path: str | Path,
                 title: str = "") -> None:
    """Success and safe success (Wilson 95 %), time to capture (failures
    counted as the run length, 95 % interval of the mean), hull contacts per
    run and what explains them (delivered share, neighbour error, age of the
    target fix, connectivity) over the first axis, one line per value of the
    other axes (or per controller)."""
    xs, lines = sweep_series(rows, keys)
    nums = [as_number(x) for x in xs]
    numeric = all(n is not None for n in nums)
    where = {x: (float(x) if numeric else i) for i, x in enumerate(xs)}
    fig = Figure(figsize=(18, 8))
    grid = fig.subplots(2, 4).ravel()
    grid[-1].set_axis_off()
    axes = grid[:len(PANELS)]
    # text axes: the lines side by side around each tick instead of on top
    shared = max(sum(any(p["x"] == x for p in pts) for pts in lines.values()) for x in xs)
    spread = 0.0 if numeric or shared < 2 else 0.5 / len(lines)
    # a marker per value of the second axis, so that equal series stay apart
    seconds = list(dict.fromkeys(pts[0]["second"] for pts in lines.values()))
    no_fix = axes[[k for k, _, _ in PANELS].index("aoi")].twinx()
    no_fix.set_ylim(-0.03, 1.03)
    no_fix.set_ylabel("share of AUV-ticks with no fix")
    for j, (label, pts) in enumerate(lines.items()):
        shift = (j - (len(lines) - 1) / 2) * spread
        x = np.array([where[p["x"]] + shift for p in pts], dtype=float)
        mark = MARKERS[seconds.index(pts[0]["second"]) % len(MARKERS)]
        # the first lines widest: a later line drawn over an equal one leaves
        # the earlier's colour showing on both sides of it
        under = (len(lines) - 1 - j) / max(len(lines) - 1, 1)
        for ax, (key, _, _) in zip(axes, PANELS, strict=True):
            y = np.array([p[key] for p in pts], dtype=float)
            style = {"marker": mark, "ms": 5 + 3 * under, "ls": "-" if numeric else "none",
                     "lw": 1.2 + 2.0 * under, "label": label,
                     "mfc": "none" if j % 2 else None}
            if f"{key}_ci95" in pts[0]:
                ci = np.array([p[f"{key}_ci95"] for p in pts], dtype=float)
                err = np.clip([y - ci[:, 0], ci[:, 1] - y], 0.0, None)  # rounding: -1e-16
                drawn = ax.errorbar(x, y, yerr=err, capsize=3, **style)
            else:
                ax.plot(x, y, **style)
            if key == "aoi":
                _over_fewer_runs(ax, x, y, pts)
                no_fix.plot(x, [p["no_fix"] for p in pts], marker="x", ms=4, lw=0.8,
                            ls=":" if numeric else "none", color=drawn[0].get_color())
            if key == "success":
                ys = np.array([p["safe"] for p in pts], dtype=float)
                ci = np.array([p["safe_ci95"] for p in pts], dtype=float)
                err = np.clip([ys - ci[:, 0], ci[:, 1] - ys], 0.0, None)
                # on a text axis, beside its success marker instead of on it
                ax.errorbar(x + (0 if numeric else 0.15), ys, yerr=err, capsize=2,
                            marker="s", ms=3 + 3 * under, lw=1.0 + 2.0 * under,
                            ls="--" if numeric else "none", color=drawn[0].get_color(),
                            alpha=0.8)
    for ax, (key, name, ylabel) in zip(axes, PANELS, strict=True):
        ax.set_xlabel(axis_label(keys[0]))
        ax.set_ylabel(ylabel)
        text_axis = {"success": "(a) success (left) and safe success (squares, right)",
                     "aoi": "(f) age of the target fix (x, right axis: share with none)"}
        ax.set_title(name if numeric else text_axis.get(key, name))
        if not numeric:
            ax.set_xticks(range(len(xs)), xs)
        ax.grid(alpha=0.3)
        if key in ("success", "delivered", "connected"):
            ax.set_ylim(-0.03, 1.03)
        if key == "hulls":
            ax.set_ylim(bottom=0.0)
    if len(lines) > 1 or next(iter(lines), ""):
        axes[0].legend(fontsize=7, framealpha=0.6)  # the bars show through
    suptitle(fig, title)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
