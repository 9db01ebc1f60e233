"""`auvhunt compare`: paired differences on a made-up table, against values
worked out by hand; then on a real study, through the command line's code."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

import auvhunt as ah
from auvhunt.cli import main
from auvhunt.studies import folder
from auvhunt.studies.compare import compare, mcnemar_exact_p
from tests.conftest import STATIC

AXIS = "controller.hap-iapf.comms_aware"


def made_up(out: Path) -> None:
    """20 seeds of comms_aware false / true: both succeed on seeds 0-5 (a = 6),
    only 'true' on 6-13 (b = 8), only 'false' on 14-15 (c = 2), neither on
    16-19 (d = 4); every run safe; capture at step 60 for 'true', 70 for
    'false', failures at the run length 100."""
    out.mkdir()
    (out / "study.json").write_text(json.dumps({
        "axes": {AXIS: [False, True], "fleet.controller": ["hap-iapf"]},
        "seeds": list(range(20)), "run_steps": 100}))
    cols = [AXIS, "fleet.controller", "seed", "completed", "completed_safely",
            "completion_step"]
    with open(out / "runs.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(cols)
        for seed in range(20):
            on = seed < 14
            off = seed < 6 or 14 <= seed < 16
            for value, ok, step in ((False, off, 70), (True, on, 60)):
                flag = "true" if ok else "false"
                w.writerow(["true" if value else "false", "hap-iapf", seed, flag, flag,
                            step if ok else ""])


def test_paired_differences_and_mcnemar_against_hand_values(tmp_path: Path) -> None:
    made_up(tmp_path / "s")
    (row,) = compare(tmp_path / "s", AXIS, "false")
    assert row.value == "true" and row.pairs == 20 and row.point == {"fleet.controller":
                                                                      "hap-iapf"}
    # p1 = 14/20, p2 = 8/20; Wilson 95 %: [0.48103, 0.85453] and [0.21881, 0.61342];
    # ad - bc = 24 - 16 = 8 < n/2, so phi = 0 and the interval is
    # 0.3 -+ sqrt(0.21897^2 + 0.21342^2) = -0.00577 and 0.3 + sqrt(0.18119^2 + 0.15453^2)
    # = 0.53814
    d, lo, hi = row.success_diff
    assert d == pytest.approx(0.3) and lo == pytest.approx(-0.00577, abs=2e-5)
    assert hi == pytest.approx(0.53814, abs=2e-5)
    assert row.safe_success_diff == row.success_diff
    # McNemar exact: b = 8, c = 2, 2 P(B <= 2), B ~ Bin(10, 1/2) = 2 (1 + 10 + 45) / 1024
    assert row.success_mcnemar_p == pytest.approx(112 / 1024)
    # time: seeds 0-5: 60 - 70 = -10; 6-13: 60 - 100 = -40; 14-15: 100 - 70 = +30;
    # 16-19: 0. Mean (6 (-10) + 8 (-40) + 2 (30)) / 20 = -16
    t = row.time_to_capture_diff
    assert t["n"] == 20 and t["mean"] == pytest.approx(-16.0)
    sd = (sum((x + 16.0) ** 2 for x in [-10] * 6 + [-40] * 8 + [30] * 2 + [0] * 4) / 19) ** 0.5
    half = 1.959963984540054 * sd / 20 ** 0.5
    assert t["ci95"] == pytest.approx([-16.0 - half, -16.0 + half])


def test_mcnemar_is_one_when_no_pair_disagrees_and_symmetric() -> None:
    assert mcnemar_exact_p([True, False], [True, False]) == 1.0
    x, y = [True] * 5 + [False] * 5, [False] * 10  # b = 5, c = 0: 2 / 2^5
    assert mcnemar_exact_p(x, y) == mcnemar_exact_p(y, x) == pytest.approx(2 / 32)


def test_compare_a_real_study_through_the_command_line(tmp_path: Path,
                                                      monkeypatch: pytest.MonkeyPatch,
                                                      capsys: pytest.CaptureFixture) -> None:
    monkeypatch.setattr(folder, "_git_commit", lambda: "test")
    out = tmp_path / "s"
    ah.sweep(ah.load(STATIC, {"run.steps": 30, "channel.loss_probability": 0.5}),
             {AXIS: [False, True]}, runs=3, jobs=1, progress=False, out=out)
    assert main(["compare", str(out), "--axis", AXIS, "--base", "false"]) == 0
    printed = capsys.readouterr().out
    assert "| hap-iapf | true | 3 |" in printed
    assert (out / "compare.png").stat().st_size > 5_000
    assert json.loads((out / "compare.json").read_text())["rows"][0]["pairs"] == 3
    # elsewhere with --out: the study's own comparison stays as it was
    held = (out / "compare.md").read_bytes()
    assert main(["compare", str(out), "--axis", AXIS, "--base", "true", "--out",
                 str(tmp_path / "against-true")]) == 0
    capsys.readouterr()
    assert (out / "compare.md").read_bytes() == held
    assert "| hap-iapf | false | 3 |" in (tmp_path / "against-true" / "compare.md").read_text()
    (tmp_path / "afile").write_text("x")
    assert main(["compare", str(out), "--axis", AXIS, "--base", "true", "--out",
                 str(tmp_path / "afile")]) == 2
    assert "afile" in capsys.readouterr().err
    assert main(["compare", str(out), "--axis", "fleet.count", "--base", "8"]) == 2
    assert "not an axis" in capsys.readouterr().err
    assert main(["compare", str(out), "--axis", AXIS, "--base", "maybe"]) == 2
    capsys.readouterr()
    ah.run(ah.load(STATIC, {"run.steps": 5})).save(tmp_path / "run")
    assert main(["compare", str(tmp_path / "run"), "--axis", AXIS, "--base", "false"]) == 2
    assert ("a run's folder, not a study's (no study.json and runs.csv); plot its record: "
            f"auvhunt plot {tmp_path / 'run' / 'record.msgpack'}") in capsys.readouterr().err


def test_the_figures_rows_name_the_key_of_every_value(tmp_path: Path) -> None:
    """compare.png: 'channel.loss_probability=0.3, fleet.controller=apf', not '0.3, ...'."""
    from auvhunt.studies.compare import Paired, compare_figure, row_labels
    from auvhunt.studies.results import Stats

    none: Stats = {"n": 0, "mean": None, "median": None, "ci95": None}
    rows = [Paired({"channel.loss_probability": v}, "apf", 3, [0.0, -0.5, 0.5], 1.0,
                   [0.0, -0.5, 0.5], 1.0, none) for v in ("0", "0.3")]
    assert row_labels("fleet.controller", rows) == [
        "channel.loss_probability=0, fleet.controller=apf",
        "channel.loss_probability=0.3, fleet.controller=apf"]
    compare_figure("fleet.controller", "hap-iapf", rows, tmp_path / "compare.png")
    assert (tmp_path / "compare.png").stat().st_size > 5_000


def test_a_float_base_as_written_and_a_cut_study_said(tmp_path: Path,
                                                     monkeypatch: pytest.MonkeyPatch,
                                                     capsys: pytest.CaptureFixture) -> None:
    """`--base 0` names the value 0.0 of a float axis (and 0.0 the value 0),
    as `--vary` takes them;
    a study cut short is compared on the seeds both values ran, and says so
    (a note, and "partial" in compare.md and compare.png's title)."""
    monkeypatch.setattr(folder, "_git_commit", lambda: "test")
    out = tmp_path / "s"
    ah.sweep(ah.load(STATIC, {"run.steps": 10}), {"channel.loss_probability": [0.0, 0.5]},
             runs=2, jobs=1, progress=False, out=out)
    table = out / "runs.csv"
    table.write_text("\n".join(table.read_text().splitlines()[:-1]) + "\n")  # 3 of 4 runs
    assert main(["compare", str(out), "--axis", "channel.loss_probability",
                 "--base", "0"]) == 0
    err = capsys.readouterr().err
    assert "the study is not finished (3 of 4 runs)" in err
    md = (out / "compare.md").read_text()
    assert md.startswith("# Paired comparison: channel.loss_probability against 0.0 "
                         "(partial: 3 of 4 runs)")
    assert json.loads((out / "compare.json").read_text())["rows"][0]["pairs"] == 1
