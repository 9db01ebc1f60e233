"""The figures' words: line labels, AUV colours and legends, titles that
name what the scenario changes, axes labelled from the schema's meaning
texts. In this process (the fast tier)."""

from __future__ import annotations

import auvhunt as ah
from tests.conftest import STATIC


def test_figures_label_lines_plainly_and_never_reuse_an_auvs_colour() -> None:
    from auvhunt.studies.plots import auv_colours, short_label, sweep_series

    assert short_label("channel.loss_probability", 0.3) == "loss_probability 0.3"
    assert short_label("channel.range_m", 10.0) == "range_m 10.0 m"
    for n in (8, 12, 40):
        assert len(set(auv_colours(n))) == n
    sw = ah.sweep(ah.load(STATIC, {"run.steps": 4}),
                  {"channel.loss_probability": [0.0, 0.5], "fleet.estimator": ["last", "kalman"]},
                  runs=1, jobs=1, progress=False)
    _, lines = sweep_series(sw.points, sw.keys)
    assert list(lines) == ["estimator last", "estimator kalman"]
    point = next(iter(lines.values()))[0]
    assert point["second"] == "last" and len(point["aoi_ci95"]) == 2
    assert 0.0 <= point["no_fix"] <= 1.0  # the share of AUV-ticks that hold no fix


def test_a_large_fleets_figure_has_one_legend_line_for_its_auvs() -> None:
    from matplotlib.figure import Figure

    from auvhunt.studies.plots import LEGEND_AUVS, draw_trajectories

    for n, lines in ((8, 8), (LEGEND_AUVS + 4, 1)):
        rec = ah.run(ah.load(STATIC, {"run.steps": 2, "fleet.count": n})).record
        ax = Figure().subplots()
        draw_trajectories(ax, rec)
        labels = [t for t in ax.get_legend_handles_labels()[1] if t.startswith("AUV")]
        assert len(labels) == lines, labels
    assert labels == [f"AUVs 0-{LEGEND_AUVS + 3} (colour by id)"]


def test_a_figures_title_names_what_the_scenario_changes() -> None:
    from auvhunt.api.episodes import run_title

    ep = ah.run(ah.load(STATIC, {"fleet.count": 12, "run.seed": 3, "run.steps": 3}))
    head = run_title(ep.record, ep.metrics, launched=False).splitlines()[0]
    assert head == "paper_static: hap-iapf, seed 3; --set run.steps=3, fleet.count=12"
    plain = ah.run(ah.load(STATIC))  # nothing changed from the file
    assert run_title(plain.record, plain.metrics, launched=True).splitlines()[0] == (
        "paper_static: hap-iapf, seed 0 (launched)")


def test_figure_axes_are_labelled_from_the_schemas_meaning_texts() -> None:
    from auvhunt.studies.plots import axis_label

    assert axis_label("channel.range_m") == "Hard range limit (m)\nchannel.range_m"
    assert axis_label("channel.loss_probability") == \
        "A delivered packet is then lost with this probability\nchannel.loss_probability"
    assert axis_label("fleet.count") == "Number of hunter AUVs n\nfleet.count"
    assert axis_label("world.disturbance_mps2").startswith(
        "Bound of the random disturbance f_i(t) of eq. (1)")
    assert axis_label("no.such_key") == "no.such_key"
