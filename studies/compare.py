"""Paired comparison of a study's points: one axis value against a base
value, run by run on the same seeds.

For every point of the other axes (each controller its own) and every other
value of the axis: the paired difference of success and of safe success with
its 95 % interval (Newcombe's method 10, ``paired_difference95``), McNemar's
exact p of each (two-sided, the discordant pairs against a fair coin), and
the paired difference of time to capture (failures counted as the run
length) with its normal 95 % interval.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

from auvhunt.messages import Json, Row
from auvhunt.studies.folder import COMPARE_FILES, PROVENANCE, not_a_study
from auvhunt.studies.montecarlo import as_number, paired_difference95, stats, value_text
from auvhunt.studies.results import Stats
from auvhunt.studies.table import TABLE, StudyError, read_table, seed_of


def mcnemar_exact_p(x: Sequence[bool], y: Sequence[bool]) -> float:
    """Two-sided exact McNemar p of paired outcomes: with b pairs where only
    ``x`` succeeds and c where only ``y`` does, 2 P(B <= min(b, c)) for B
    binomial(b + c, 1/2), at most 1 (1 when no pair disagrees)."""
    b = sum(1 for u, v in zip(x, y, strict=True) if u and not v)
    c = sum(1 for u, v in zip(x, y, strict=True) if v and not u)
    n = b + c
    tail = sum(math.comb(n, k) for k in range(min(b, c) + 1)) / 2 ** n
    return min(1.0, 2 * tail)


@dataclass
class Paired:
    """One value of the axis against the base at one point."""

    point: dict[str, str]   # the other axes' values
    value: str              # the axis value compared with the base
    pairs: int              # seeds run at both
    success_diff: list[float]       # difference, low, high
    success_mcnemar_p: float
    safe_success_diff: list[float]
    safe_success_mcnemar_p: float
    time_to_capture_diff: Stats  # of value minus base (steps)


def _time(row: Row, steps: int) -> float:
    step = row["completion_step"]
    return float(step) if row["completed"] and isinstance(step, (int, float)) else float(steps)


def compare(folder: Path, axis: str, base: str) -> list[Paired]:
    """The paired comparison of the study in ``folder`` along ``axis``
    against its value ``base`` (as the command line writes it)."""
    prov_path, table = folder / PROVENANCE, folder / TABLE
    if not prov_path.is_file() or not table.is_file():
        raise not_a_study(folder)
    prov = json.loads(prov_path.read_text(encoding="utf-8"))
    keys = list(prov["axes"])
    if axis not in keys:
        raise StudyError(f"--axis {axis}: not an axis of {folder} (its axes: "
                         f"{', '.join(keys)})")
    values = prov["axes"][axis]
    named = _value_named(base, values)
    if named is None:
        raise StudyError(f"--base {base}: not a value of {axis} in {folder} (its values: "
                         f"{', '.join(map(value_text, values))})")
    base = named
    steps = int(prov["run_steps"])
    others = [k for k in keys if k != axis]
    groups: dict[tuple[str, ...], dict[str, dict[int, Row]]] = {}
    for row in read_table(table, keys):
        point = tuple(value_text(row[k]) for k in others)
        groups.setdefault(point, {}).setdefault(value_text(row[axis]), {})[seed_of(row)] = row
    out = []
    for point, by_value in groups.items():
        ref = by_value.get(value_text(base), {})
        for v in values:
            runs = by_value.get(value_text(v), {})
            seeds = sorted(set(ref) & set(runs))
            if value_text(v) == value_text(base) or not seeds:
                continue
            mine, theirs = [runs[s] for s in seeds], [ref[s] for s in seeds]
            ok = [bool(r["completed"]) for r in mine], [bool(r["completed"]) for r in theirs]
            safe = ([bool(r["completed_safely"]) for r in mine],
                    [bool(r["completed_safely"]) for r in theirs])
            out.append(Paired(
                dict(zip(others, point, strict=True)), value_text(v), len(seeds),
                list(paired_difference95(*ok)), mcnemar_exact_p(*ok),
                list(paired_difference95(*safe)), mcnemar_exact_p(*safe),
                stats(_time(a, steps) - _time(b, steps) for a, b in zip(
                    mine, theirs, strict=True))))
    return out


def _value_named(text: str, values: Sequence[Json]) -> str | None:
    """The text of the axis value that ``text`` names: the same text, or the
    same number ('0.0' for 0 on a float axis); None if none."""
    for v in values:
        if value_text(v) == value_text(text):
            return value_text(v)
    x = as_number(text)
    for v in values:
        if x is not None and as_number(v) == x:
            return value_text(v)
    return None


def _diff(d: Sequence[float]) -> str:
    return f"{d[0]:+.2f} [{d[1]:+.2f}, {d[2]:+.2f}]"


def compare_markdown(axis: str, base: str, rows: list[Paired], made: str = "",
                     cut: str = "") -> str:
    head = "| " + " | ".join([*(rows[0].point if rows else {}), axis]) + " | pairs "
    lines = [f"# Paired comparison: {axis} against {base}{cut}", "",
             *([f"Made from {made}.", ""] if made else []),
             "Each value minus the base, run by run on the seeds both ran: success and "
             "safe success (captured with no collision and no safety-distance breach) "
             "with their 95 % intervals (Newcombe, paired) and McNemar's exact p; time "
             "to capture in steps (failures counted as the run length) with its normal "
             "95 % interval.", "",
             head + "| success minus base [95%] | McNemar p | safe success minus base [95%] "
             "| McNemar p | time to capture minus base [95%] |",
             "|---" * (len(rows[0].point) + 7 if rows else 7) + "|"]
    for r in rows:
        t, ci = r.time_to_capture_diff, r.time_to_capture_diff["ci95"]
        time = "-" if ci is None else f"{t['mean']:+.1f} [{ci[0]:+.1f}, {ci[1]:+.1f}]"
        lines.append("| " + " | ".join([*map(str, r.point.values()), str(r.value)])
                     + f" | {r.pairs} | {_diff(r.success_diff)} | {r.success_mcnemar_p:.3g} "
                     f"| {_diff(r.safe_success_diff)} | {r.safe_success_mcnemar_p:.3g} "
                     f"| {time} |")
    return "\n".join(lines) + "\n"


def row_labels(axis: str, rows: list[Paired]) -> list[str]:
    """The figure's row labels: every value with its key, the other axes'
    then the compared one's ('channel.loss_probability=0.3,
    fleet.controller=apf'); a bare '0.3' would not say which axis it is of."""
    return [", ".join(f"{k}={v}" for k, v in [*r.point.items(), (axis, r.value)])
            for r in rows]


