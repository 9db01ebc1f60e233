"""The weak-communication metrics against hand-made records (docs/robustness.md)."""

from __future__ import annotations

import numpy as np
import pytest

import auvhunt as ah
from auvhunt.engine.record import Record, TickEntry
from auvhunt.studies.metrics import algebraic_connectivity, stragglers, target_fix_ages
from tests.conftest import STATIC


def record(pos: list[list[list[float]]], target: list[list[float]],
           fates: list[list[list]]) -> Record:
    """A record of len(pos) ticks, dt = 1 s, with these positions, target and fates."""
    n = len(pos[0])
    ticks = [TickEntry.from_record({
        "tick": k, "t": float(k), "pos": np.ravel(p).tolist(), "vel": [0.0] * 2 * n,
        "target": tg, "target_vel": [0.0, 0.0], "obstacles": [], "accel": None, "fates": f,
        "sent": [], "mac_dropped": [], "beliefs": [], "active": [True] * n, "events": []})
        for k, (p, tg, f) in enumerate(zip(pos, target, fates, strict=True))]
    return Record({"dt_s": 1.0, "count": n}, ticks)


def delivered(sender: int, receiver: int, k: int) -> list:
    """A packet made at tick k - 1 and delivered at tick k (outcome 0)."""
    return [sender, k - 1, receiver, 0, float(k - 1), float(k)]


def test_connectivity_drops_to_zero_when_the_graph_splits() -> None:
    """Three AUVs hear each other every tick until tick 2; from then on AUV 2
    hears nobody and nobody hears it. With a memory of 1 s its links last to
    tick 3, and from tick 4 the graph is split: lambda_2 = 0. A complete graph
    of three has lambda_2 = 3."""
    pairs = [(i, j) for i in range(3) for j in range(3) if i != j]
    fates = [[]] + [[delivered(i, j, k) for i, j in pairs if k <= 2 or 2 not in (i, j)]
                    for k in range(1, 6)]
    rec = record([[[0, 0], [1, 0], [2, 0]]] * 6, [[50, 50]] * 6, fates)
    lam = algebraic_connectivity(rec, memory_s=1.0)
    assert lam[1:4] == pytest.approx([3.0, 3.0, 3.0])
    assert lam[0] == 0.0 and lam[4] == 0.0 and lam[5] == 0.0
    # two linked AUVs alone: lambda_2 of K2 is 2
    two = record([[[0, 0], [1, 0]]] * 2, [[50, 50]] * 2, [[], [delivered(0, 1, 1)]])
    assert algebraic_connectivity(two, 1.0)[1] == pytest.approx(2.0)


def test_the_age_of_a_target_fix_relayed_once() -> None:
    """AUV 0 senses the target at tick 2 only; the packet it makes at tick 3
    (holding that fix) reaches AUV 1 at tick 4. AUV 0's fix is then 1, 2, 3 s
    old at ticks 3-5; AUV 1 has none before tick 4, then one 2 and 3 s old."""
    far, near = [100.0, 100.0], [0.0, 5.0]
    target = [far, far, near, far, far, far]
    pos = [[[0.0, 0.0], [-50.0, 0.0]]] * 6
    fates = [[], [], [], [], [delivered(0, 1, 4)], []]
    ages = target_fix_ages(record(pos, target, fates), sense_m=10.0)
    assert np.isnan(ages[:2]).all()
    assert ages[2:, 0].tolist() == [0.0, 1.0, 2.0, 3.0]
    assert np.isnan(ages[:4, 1]).all() and ages[4:, 1].tolist() == [2.0, 3.0]
    # a fix older than the one held is not taken: AUV 1 senses at tick 5 itself
    target5 = [far, far, near, far, far, [-50.0, 5.0]]
    ages5 = target_fix_ages(record(pos, target5, fates), sense_m=10.0)
    assert ages5[5, 1] == 0.0


def test_stragglers_are_auvs_out_of_everyones_range() -> None:
    pos = np.array([[0.0, 0.0], [5.0, 0.0], [0.0, 8.0], [40.0, 0.0]])
    assert stragglers(pos, 10.0) == 1
    assert stragglers(pos[:3], 10.0) == 0
    assert stragglers(np.array([[0.0, 0.0], [30.0, 0.0]]), 10.0) == 2


def test_a_failed_run_under_loss_ends_with_its_straggler() -> None:
    """Seed 0 at 50 % loss (docs/robustness.md): AUV 0 slowed among the
    obstacles, fell out of range, never heard a target fix, and ends 38 m
    from the target, more than L from every other AUV."""
    ep = ah.run(ah.load(STATIC, {"channel.loss_probability": 0.5,
                                 "fleet.estimator": "kalman"}), seed=0)
    m = ep.metrics
    assert not m["completed"] and m["stragglers"] == 1
    assert m["connectivity"]["connected_share"] < 0.6
    ages = target_fix_ages(ep.record, 10.0)
    assert np.isnan(ages[:, 0]).all()  # AUV 0 never held a fix
    clean = ah.run(ah.load(STATIC), seed=0).metrics
    assert clean["stragglers"] == 0 and clean["connectivity"]["connected_share"] == 1.0


def test_target_error_is_split_at_the_first_detection() -> None:
    """Before anyone sees the target the fleet has only the a-priori start,
    tens of metres off for a cruising target; after it, a fix within L."""
    est = ah.run(ah.load(STATIC), seed=0).metrics["estimation"]
    assert est["target_rmse_before_detection_m"] > 5.0
    assert est["target_rmse_after_detection_m"] < 2.0
    assert (est["target_rmse_after_detection_m"] < est["target_rmse_m"]
            < est["target_rmse_before_detection_m"])
