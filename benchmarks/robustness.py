"""Weak-communication robustness study behind docs/robustness.md.

HAP-IAPF on the paper's static scenario: fixed loss 0, 0.1, 0.3, 0.5 with each
estimator; then the acoustic study case (modem, TDMA) and MAC variants.
Prints markdown tables. Usage: python benchmarks/robustness.py [--runs N]
"""

from __future__ import annotations

import argparse
from pathlib import Path

from scenarios.montecarlo import run_many, summarise
from scenarios.schema import load

ROOT = Path(__file__).resolve().parents[1]
STATIC = ROOT / "scenarios" / "paper_static.toml"
ACOUSTIC = ROOT / "scenarios" / "acoustic_static.toml"
ESTIMATORS = ("kalman", "dead-reckoning", "last")


def row(label: str, path: Path, overrides: list[str], runs: int) -> str:
    sc = load(path, overrides)
    res = run_many(sc, ["hap-iapf"], runs, progress=False)["hap-iapf"]
    s = summarise(res, sc.run.steps)
    cs = s["completion_step"]
    ch = s["channel"]
    med = f"{cs['median']:.0f}" if cs["median"] is not None else "-"
    mean = f"{cs['mean']:.1f}" if cs["mean"] is not None else "-"
    nb = s["estimation"]["neighbour_rmse_m"]["mean"]
    obs = s["min_obstacle_distance_m"]["min"]
    lat = ch["latency_s"]["mean"]
    nbs = "-" if nb is None else f"{nb:.2f}"
    lats = "-" if lat is None else f"{lat:.2f}"
    return (f"| {label} | {s['success_rate']:.2f} | {med} | {mean} | {nbs} | "
            f"{ch['delivery_ratio']:.2f} | {lats} | {obs:.2f} |")


HEAD = ("| case | success | median step | mean step | neighbour RMSE m | delivered "
        "| latency s | min obstacle m |\n|---|---|---|---|---|---|---|---|")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=100)
    args = ap.parse_args()
    n = args.runs
    print(f"## Fixed loss on the paper's static scenario ({n} seeds each)\n")
    print(HEAD)
    for loss in (0.0, 0.1, 0.3, 0.5):
        for est in ESTIMATORS:
            print(row(f"loss {loss:.1f}, {est}", STATIC,
                      [f"channel.loss_probability={loss}", f"fleet.estimator={est}"], n),
                  flush=True)
    print(f"\n## Acoustic study case, scenarios/acoustic_static.toml ({n} seeds each)\n")
    print(HEAD)
    for est in ESTIMATORS:
        print(row(f"nanomodem, TDMA, {est}", ACOUSTIC, [f"fleet.estimator={est}"], n),
              flush=True)
    for label, ov in [("every_tick (all at once)", ["channel.mac=every_tick"]),
                      ("ALOHA p = 0.3", ["channel.mac=aloha", "channel.aloha_probability=0.3"]),
                      ("ALOHA p = 0.1", ["channel.mac=aloha", "channel.aloha_probability=0.1"]),
                      ("TDMA, micromodem-psk", ["channel.preset=micromodem-psk"]),
                      ("TDMA, nav noise 0.5 m", ["world.nav_position_std_m=0.5",
                                                 "world.nav_velocity_std_mps=0.1"]),
                      ("TDMA, nav noise 0.5 m, dead-reckoning",
                       ["world.nav_position_std_m=0.5", "world.nav_velocity_std_mps=0.1",
                        "fleet.estimator=dead-reckoning"])]:
        print(row(label, ACOUSTIC, ov, n), flush=True)


if __name__ == "__main__":
    main()
