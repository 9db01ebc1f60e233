"""A two-axis sweep as a grid of cells: safe success, with the success and
the runs behind each cell (sweep_heatmap.png)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from auvhunt.studies.montecarlo import as_number, value_text
from auvhunt.studies.plots import axis_label, suptitle
from auvhunt.studies.results import SweepPoint


def heatmap_figure(rows: Sequence[SweepPoint], keys: list[str], path: str | Path,
                   title: str = "") -> None:
    """Safe success rate over a two-axis grid (each cell also gives the
    success rate, and its runs when fewer than the fullest cell's), one panel
    per controller."""
    xs = list(dict.fromkeys(value_text(r["values"][keys[0]]) for r in rows))
    ys = list(dict.fromkeys(value_text(r["values"][keys[1]]) for r in rows))
    if all(as_number(v) is not None for v in xs):
        xs.sort(key=float)
    if all(as_number(v) is not None for v in ys):
        ys.sort(key=float)
    controllers = list(dict.fromkeys(c for r in rows for c in r["summary"]["controllers"]))
    most = max(s.get("runs", 0) for r in rows for s in r["summary"]["controllers"].values())
    fig = Figure(figsize=(4.5 * len(controllers) + 1, 4.6), layout="constrained")
    axes = np.atleast_1d(fig.subplots(1, len(controllers)))
    for ax, c in zip(axes, controllers, strict=True):
        grid = np.full((len(ys), len(xs)), np.nan)
        texts: dict[tuple[int, int], str] = {}
        for r in rows:
            s = r["summary"]["controllers"].get(c)
            if s is None:
                continue
            at = (ys.index(value_text(r["values"][keys[1]])),
                  xs.index(value_text(r["values"][keys[0]])))
            safe = s.get("safe_success_rate")
            grid[at] = np.nan if safe is None else safe
            n = s.get("runs", 0)
            texts[at] = (f"{'-' if safe is None else f'{safe:.2f}'}\n"
                         f"({s['success_rate']:.2f})" + (f"\nn={n}" if n < most else ""))
        im = ax.imshow(grid, origin="lower", vmin=0, vmax=1, cmap="viridis", aspect="auto")
        for (yi, xi), text in texts.items():
            v = grid[yi, xi]
            ax.text(xi, yi, text, ha="center", va="center", fontsize=8,
                    color="w" if np.isnan(v) or v < 0.6 else "k")
        ax.set_xticks(range(len(xs)), xs)
        ax.set_yticks(range(len(ys)), ys)
        ax.set_xlabel(axis_label(keys[0]))
        ax.set_ylabel(axis_label(keys[1]))
        ax.set_title(f"safe success (in brackets: success): {c}", fontsize=9)
    fig.colorbar(im, ax=list(axes), shrink=0.85, label="safe success rate")
    suptitle(fig, title)
    fig.savefig(path, dpi=100)
