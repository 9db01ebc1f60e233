"""Figures in the manner of the paper's Figs. 4-11, drawn from a record.

Figures are made as ``matplotlib.figure.Figure`` objects and saved straight
to files: no pyplot state and no backend is chosen, so importing this
module changes nothing for a notebook or a script that draws its own.
AUVs are labelled by their ids, 0 to n - 1, as in logs and metrics.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib
import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.patches import Circle

from auvhunt.engine.record import Record
from auvhunt.studies.metrics import obstacle_distances
from auvhunt.studies.montecarlo import value_text

_CMAP = matplotlib.colormaps["tab10"]


def _obstacle_radii(rec: Record) -> list[float]:
    return [float(o["radius_m"]) for o in rec.header["scenario"]["obstacles"]]


def draw_trajectories(ax: Axes, rec: Record, title: str = "") -> None:
    pos, tgt, obs = rec.positions, rec.targets, rec.obstacles
    radii = _obstacle_radii(rec)
    safety = rec.header["scenario"]["world"]["safety_distance_m"]
    cmap = _CMAP
    for i in range(pos.shape[1]):
        ax.plot(pos[:, i, 0], pos[:, i, 1], lw=1.0, color=cmap(i % 10), label=f"AUV {i}")
        ax.plot(*pos[0, i], "o", ms=3, color=cmap(i % 10))
    ax.plot(tgt[:, 0], tgt[:, 1], "r--", lw=1.2, label="target")
    ax.plot(*tgt[-1], "r*", ms=12)
    for j, r in enumerate(radii):
        ax.plot(obs[:, j, 0], obs[:, j, 1], ":", color="0.4", lw=0.8)
        for k in ([0, len(obs) - 1] if np.ptp(obs[:, j], axis=0).any() else [len(obs) - 1]):
            ax.add_patch(Circle(obs[k, j], r, color="0.3", alpha=0.6 if k else 0.25))
        ax.add_patch(Circle(obs[-1, j], safety, fill=False, ls="--", color="0.5", lw=0.6))
    final = pos[-1]
    ring = np.vstack([final[np.argsort(np.arctan2(*(final - tgt[-1]).T[::-1]))]])
    ax.fill(ring[:, 0], ring[:, 1], fill=False, ec="k", lw=0.8)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(title)
    ax.grid(alpha=0.3)


def trajectory_figure(rec: Record, path: str | Path, title: str = "") -> None:
    """Trajectories with obstacles and the final formation (cf. Figs. 4, 6, 8, 10)."""
    fig = Figure(figsize=(6.5, 6.5))
    ax = fig.subplots()
    draw_trajectories(ax, rec, title)
    ax.legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def detail_figure(rec: Record, path: str | Path, title: str = "",
                  completion_step: int | None = None) -> None:
    """Start, obstacle passage, centre-to-target distance, obstacle distances
    (cf. Figs. 5, 7, 9, 11)."""
    pos, tgt, obs = rec.positions, rec.targets, rec.obstacles
    t = np.array([k["t"] for k in rec.ticks])
    fig = Figure(figsize=(11, 9))
    axes = fig.subplots(2, 2)
    a, b, c, d = axes.ravel()
    cmap = _CMAP
    for i in range(pos.shape[1]):
        a.plot(*pos[0, i], "o", color=cmap(i % 10))
        a.annotate(str(i), pos[0, i], fontsize=7, xytext=(3, 3), textcoords="offset points")
    a.set_aspect("equal")
    a.set_title("(a) initial positions")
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
                       label=f"AUV {i}" if j == 0 else None)
        safety = rec.header["scenario"]["world"]["safety_distance_m"]
        d.axhline(safety, color="r", lw=1, label=f"safety {safety:g} m")
        d.set_ylim(0, 40)
        d.legend(fontsize=6, ncol=2)
    d.set_xlabel("time (s)")
    d.set_ylabel("distance to obstacle centre (m)")
    d.set_title("(d) distance to each obstacle (line style = obstacle)")
    d.grid(alpha=0.3)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def _number(text: str) -> float | None:
    try:
        return float(text)
    except (TypeError, ValueError):
        return None


def sweep_series(rows: list[dict], keys: list[str]) -> tuple[list[str], dict[str, list[dict]]]:
    """A sweep's points as lines over its first axis: the first axis's values
    in grid order, and per line (the other axes' values and the controller)
    one entry per value with its success rate, Wilson interval and time to
    capture."""
    xs: list[str] = []
    lines: dict[str, list[dict]] = {}
    many = len({c for r in rows for c in r["summary"]["controllers"]}) > 1
    for row in rows:
        x = value_text(row["values"][keys[0]])
        if x not in xs:
            xs.append(x)
        rest = [f"{k}={value_text(row['values'][k])}" for k in keys[1:]]
        for c, s in row["summary"]["controllers"].items():
            label = ", ".join([*rest, *([c] if many or not rest else [])])
            lines.setdefault(label, []).append({
                "x": x, "success": s["success_rate"], "success_ci95": s["success_ci95"],
                "capture": s["completion_step_censored"]["mean"],
                "capture_ci95": s["completion_step_censored"]["ci95"]})
    return xs, lines


def sweep_figure(rows: list[dict], keys: list[str], path: str | Path, title: str = "") -> None:
    """Success rate (Wilson 95 % interval) and time to capture (failures
    counted as run.steps, 95 % interval of the mean) over the first axis."""
    xs, lines = sweep_series(rows, keys)
    nums = [_number(x) for x in xs]
    numeric = all(n is not None for n in nums)
    where = {x: (n if numeric else i) for i, (x, n) in enumerate(zip(xs, nums, strict=True))}
    fig = Figure(figsize=(11, 4.5))
    a, b = fig.subplots(1, 2)
    for label, pts in lines.items():
        x = np.array([where[p["x"]] for p in pts], dtype=float)
        for ax, key in ((a, "success"), (b, "capture")):
            y = np.array([p[key] for p in pts], dtype=float)
            ci = np.array([p[f"{key}_ci95"] for p in pts], dtype=float)
            err = np.clip([y - ci[:, 0], ci[:, 1] - y], 0.0, None)  # rounding: -1e-16
            ax.errorbar(x, y, yerr=err, marker="o", ms=4, ls="-" if numeric else "none",
                        capsize=3, lw=1.2, label=label)
    for ax in (a, b):
        ax.set_xlabel(keys[0])
        if not numeric:
            ax.set_xticks(range(len(xs)), xs)
        ax.grid(alpha=0.3)
    a.set_ylim(-0.03, 1.03)
    a.set_ylabel("success rate (Wilson 95 %)")
    a.set_title("(a) success")
    b.set_ylabel("time to capture, failures = run.steps (steps)")
    b.set_title("(b) time to capture")
    if len(lines) > 1 or next(iter(lines), ""):
        a.legend(fontsize=7)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
