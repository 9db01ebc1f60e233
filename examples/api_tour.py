"""A tour of the Python API: load, change, run, Monte Carlo, sweep, launch, certs.

Run from the repository root:  python examples/api_tour.py [OUT_DIR]
(the test suite runs it with small counts: tests/test_api.py).
"""

from __future__ import annotations

import sys
from pathlib import Path

import auvhunt as ah

RUNS = 10  # seeds per controller; the paper's studies use 100


def main(out: Path, runs: int = RUNS) -> None:
    # A scenario file, with overrides as typed values under dotted keys.
    sc = ah.load("scenarios/paper_static.toml", {"fleet.count": 12})
    # A changed copy, validated like a file: a bad key or value raises
    # ah.ScenarioError naming it.
    lossy = sc.replace({"channel.loss_probability": 0.3})

    # One in-process episode: its metrics and the whole record.
    ep = ah.run(lossy, seed=3)
    print(f"seed 3: completed at step {ep.metrics['completion_step']}, "
          f"{ep.metrics['channel']['lost_impairment']} receptions lost, "
          f"{len(ep.record.ticks)} ticks recorded")

    # Many seeds, two controllers on the same seeds.
    mc = ah.monte_carlo(lossy, runs=runs, controllers=["hap-iapf", "apf"], progress=False)
    for name, s in mc.summary["controllers"].items():
        print(f"{name}: success {s['success_rate']:.2f} over {s['runs']} runs")
    print(f"{len(mc.rows)} rows, e.g. keys {sorted(mc.rows[0])[:4]}")

    # A grid of values; nothing is written unless out= is given.
    sw = ah.sweep(sc, vary={"channel.loss_probability": [0, 0.3]}, runs=runs, progress=False)
    for point in sw.points:
        s = point["summary"]["controllers"]["hap-iapf"]
        print(f"loss {point['values']['channel.loss_probability']}: "
              f"success {s['success_rate']:.2f}")

    # The real fleet: one OS process per AUV, world, channel and recorder, over Zenoh.
    fl = ah.launch(lossy, seed=3, out=out / "fleet")
    same = fl.record.ticks == ep.record.ticks
    print(f"launched {len(fl.nodes)} processes; record equal to the in-process one: {same}")

    # The same fleet in secure mode: a fleet CA, a certificate per node,
    # mutual TLS and access rules that let each node put only its own keys
    # (force: this tour's own CA, made anew when the tour runs again).
    names = ah.certs(lossy, out / "certs", force=True)
    secure = ah.launch(lossy, seed=3, out=out / "secure", secure=out / "certs")
    print(f"secure mode ({len(names)} certificates): record equal: "
          f"{secure.record.ticks == ep.record.ticks}")


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else Path("out/api_tour"))
