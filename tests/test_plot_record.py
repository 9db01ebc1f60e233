"""`auvhunt plot RECORD`: the run's own title, a partial record said so, the
run's figure kept unless --force; lost AUVs apart from the final ring."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from matplotlib.figure import Figure
from matplotlib.patches import Polygon

import auvhunt as ah
from auvhunt.cli import main
from auvhunt.engine.record import Record
from auvhunt.studies import plots
from tests.conftest import STATIC


@pytest.fixture
def titles(monkeypatch: pytest.MonkeyPatch) -> list[str]:
    """The title of every trajectory figure drawn (the figures drawn too)."""
    drawn: list[str] = []
    draw = plots.trajectory_figure

    def record(rec: Record, path: str | Path, title: str = "",
               metadata: dict[str, str] | None = None) -> None:
        drawn.append(title)
        draw(rec, path, title, metadata)

    monkeypatch.setattr(plots, "trajectory_figure", record)
    return drawn


def test_a_replot_keeps_the_runs_figure_and_title(tmp_path: Path, titles: list[str],
                                                  capsys: pytest.CaptureFixture) -> None:
    out = tmp_path / "run"
    ah.run(ah.load(STATIC, {"run.steps": 30})).save(out)
    own = (out / "trajectory.png").read_bytes()
    assert titles[0].startswith("paper_static: hap-iapf, seed 0; --set run.steps=30\n")
    record = str(out / "record.msgpack")
    assert main(["plot", record]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and f"{out / 'trajectory.png'}:" in err and "--force" in err
    assert (out / "trajectory.png").read_bytes() == own and not (out / "detail.png").exists()
    assert main(["plot", record, "--out", str(tmp_path / "fig")]) == 0
    assert main(["plot", record, "--force"]) == 0
    assert main(["plot", record]) == 0  # a figure plot drew is replaced unasked
    assert titles[1:] == [titles[0]] * 3  # the run's title: overrides, outcome


def test_a_launchs_record_without_its_footer_is_called_partial(tmp_path: Path,
                                                               titles: list[str]) -> None:
    from auvhunt.studies.metrics import fleet_metrics, outcome_text

    sc = ah.load(STATIC, {"run.steps": 30})
    whole = ah.run(sc).record
    cut = Record(whole.header, whole.ticks[:12])  # Ctrl-C: no footer
    folder = tmp_path / "launch"
    folder.mkdir()
    cut.write(folder / "record.msgpack")
    (folder / "nodes.json").write_text("{}")
    assert main(["plot", str(folder / "record.msgpack")]) == 0
    m = fleet_metrics(sc, cut, {})
    m["partial"] = True
    (folder / "metrics.json").write_text(json.dumps(m))
    assert main(["plot", str(folder / "record.msgpack")]) == 0
    head = "paper_static: hap-iapf, seed 0 (launched)\npartial: 11 steps, no footer"
    assert titles[0].startswith(head) and titles[1].startswith(head)
    assert titles[1].endswith(f"\n{outcome_text(m)}") and "not completed in 11" in titles[1]


def test_the_ring_joins_only_the_auvs_active_at_the_end() -> None:
    kill = {"faults": [{"kind": "kill", "node": "agent 3", "at_tick": 10}], "run.steps": 40}
    rec = ah.run(ah.load(STATIC, kill)).record
    assert not rec.ticks[-1].active[3]
    ax = Figure().subplots()
    plots.draw_trajectories(ax, rec)
    (ring,) = [p for p in ax.patches if isinstance(p, Polygon)]
    corners = ring.get_xy()[:-1]  # closed: the first corner again at the end
    assert len(corners) == 7
    assert not np.isclose(corners, rec.positions[-1, 3]).all(axis=1).any()
    labels = ax.get_legend_handles_labels()[1]
    assert f"AUV 3 (lost at t = {rec.ticks[10].t:g} s)" in labels
    assert any(t.startswith("lost") for t in labels)
    assert "active AUVs at the end, joined" in labels  # not a claim of a capture ring
    dashed = [ln for ln in ax.get_lines() if ln.get_linestyle() == "--"
              and ln.get_color() == plots.auv_colours(8)[3]]
    assert len(dashed) == 1  # the track after the loss


def test_plot_of_a_runs_folder_points_to_its_record(tmp_path: Path,
                                                    capsys: pytest.CaptureFixture) -> None:
    ah.run(ah.load(STATIC, {"run.steps": 5})).save(tmp_path / "run")
    assert main(["plot", str(tmp_path / "run")]) == 2
    err = capsys.readouterr().err
    assert f"plot {tmp_path / 'run' / 'record.msgpack'}" in err and "a run's folder" in err


def test_a_long_title_folds_to_the_figures_width() -> None:
    """A title with many overrides (detail.png, summary.png, sweep.png) wraps
    at about 10 characters an inch instead of running off both edges."""
    keys = ", ".join(f"controller.hap-iapf.key_{i}={i}.5" for i in range(12))
    for width_in in (11, 18):
        fig = Figure(figsize=(width_in, 8))
        plots.suptitle(fig, f"paper_static: hap-iapf, seed 0; --set {keys}\nsecond line")
        assert fig._suptitle is not None
        lines = fig._suptitle.get_text().split("\n")
        assert len(lines) > 2 and lines[-1] == "second line"
        assert max(map(len, lines)) <= width_in * 10
        assert " ".join(lines[:-1]).replace(" ", "") == (
            f"paper_static: hap-iapf, seed 0; --set {keys}").replace(" ", "")


def test_a_mean_age_of_fix_over_fewer_runs_says_its_n() -> None:
    """sweep.png (f): a point whose mean age of the target fix is over only
    the runs that had a fix names how many."""
    ax = Figure().subplots()
    pts = [{"aoi_n": 2, "runs": 5}, {"aoi_n": 5, "runs": 5}, {"aoi_n": 0, "runs": 5}]
    plots._over_fewer_runs(ax, np.array([0.0, 1.0, 2.0]), np.array([28.0, 3.0, np.nan]), pts)
    assert [t.get_text() for t in ax.texts] == ["n=2"]
    xs, lines = plots.sweep_series([{
        "values": {"fleet.controller": "apf"},
        "summary": {"scenario": "s", "controllers": {"apf": {
            "runs": 5, "success_rate": 0.0, "success_ci95": [0.0, 0.4],
            "completion_step_censored": {"mean": 100.0, "ci95": [100.0, 100.0]},
            "target_aoi_s": {"n": 2, "mean": 28.0, "median": 28.0, "ci95": [28.0, 28.0]}}}}}],
        ["fleet.controller"])
    point = lines["apf"][0]
    assert (point["aoi_n"], point["runs"], point["aoi"]) == (2, 5, 28.0)