def compare_figure(axis: str, base: str, rows: list[Paired], path: Path,
                   title: str = "") -> None:
    """Success and safe success minus the base per row, with their intervals;
    each row's label gives its values one per line and its pairs."""
    from matplotlib.figure import Figure

    from auvhunt.studies.plots import suptitle

    labels = [label.replace(", ", "\n") + f"\n({r.pairs} pairs)"
              for label, r in zip(row_labels(axis, rows), rows, strict=True)]
    lines = max((label.count("\n") + 1 for label in labels), default=1)
    fig = Figure(figsize=(10, 2.4 + 0.22 * lines * max(len(rows), 1)), layout="constrained")
    ax = fig.add_subplot()
    for k, (name, off) in enumerate((("success", -0.15), ("safe success", 0.15))):
        ds = [r.success_diff if k == 0 else r.safe_success_diff for r in rows]
        ys = [i + off for i in range(len(rows))]
        ax.errorbar([d[0] for d in ds], ys, xerr=[[d[0] - d[1] for d in ds],
                                                  [d[2] - d[0] for d in ds]],
                    fmt="o" if k == 0 else "s", capsize=3, label=name)
    ax.axvline(0.0, color="grey", lw=0.8)
    ax.set_xlim(-1.05, 1.05)
    ax.set_ylim(-0.6, len(rows) - 0.4)
    ax.set_yticks(range(len(rows)), labels, fontsize=8)
    ax.set_xlabel(f"rate minus the rate at {axis} = {base}\n(the same seeds; 95 % "
                  "interval, Newcombe, paired)")
    ax.legend(loc="best", fontsize=8)
    suptitle(fig, title or f"Paired comparison: {axis} against {base}")
    fig.savefig(path, dpi=110)


def write_comparison(folder: Path, axis: str, base: str,
                     out: Path | None = None) -> tuple[list[Paired], list[Path]]:
    """compare.json, compare.md and compare.png of the study in ``folder``,
    written into ``out`` (default: the study's folder); the rows and the
    paths. A study not finished is said in the title of both (its rows pair
    only the seeds both values ran), and in a StudyNote."""
    import warnings

    from auvhunt.studies.study import StudyNote
    from auvhunt.studies.sweep import caption

    rows = compare(folder, axis, base)
    if not rows:
        raise StudyError(f"{folder}: no seed was run at {axis}={base} and at another value")
    prov = json.loads((folder / PROVENANCE).read_text(encoding="utf-8"))
    base = _value_named(base, prov["axes"][axis]) or base  # as the study spells it
    done, total = len(read_table(folder / TABLE, list(prov["axes"]))), int(prov["runs_total"])
    cut = f" (partial: {done} of {total} runs)" if done < total else ""
    if cut:
        warnings.warn(f"{folder}: the study is not finished ({done} of {total} runs): each "
                      "row pairs only the seeds run at both values (its pairs)", StudyNote,
                      stacklevel=2)
    (out or folder).mkdir(parents=True, exist_ok=True)
    paths = [(out or folder) / name for name in COMPARE_FILES]
    paths[0].write_text(json.dumps({"axis": axis, "base": base, "runs_done": done,
                                    "runs_total": total,
                                    "rows": [asdict(r) for r in rows]}, indent=2) + "\n",
                        encoding="utf-8")
    made = caption(folder)
    paths[1].write_text(compare_markdown(axis, base, rows, made, cut), encoding="utf-8")
    compare_figure(axis, base, rows, paths[2],
                   f"Paired comparison: {axis} against {base}{cut}\n{made}")
    return rows, paths
