"""Sweeps: a Monte Carlo at every point of a grid of scenario values.

The robustness studies of this field are grids: loss rate x estimator, delay x
update period, modem x MAC. ``auvhunt sweep`` runs one Monte Carlo per point
(the same seeds at every point, so the points differ only by their values),
appends each point's summary to ``sweep.jsonl`` as soon as it is done (a sweep
cut short keeps its finished points), and ends with ``sweep.json`` and a
table, ``sweep.md``, and a figure, ``sweep.png`` (success and time to
capture over the first axis, a line per value of the other axes).
"""

from __future__ import annotations

import itertools
import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from tqdm import tqdm

from auvhunt.scenarios.schema import Scenario
from auvhunt.studies.montecarlo import fmt, run_timed, summary, value_text


def split_values(text: str) -> list[str]:
    """'0,0.1,0.3' -> ['0', '0.1', '0.3']; commas inside [...] or quotes stay
    ('[1.0, 2.0],[3.0, 4.0]' is two values)."""
    values: list[str] = []
    cur: list[str] = []
    depth, quote = 0, ""
    for ch in text:
        if quote:
            quote = "" if ch == quote else quote
        elif ch in "\"'":
            quote = ch
        elif ch == "[":
            depth += 1
        elif ch == "]":
            depth -= 1
        elif ch == "," and depth == 0:
            values.append("".join(cur).strip())
            cur = []
            continue
        cur.append(ch)
    values.append("".join(cur).strip())
    return values


def grid(axes: Sequence[tuple[str, Sequence[Any]]]) -> list[dict[str, Any]]:
    """Every combination of the axes' values, as override dicts, first axis slowest."""
    return [dict(zip((key for key, _ in axes), combo, strict=True))
            for combo in itertools.product(*(values for _, values in axes))]


def sweep_markdown(name: str, keys: list[str], rows: list[dict[str, Any]]) -> str:
    lines = [f"# Sweep: {name}", "",
             "Per point and controller: success rate (Wilson 95 % interval), completion "
             "step of completed runs (median), time to capture with failures counted as "
             "run.steps (mean and 95 % interval), estimation errors, share of (packet, "
             "receiver) pairs delivered, mean latency, smallest AUV-to-obstacle-centre "
             "distance.", "",
             "| " + " | ".join(keys) + " | controller | runs | success [Wilson 95%] "
             "| median step | time to capture [95% CI] | neighbour RMSE m | target RMSE m "
             "| delivered | latency s | min obstacle m |",
             "|" + "---|" * (len(keys) + 10)]
    for row in rows:
        for c, s in row["summary"]["controllers"].items():
            cc, ch = s["completion_step_censored"], s["channel"]
            med = s["completion_step"]["median"]
            lines.append(
                "| " + " | ".join(value_text(row["values"][k]) for k in keys)
                + f" | {c} | {s['runs']} | {s['success_rate']:.2f} "
                f"[{s['success_ci95'][0]:.2f}, {s['success_ci95'][1]:.2f}] "
                f"| {'-' if med is None else f'{med:.0f}'} "
                f"| {cc['mean']:.1f} [{cc['ci95'][0]:.1f}, {cc['ci95'][1]:.1f}] "
                f"| {fmt(s['estimation']['neighbour_rmse_m']['mean'], 2)} "
                f"| {fmt(s['estimation']['target_rmse_m']['mean'], 2)} "
                f"| {fmt(ch.get('delivery_ratio'), 2)} | {fmt(ch['latency_s']['mean'], 2)} "
                f"| {fmt(s['min_obstacle_distance_m']['min'], 2)} |")
    return "\n".join(lines) + "\n"


def read_log(path: Path) -> list[dict[str, Any]]:
    """The finished points of a sweep.jsonl (of a sweep cut short, too)."""
    rows: list[dict[str, Any]] = []
    for n, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
        try:
            row = json.loads(line)
        except ValueError:
            row = None
        if not (isinstance(row, dict) and isinstance(row.get("values"), dict)
                and isinstance(row.get("summary"), dict) and "controllers" in row["summary"]):
            raise ValueError(f"{path} line {n}: not a sweep point")
        rows.append(row)
    if not rows:
        raise ValueError(f"{path}: no finished point")
    return rows


def draw(rows: list[dict[str, Any]], path: Path) -> None:
    """sweep.png of these points (matplotlib is imported only here)."""
    from auvhunt.studies.plots import sweep_figure

    runs = max(s["runs"] for r in rows for s in r["summary"]["controllers"].values())
    sweep_figure(rows, list(rows[0]["values"]), path,
                 f"Sweep: {rows[0]['summary']['scenario']}, {runs} runs per point")


def run_sweep(sc: Scenario, axes: Sequence[tuple[str, Sequence[Any]]],
              controllers: Sequence[str], runs: int, jobs: int = 0, progress: bool = True,
              out: Path | None = None) -> list[dict[str, Any]]:
    """Run the grid; every point's scenario is validated before the first runs.

    Returns one row per point: its ``values``, ``wall_time_s``, ``summary``
    and ``results`` (controller -> the metrics of each run, in seed order).
    With ``out`` the points also go to ``out/sweep.jsonl`` as each is done,
    and ``sweep.json``, ``sweep.md`` and ``sweep.png`` follow at the end.
    """
    cells = grid(axes)
    points = [(cell, sc.replace(cell)) for cell in cells]
    keys = [key for key, _ in axes]
    log = None
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        log = open(out / "sweep.jsonl", "w", encoding="utf-8")
    rows: list[dict[str, Any]] = []
    try:
        for cell, point in tqdm(points, disable=not progress, unit="point", desc="sweep"):
            results, wall = run_timed(point, controllers, runs, jobs, progress=False)
            row = {"values": cell, "wall_time_s": wall, "summary": summary(point, results)}
            if log is not None:
                log.write(json.dumps(row) + "\n")
                log.flush()
            rows.append({**row, "results": results})
    finally:
        if log is not None:
            log.close()
    if out is not None:
        shown = [{k: v for k, v in r.items() if k != "results"} for r in rows]
        (out / "sweep.json").write_text(json.dumps(shown, indent=2) + "\n", encoding="utf-8")
        (out / "sweep.md").write_text(sweep_markdown(sc.run.name, keys, rows),
                                      encoding="utf-8")
        draw(shown, out / "sweep.png")
    return rows
