"""Reproduce the paper: Figs. 4-11 in kind, Tables 2-4 beside the paper's values."""

from __future__ import annotations

import json
from pathlib import Path

from auvhunt.engine import run_episode
from auvhunt.scenarios.schema import CONTROLLERS, load
from auvhunt.studies.folder import check_folder
from auvhunt.studies.metrics import outcome_text, path_lengths, run_metrics
from auvhunt.studies.montecarlo import summary, summary_markdown
from auvhunt.studies.paper import TABLE23, scenario_path
from auvhunt.studies.plots import detail_figure, trajectory_figure
from auvhunt.studies.study import Study, grouped, make_study, run_study

CASES = ("paper_static", "paper_dynamic")
FIGURE_SEED = 0


def _table23(name: str, per_auv: dict[str, list[float]], window: list[int]) -> list[str]:
    paper = TABLE23.get(name, {})
    n = len(next(iter(per_auv.values())))
    head = "| algorithm | " + " | ".join(f"AUV {i}" for i in range(n)) + " | average |"
    lines = [f"Path length of each AUV during steps {window[0]}-{window[1]} (m), seed "
             f"{FIGURE_SEED}; paper rows in italics (columns in order: our AUVs by id from "
             "0, the paper's numbered from 1).", "", head,
             "|---" * (n + 2) + "|"]
    for c, vals in per_auv.items():
        lines.append(f"| {c} | " + " | ".join(f"{v:.1f}" for v in vals)
                     + f" | {sum(vals) / len(vals):.1f} |")
        if c in paper and len(paper[c]) == n:
            p = paper[c]
            lines.append(f"| *paper {c}* | " + " | ".join(f"*{v:.1f}*" for v in p)
                         + f" | *{sum(p) / len(p):.1f}* |")
    return lines


def table4_study(name: str, runs: int) -> Study:
    """The Monte Carlo of Table 4 for one case: every controller on seeds
    run.seed .. run.seed + runs - 1."""
    base = load(scenario_path(name))
    return make_study(base, {}, CONTROLLERS, list(range(base.run.seed, base.run.seed + runs)))


def _cf(figure: int | str) -> str:
    """The paper's figure a figure of ours stands beside, or that it has none."""
    return (f" (cf. the paper's Fig. {figure})" if figure != "-" else
            " (the paper has no figure of it: OAPF is our design)")


def reproduce(out: Path, runs: int, jobs: int = 0, progress: bool = True,
              resume: bool = False, force: bool = False, command: str | None = None) -> Path:
    """Write figures, tables and a README into ``out``; return the README path.
    The Monte Carlo of each case is a study in ``out/CASE`` (``resume`` runs
    only what it lacks, ``force`` starts it again; a folder that holds one
    is refused otherwise, before anything is written)."""
    studies = {name: table4_study(name, runs) for name in CASES}
    for name, study in studies.items():
        check_folder(study, out / name, resume, force)
    out.mkdir(parents=True, exist_ok=True)
    readme = ["# Reproduction of HAP-IAPF (J. Mar. Sci. Eng. 2022, 10, 1266)", "",
              f"Made by `auvhunt reproduce --runs {runs}`. Figures: seed {FIGURE_SEED} of "
              "each case; tables: Monte Carlo over "
              f"{runs} seeds per controller (from each case's run.seed on), each case a study "
              "in its own folder (`CASE/runs.csv`, `CASE/study.json`; `--resume` completes "
              "one cut short). The presets' gains were chosen on seeds 0-299 "
              "(docs/paper-notes.md), so these seeds are among them; the project's README "
              "gives the same columns on seeds 2000-2099, which nothing was chosen on. "
              "The paper's values stand beside ours; "
              "docs/paper-notes.md says how each open point of the paper was read.", ""]
    fig_no: dict[str, dict[str, tuple[int | str, int | str]]] = {
        "paper_static": {"hap-iapf": (4, 5), "apf": (6, 7), "oapf": ("-", "-")},
        "paper_dynamic": {"hap-iapf": (8, 9), "apf": (10, 11), "oapf": ("-", "-")}}
    for name in CASES:
        base = load(scenario_path(name))
        readme += [f"## {name}", ""]
        per_auv: dict[str, list[float]] = {}
        for c in CONTROLLERS:
            sc = load(scenario_path(name), [f"fleet.controller={c}", f"run.seed={FIGURE_SEED}"])
            run = run_episode(sc)
            metrics = run_metrics(sc, run)
            stem = f"{name}_{c}"
            head = f"{name}: {c}, seed {FIGURE_SEED}"
            said = f"\n{outcome_text(metrics)}"
            trajectory_figure(run.record, out / f"{stem}_trajectory.png",
                              head + _cf(fig_no[name][c][0]) + said)
            detail_figure(run.record, out / f"{stem}_detail.png",
                          head + _cf(fig_no[name][c][1]) + said, metrics["completion_step"])
            run.record.write(out / f"{stem}.record.msgpack")
            (out / f"{stem}_metrics.json").write_text(json.dumps(metrics, indent=2) + "\n")
            per_auv[c] = [float(v) for v in path_lengths(run.record.positions,
                                                         sc.metrics.path_window)]
            m, form = metrics, metrics["formation"]
            gap = "-" if form is None else f"{form['max_gap_deg']:.0f}"
            readme += [f"- {c}: {outcome_text(m)}, min obstacle "
                       f"distance {m['min_obstacle_distance_m']:.2f} m, final ring gap "
                       f"{gap} deg. "
                       f"![{stem}]({stem}_trajectory.png) ![{stem} detail]({stem}_detail.png)"]
        readme += [""] + _table23(name, {c: per_auv[c] for c in ("hap-iapf", "apf")},
                                  base.metrics.path_window) + [""]
        study = studies[name]
        rows = run_study(study, jobs, progress, out / name, resume, force, command)
        ((_, point, results),) = grouped(study, rows, keys=[])
        summ = summary(point, results)
        (out / f"{name}_summary.json").write_text(json.dumps(summ, indent=2) + "\n")
        md = summary_markdown(summ)
        (out / f"{name}_summary.md").write_text(md)
        readme += ["Table 4 in kind:", ""] + md.splitlines()[2:] + [""]
    index = out / "README.md"
    index.write_text("\n".join(readme) + "\n", encoding="utf-8")
    return index
