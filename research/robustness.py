"""Weak-communication robustness study behind docs/robustness.md.

HAP-IAPF on the paper's static scenario: fixed loss 0, 0.1, 0.3, 0.5 with each
estimator; the acoustic study case (modem, TDMA) and MAC variants; latency
against update period on an otherwise ideal channel.
Prints markdown tables. The seeds default to 2000-2099: the presets' gains
were chosen on seeds 0-299 (docs/paper-notes.md, open point 12).
Usage: python research/robustness.py [--seeds 2000-2099] [--sections loss,acoustic,latency]
"""

from __future__ import annotations

import argparse
from pathlib import Path

from held_out import add_seeds, seeds_of  # research/held_out.py

import auvhunt as ah
from auvhunt.scenarios.schema import load
from auvhunt.studies.montecarlo import summarise

ROOT = Path(__file__).resolve().parents[1]
STATIC = ROOT / "scenarios" / "paper_static.toml"
ACOUSTIC = ROOT / "scenarios" / "acoustic_static.toml"
ESTIMATORS = ("kalman", "dead-reckoning", "last")


def row(label: str, path: Path, overrides: list[str], seeds: list[int]) -> str:
    sc = load(path, overrides)
    res = ah.monte_carlo(sc, controllers=["hap-iapf"], seeds=seeds,
                         progress=False).results["hap-iapf"]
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
    return (f"| {label} | {s['success_rate']:.2f} | {s['safe_success_rate']:.2f} "
            f"| {s['hull_contacts']['mean']:.2f} | {med} | {mean} | {nbs} | "
            f"{ch['delivery_ratio']:.2f} | {lats} | {obs:.2f} |")


HEAD = ("| case | success | safe success | hull contacts per run | median step | mean step "
        "| neighbour RMSE m | delivered | latency s | min obstacle m |\n"
        "|---|---|---|---|---|---|---|---|---|---|")


def loss_section(seeds: list[int]) -> None:
    print(f"## Fixed loss on the paper's static scenario ({len(seeds)} seeds each)\n")
    print(HEAD)
    for loss in (0.0, 0.1, 0.3, 0.5):
        for est in ESTIMATORS:
            print(row(f"loss {loss:.1f}, {est}", STATIC,
                      [f"channel.loss_probability={loss}", f"fleet.estimator={est}"], seeds),
                  flush=True)
    # The gain that trades the paper's window path for cohesion under loss
    # (docs/paper-notes.md, open point 12): the attraction saturated at 3 m/s
    # instead of 1.95, so k_a F_T stays at V_max until k_a < 1 and the fleet
    # does not slow among the obstacles.
    for loss in (0.3, 0.5):
        print(row(f"loss {loss:.1f}, kalman, target_force_max 3", STATIC,
                  [f"channel.loss_probability={loss}", "fleet.estimator=kalman",
                   "controller.hap-iapf.target_force_max=3"], seeds), flush=True)


def acoustic_section(seeds: list[int]) -> None:
    print(f"## Acoustic study case, scenarios/acoustic_static.toml ({len(seeds)} seeds each)\n")
    print(HEAD)
    for est in ESTIMATORS:
        print(row(f"nanomodem, TDMA, {est}", ACOUSTIC, [f"fleet.estimator={est}"], seeds),
              flush=True)
    for label, ov in [("every_tick (all at once)", ["channel.mac=every_tick"]),
                      ("ALOHA p = 0.3", ["channel.mac=aloha", "channel.aloha_probability=0.3"]),
                      ("ALOHA p = 0.1", ["channel.mac=aloha", "channel.aloha_probability=0.1"]),
                      ("TDMA, micromodem-psk", ["channel.preset=micromodem-psk"]),
                      ("TDMA, nav noise 0.5 m", ["world.nav_position_std_m=0.5",
                                                 "world.nav_velocity_std_mps=0.1"]),
                      ("TDMA, nav noise 0.5 m, dead-reckoning",
                       ["world.nav_position_std_m=0.5", "world.nav_velocity_std_mps=0.1",
                        "fleet.estimator=dead-reckoning"]),
                      ("TDMA, quiet modem SL 95 dB", ["channel.source_level_db=95"]),
                      ("TDMA, SL 95 dB, Rayleigh fading",
                       ["channel.source_level_db=95", "channel.fading=rayleigh"]),
                      ("TDMA, SL 100 dB, Rayleigh fading",
                       ["channel.source_level_db=100", "channel.fading=rayleigh"]),
                      ("TDMA, Rayleigh fading, 6 dB shadowing",
                       ["channel.fading=rayleigh", "channel.shadowing_std_db=6"])]:
        print(row(label, ACOUSTIC, ov, seeds), flush=True)


def latency_section(seeds: list[int]) -> None:
    """Latency and update period apart: the ideal channel, but every AUV hears
    every other (range 1000 m, as the acoustic modem does), tracks kept 20 s
    (as in the acoustic case), Kalman."""
    print(f"## Latency against update period, paper static world ({len(seeds)} seeds each)\n")
    print(HEAD)
    base = ["fleet.estimator=kalman", "channel.range_m=1000", "fleet.neighbour_timeout_s=20"]
    for d in (0, 1, 2, 3, 4, 5):
        print(row(f"every tick, extra delay {d} s", STATIC, base + [f"channel.extra_delay_s={d}"],
                  seeds), flush=True)
    for slot in (0.2, 0.4, 0.8):
        print(row(f"TDMA, frame {8 * slot:.1f} s", STATIC,
                  base + ["channel.mac=tdma", f"channel.tdma_slot_s={slot}"], seeds), flush=True)
    print(row("TDMA, frame 6.4 s, extra delay 1 s", STATIC,
              base + ["channel.mac=tdma", "channel.tdma_slot_s=0.8", "channel.extra_delay_s=1"],
              seeds), flush=True)
    print(row("every tick, extra delay 3 s, tracks kept 2 s (the default)", STATIC,
              ["fleet.estimator=kalman", "channel.range_m=1000", "channel.extra_delay_s=3"], seeds),
          flush=True)


SECTIONS = {"loss": loss_section, "acoustic": acoustic_section, "latency": latency_section}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0], allow_abbrev=False)
    add_seeds(ap)
    ap.add_argument("--sections", default=",".join(SECTIONS),
                    help="comma-separated: " + ", ".join(SECTIONS))
    args = ap.parse_args()
    names = args.sections.split(",")
    unknown = [x for x in names if x not in SECTIONS]
    if unknown:
        ap.error(f"--sections {args.sections!r}: unknown {', '.join(map(repr, unknown))} "
                 f"(known: {', '.join(SECTIONS)})")
    seeds = seeds_of(ap, args)
    print(f"seeds {args.seeds}\n")
    for i, name in enumerate(names):
        if i:
            print()
        SECTIONS[name](seeds)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
