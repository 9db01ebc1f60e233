"""Issue 2's acceptance: 100-run Monte Carlo of every controller in both
paper cases, and issue 3's loss robustness, on seeds 2000-2099: the gains
were chosen on seeds 0-299 (docs/paper-notes.md, open point 12), so the
acceptance is checked on seeds nothing was chosen on."""

from __future__ import annotations

from pathlib import Path

import pytest

import auvhunt as ah
from auvhunt.scenarios.schema import CONTROLLERS, load
from auvhunt.studies.montecarlo import summarise
from tests.conftest import DYNAMIC, STATIC

SEEDS = list(range(2000, 2100))


def _apart(a: dict, b: dict) -> bool:
    """95 % intervals of two means do not overlap, a below b."""
    return a["ci95"][1] < b["ci95"][0]


@pytest.mark.slow
@pytest.mark.process  # forked Monte Carlo workers
@pytest.mark.parametrize("path,median_band,window_apart", [
    (STATIC, (54, 74), False), (DYNAMIC, (53, 73), True)])
def test_paper_monte_carlo(path: Path, median_band: tuple[int, int],
                           window_apart: bool) -> None:
    sc = load(path)
    res = ah.monte_carlo(sc, controllers=CONTROLLERS, seeds=SEEDS, progress=False).results
    s = {c: summarise(r, sc.run.steps) for c, r in res.items()}
    h, apf = s["hap-iapf"], s["apf"]
    assert h["success_rate"] >= 0.95
    assert median_band[0] <= h["completion_step"]["median"] <= median_band[1]
    assert all(m["min_obstacle_distance_m"] >= 3.0 for m in res["hap-iapf"])
    for m in res["hap-iapf"]:
        if m["completed"]:
            assert m["formation"]["max_gap_deg"] <= 60 and m["formation"]["radius_std_m"] <= 0.5
    # HAP-IAPF beats APF: time to capture (failures counted as T), heading deflections
    assert _apart(h["completion_step_censored"], apf["completion_step_censored"])
    assert h["heading_deflections"]["mean"] < apf["heading_deflections"]["mean"]
    assert h["success_rate"] > apf["success_rate"]
    # Path over the paper's window (steps 20-40 / 20-60), as Table 4 orders it.
    # Static: 60.97 against 61.15 m, the intervals touch (README); on seeds
    # 0-499 (docs/paper-notes.md, open point 12) HAP-IAPF's is lower in every
    # block of 100. Dynamic: the intervals apart. From the start to
    # completion it is far shorter in both cases.
    assert h["path_length_m"]["mean"] < apf["path_length_m"]["mean"]
    if window_apart:
        assert _apart(h["path_length_m"], apf["path_length_m"])
    assert _apart(h["path_to_completion_m"], apf["path_to_completion_m"])


@pytest.mark.slow
@pytest.mark.process  # forked Monte Carlo workers
def test_loss_robustness_issue_3() -> None:
    """Issue 3's item 4: success >= 0.9 at 30 % fixed loss with Kalman tracks
    (0.96 on these seeds with the gains that reproduce Table 4;
    docs/robustness.md)."""
    sc = load(STATIC, ["channel.loss_probability=0.3", "fleet.estimator=kalman"])
    res = ah.monte_carlo(sc, controllers=["hap-iapf"], seeds=SEEDS, progress=False).results
    h = summarise(res["hap-iapf"], sc.run.steps)
    assert h["success_rate"] >= 0.9
    assert h["channel"]["delivery_ratio"] < 0.4  # the loss is there (0.34)
