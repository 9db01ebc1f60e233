"""Sweeps: a Monte Carlo at every point of a grid of scenario values.

The robustness studies of this field are grids: loss rate x estimator, delay x
update period, modem x MAC. A sweep is a study (``auvhunt.studies.study``):
the same seeds at every point, one row per run in ``runs.csv``. From the
rows it writes ``sweep.json`` (per point its values and summary), a table,
``sweep.md``, and a figure, ``sweep.png`` (success and time to capture over
the first axis, a line per value of the other axes).
"""

from __future__ import annotations

import json
from pathlib import Path

from auvhunt.messages import Row
from auvhunt.studies.folder import PROVENANCE, not_a_study
from auvhunt.studies.montecarlo import (
    fmt,
    rate_text,
    seed_text,
    shown_path,
    summary,
    summary_of,
    value_text,
)
from auvhunt.studies.results import Stats, SweepPoint
from auvhunt.studies.study import CONTROLLER, Point, Study, group_rows, grouped, point_keys
from auvhunt.studies.table import TABLE, StudyError, read_table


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


def caption(out: Path) -> str:
    """How the study in ``out`` was made, in one line (from its study.json)."""
    try:
        prov = json.loads((out / PROVENANCE).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return ""
    changed = {**prov["scenario"].get("overrides", {}), **prov.get("fixed_overrides", {})}
    fixed = ", ".join(f"{k}={v}" for k, v in changed.items() if k != "run.seed")
    full = prov.get("git_commit") or ""
    commit = full[:12] + ("+changes" if full.endswith("+changes") else "")  # a changed tree said
    return (f"{shown_path(prov['scenario']['source'])}; seeds {seed_text(prov['seeds'])}"
            + (f"; --set {fixed}" if fixed else "")
            + f"; auvhunt {prov.get('version')}" + (f" ({commit})" if commit else ""))


def _interval(s: Stats) -> str:
    """'61.2 [58.0, 64.4]': a mean with its 95 % interval."""
    ci = s["ci95"]
    return "-" if ci is None else f"{s['mean']:.1f} [{ci[0]:.1f}, {ci[1]:.1f}]"


def sweep_markdown(name: str, keys: list[str], rows: list[SweepPoint],
                   made: str = "") -> str:
    lines = [f"# Sweep: {name}", "", *([f"Made from {made}.", ""] if made else []),
             "Per point and controller: success rate and safe success rate (captured "
             "with no collision and no safety-distance breach; Wilson 95 % intervals), "
             "hull-on-hull contacts per run (mean), completion "
             "step of completed runs (median), time to capture with failures counted as "
             "run.steps (mean and 95 % interval), estimation errors, share of (packet, "
             "receiver) pairs delivered, mean latency, smallest AUV-to-obstacle-centre "
             "distance.", "",
             "| " + " | ".join(keys) + " | controller | runs | success [Wilson 95%] "
             "| safe success [Wilson 95%] | hull contacts per run | median step "
             "| time to capture [95% CI] | neighbour RMSE m | target RMSE m "
             "| delivered | latency s | min obstacle m |",
             "|" + "---|" * (len(keys) + 12)]
    for row in rows:
        for c, s in row["summary"]["controllers"].items():
            cc, ch = s["completion_step_censored"], s["channel"]
            med = s["completion_step"]["median"]
            lines.append(
                "| " + " | ".join(value_text(row["values"][k]) for k in keys)
                + f" | {c} | {s['runs']} | {rate_text(s, 'success')} "
                f"| {rate_text(s, 'safe_success')} | {fmt(s['hull_contacts']['mean'], 2)} "
                f"| {'-' if med is None else f'{med:.0f}'} "
                f"| {_interval(cc)} "
                f"| {fmt(s['estimation']['neighbour_rmse_m']['mean'], 2)} "
                f"| {fmt(s['estimation']['target_rmse_m']['mean'], 2)} "
                f"| {fmt(ch.get('delivery_ratio'), 2)} | {fmt(ch['latency_s']['mean'], 2)} "
                f"| {fmt(s['min_obstacle_distance_m']['min'], 2)} |")
    return "\n".join(lines) + "\n"


def draw(rows: list[SweepPoint], path: Path, partial: str = "", made: str = "") -> None:
    """sweep.png of these points (matplotlib is imported only here);
    ``partial`` marks an unfinished study in the title, ``made`` says how it
    was made below it."""
    from auvhunt.studies.plots import sweep_figure

    keys = list(rows[0]["values"])
    counts = {s["runs"] for r in rows for s in r["summary"]["controllers"].values()}
    runs = f"{max(counts)}" if len(counts) == 1 else f"{min(counts)}-{max(counts)}"
    kind = "Monte Carlo" if keys == [CONTROLLER] else "Sweep"
    sweep_figure(rows, keys, path, f"{kind}: {rows[0]['summary']['scenario']}, {runs} runs "
                 f"per {'controller' if kind == 'Monte Carlo' else 'point'}{partial}"
                 + (f"\n{made}" if made else ""))


def _run_steps(values: Point, known: int | None, rows: list[Row]) -> int:
    """The run length of a point: its own axis, the study's, or its longest run."""
    steps = values.get("run.steps", known or None)
    if isinstance(steps, (int, float)) and not isinstance(steps, bool):
        return int(steps)
    return max(int(s) for r in rows if isinstance(s := r["steps"], (int, float)))


def folder_points(out: Path) -> tuple[list[SweepPoint], int, int]:
    """The points of the study in folder ``out`` (study.json and runs.csv; an
    unfinished one too), with the runs done and the runs it has in all."""
    prov_path, table = out / PROVENANCE, out / TABLE
    if not prov_path.is_file() or not table.is_file():
        raise not_a_study(out)
    prov = json.loads(prov_path.read_text(encoding="utf-8"))
    keys = list(prov["axes"])
    shown = [k for k in keys if k != CONTROLLER] or [CONTROLLER]
    rows = read_table(table, keys)
    if not rows:
        raise StudyError(f"{table}: no finished run")
    groups = group_rows(rows, keys, shown)
    points: list[SweepPoint] = [{"values": values, "summary": summary_of(
        prov["scenario"]["name"], prov["scenario"]["source"],
        _run_steps(values, prov.get("run_steps"), rows), results)}
        for values, results in groups.values()]
    return points, len(rows), int(prov["runs_total"])


def points_of(study: Study, rows: list[Row]) -> list[SweepPoint]:
    """Per point of the study (``point_keys``): its ``values`` and the
    ``summary`` of its runs, as sweep.json holds them."""
    return [{"values": values, "summary": summary(sc, results)}
            for values, sc, results in grouped(study, rows)]


def write_outputs(study: Study, points: list[SweepPoint], out: Path) -> list[Path]:
    """sweep.json, sweep.md and sweep.png of a study's points, and
    sweep_heatmap.png for a grid of two axes."""
    keys = point_keys(study)
    made = caption(out)
    paths = [out / "sweep.json", out / "sweep.md", out / "sweep.png"]
    paths[0].write_text(json.dumps(points, indent=2) + "\n", encoding="utf-8")
    paths[1].write_text(sweep_markdown(study.base.run.name, keys, points, made),
                        encoding="utf-8")
    draw(points, paths[2], made=made)
    if len(keys) == 2:
        paths.append(out / "sweep_heatmap.png")
        draw_heatmap(points, paths[-1], made=made)
    return paths


def draw_heatmap(rows: list[SweepPoint], path: Path, partial: str = "",
                 made: str = "") -> None:
    """sweep_heatmap.png of a two-axis grid; ``partial`` and ``made`` as in ``draw``."""
    from auvhunt.studies.heatmap import heatmap_figure

    heatmap_figure(rows, list(rows[0]["values"]), path,
                   f"Sweep: {rows[0]['summary']['scenario']}{partial}"
                   + (f"\n{made}" if made else ""))
