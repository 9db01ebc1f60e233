"""Typed scenario schema: TOML file -> validated, frozen dataclasses.

Every key is declared once here with its type, unit, default and limits; the
loader rejects unknown keys by name (with the nearest valid key), wrong
types and out-of-range values, always naming file, key and value.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from auvhunt.scenarios.layout import start_positions


class ScenarioError(ValueError):
    """Bad scenario input; the message names file, key and value."""


def spec(default: Any, doc: str, unit: str = "-", lo: float | None = None,
         hi: float | None = None, choices: tuple[str, ...] | None = None,
         strict_lo: bool = False) -> Any:
    """Declare a schema field with its documentation and limits."""
    meta = {"doc": doc, "unit": unit, "lo": lo, "hi": hi, "choices": choices,
            "strict_lo": strict_lo}
    if isinstance(default, (list, dict)):
        def factory(d: Any = default) -> Any:
            return type(d)(d)
        return field(default_factory=factory, metadata=meta)
    return field(default=default, metadata=meta)


CONTROLLERS = ("hap-iapf", "apf", "oapf")
# Carrier frequencies where the absorption and noise formulas of
# auvhunt.channel.physics are used (Thorp; Wenz-type noise), kHz.
F_MIN_KHZ, F_MAX_KHZ = 0.1, 100.0


@dataclass(frozen=True)
class RunConfig:
    name: str = spec("scenario", "Scenario name, copied into metrics.json.")
    seed: int = spec(0, "Seed of every random stream of the run.", lo=0)
    steps: int = spec(100, "Maximum number of steps T (paper Table 1).", "steps", lo=1)
    dt_s: float = spec(1.0, "Time step (paper Table 1).", "s", lo=0.0, strict_lo=True)
    settle_steps: int = spec(
        10, "Steps the run goes on after completion before it stops; "
        "the final formation is measured at the last step.", "steps", lo=0)
    clock: str = spec("lockstep", "Clock of the distributed runtime: 'lockstep' (every "
                      "tick waits for every live agent; bit-identical to the in-process "
                      "runtime) or 'realtime' (ticks paced by the wall clock, "
                      "run.realtime_factor; a command not in by the end of its tick "
                      "is late and the AUV holds its last one). The in-process "
                      "runtime is always lockstep.", choices=("lockstep", "realtime"))
    realtime_factor: float = spec(1.0, "With run.clock = 'realtime': simulated seconds "
                                  "per wall-clock second (a tick lasts dt_s / factor).",
                                  lo=0.0, strict_lo=True)


@dataclass(frozen=True)
class FleetConfig:
    count: int = spec(8, "Number of hunter AUVs n.", lo=1, hi=256)
    controller: str = spec("hap-iapf", "Controller of every AUV.", choices=CONTROLLERS)
    estimator: str = spec("dead-reckoning", "Neighbour and target estimator: 'last' "
                          "(last report as is), 'dead-reckoning' (moved on at its "
                          "reported velocity), 'kalman' (filterpy tracks).",
                          choices=("last", "dead-reckoning", "kalman"))
    start_center_m: list[float] = spec([0.0, 0.0], "Centre of the start grid.", "m")
    start_spacing_m: float = spec(4.0, "Spacing of the start grid (4 columns).", "m",
                                  lo=0.0, strict_lo=True)
    start_jitter_m: float = spec(0.5, "Uniform random offset of each start "
                                 "position, per axis, drawn from the world stream.", "m", lo=0.0)
    start_positions_m: list[list[float]] = spec(
        [], "Explicit start positions, one [x, y] per AUV; overrides the grid.", "m")
    sensing_range_m: float = spec(10.0, "Sensing and communication range L.", "m",
                                  lo=0.0, strict_lo=True)
    max_speed_mps: float = spec(3.0, "V_max.", "m/s", lo=0.0, strict_lo=True)
    min_speed_mps: float = spec(0.1, "V_min.", "m/s", lo=0.0)
    max_accel_mps2: float = spec(1.5, "a_max (not given in the paper).", "m/s^2",
                                 lo=0.0, strict_lo=True)
    body_radius_m: float = spec(0.5, "Hull radius of an AUV (not given in the paper): "
                                "a hull that touches an obstacle or another hull is a "
                                "collision event.", "m", lo=0.0)
    command_map: str = spec("velocity", "How the controller's output becomes the "
                            "acceleration of eq. (1): 'velocity' = it is the desired "
                            "velocity, tracked within a_max (ours, open point 5); "
                            "'acceleration' = it is the acceleration itself, clipped "
                            "at a_max (the literal reading, an ablation).",
                            choices=("velocity", "acceleration"))
    safety_governor: bool = spec(True, "Cap the closing speed towards each sensed "
                                 "obstacle so the AUV can always brake before the "
                                 "safety distance (open point 5; ours).")
    safety_barrier: bool = spec(False, "A safety layer that needs no communication "
                                "(agents/safety.py; ours): a control-barrier-function "
                                "filter between the controller and the command over the "
                                "bodies the AUV's own sonar senses (world.contact_range_m), "
                                "other hulls and obstacles alike; it keeps hulls "
                                "safety_margin_m apart and obstacle centres "
                                "world.safety_distance_m + safety_margin_m away, and "
                                "takes over the governor's job. On by default under "
                                "controller.hap-iapf.comms_aware.")
    safety_margin_m: float = spec(0.5, "Margin the governor keeps beyond "
                                  "world.safety_distance_m, and the barrier beyond that and "
                                  "beyond two touching hulls.", "m", lo=0.0)
    safety_noise_sigmas: float = spec(3.0, "The governor also keeps this many standard "
                                      "deviations of the sensed gap's error: "
                                      "hypot(world.nav_position_std_m, "
                                      "world.obstacle_position_std_m) (zero in the "
                                      "paper presets).", lo=0.0)
    on_agent_loss: str = spec("hold", "When an agent process vanishes: its AUV keeps "
                              "its last command ('hold') or brakes ('stop').",
                              choices=("hold", "stop"))
    command_timeout_s: float = spec(0.0, "Vehicle watchdog under the real-time clock: "
                                    "an AUV whose latest command is at least this old "
                                    "brakes until a fresh one comes (0: off, it holds "
                                    "the last one).", "s", lo=0.0)
    relay_target_fix: bool = spec(True, "Every packet carries the freshest target fix "
                                  "its sender holds, its own or one it heard, with the "
                                  "time the fix was taken, so a sighting spreads hop by "
                                  "hop and receivers keep the freshest (false: only "
                                  "its own sightings, an ablation).")
    neighbour_timeout_s: float = spec(2.0, "A neighbour whose latest report is older "
                                      "than this (its age since it was made, not since "
                                      "it arrived) is forgotten: keep it above the "
                                      "channel's latency plus its update period "
                                      "(docs/robustness.md).", "s", lo=0.0,
                                      strict_lo=True)


@dataclass(frozen=True)
class TargetConfig:
    start_m: list[float] = spec([100.0, 110.0], "Initial target position X_t, known "
                                "a priori to every AUV (assumption 2).", "m")
    sensing_range_m: float = spec(20.0, "Target sensing range r_T.", "m", lo=0.0,
                                  strict_lo=True)
    cruise_velocity_mps: list[float] = spec(
        [-0.3, -0.5], "Cruise velocity V_T1, read as a vector like X_t in Table 1 "
        "(open point 6).", "m/s")
    cruise_heading_spread_deg: float = spec(
        0.0, "The cruise heading is turned by an angle drawn uniformly from "
        "[-spread, spread] once per run (the paper's 'random direction').", "deg",
        lo=0.0, hi=180.0)
    escape_speed_mps: float = spec(1.697, "Escape speed V_T2.", "m/s", lo=0.0)
    escape_model: str = spec(
        "resultant", "Escape speed: 'resultant' = V_T2 times the mean resultant length "
        "of the threat bearings (hemmed in, it slows), 'constant' = always V_T2.",
        choices=("resultant", "constant"))
    avoid_obstacles: bool = spec(True, "The target steers away from obstacles "
                                 "within obstacle_range_m (not in the paper).")
    obstacle_range_m: float = spec(8.0, "Range at which the target shies away "
                                   "from an obstacle centre.", "m", lo=0.0)


@dataclass(frozen=True)
class ObstacleConfig:
    center_m: list[float] = spec([0.0, 0.0], "Centre at t = 0.", "m")
    radius_m: float = spec(2.0, "Radius.", "m", lo=0.0)
    velocity_mps: list[float] = spec([0.0, 0.0], "Constant velocity.", "m/s")


@dataclass(frozen=True)
class GenerateConfig:
    """A family of worlds: each seed draws its own (scenarios/generate.py)."""

    obstacles: int = spec(0, "Static obstacles drawn per seed, besides the scenario's "
                          "[[obstacles]] (0 with no moving ones: no generator).", lo=0, hi=200)
    moving_obstacles: int = spec(0, "Obstacles drawn per seed that move at a constant "
                                 "velocity, heading drawn uniformly.", lo=0, hi=200)
    radius_m: list[float] = spec([1.0, 3.0], "Range [min, max] of the drawn radii "
                                 "(uniform).", "m")
    speed_mps: list[float] = spec([0.2, 0.8], "Range [min, max] of the moving obstacles' "
                                  "speeds (uniform).", "m/s")
    approach_share: float = spec(0.5, "Share of the drawn obstacles placed in the approach "
                                 "corridor, the band of approach_width_m from the start "
                                 "grid's centre to the target's start; the rest anywhere "
                                 "in the area.", lo=0.0, hi=1.0)
    approach_width_m: float = spec(30.0, "Width of the approach corridor.", "m", lo=0.0,
                                   strict_lo=True)
    area_margin_m: float = spec(30.0, "The area: the box round the start grid and the "
                                "target's start, this much larger on every side.", "m",
                                lo=0.0)
    min_gap_m: float = spec(4.0, "Free water between the edges of any two obstacles (at "
                            "t = 0).", "m", lo=0.0)
    clearance_m: float = spec(10.0, "Free water between an obstacle's edge and every start "
                              "position and the target's start; at least "
                              "world.safety_distance_m plus the start jitter.", "m", lo=0.0)
    target_distance_spread_m: float = spec(0.0, "The target's start is drawn in a disc of "
                                           "this radius round target.start_m.", "m", lo=0.0)
    target_bearing_spread_deg: float = spec(0.0, "Before that, target.start_m is turned "
                                            "round the start grid's centre by an angle "
                                            "drawn uniformly from [-spread, spread], and "
                                            "target.cruise_velocity_mps with it (the "
                                            "cruise heading has its own spread on top, "
                                            "target.cruise_heading_spread_deg).", "deg",
                                            lo=0.0, hi=180.0)

    @property
    def active(self) -> bool:
        """Whether this table draws anything."""
        return bool(self.obstacles or self.moving_obstacles or self.target_distance_spread_m
                    or self.target_bearing_spread_deg)


@dataclass(frozen=True)
class WorldConfig:
    disturbance_mps2: float = spec(0.0, "Bound of the random disturbance f_i(t) of "
                                   "eq. (1), uniform in a disc.", "m/s^2", lo=0.0)
    safety_distance_m: float = spec(3.0, "Safety distance from an obstacle centre.",
                                    "m", lo=0.0)
    nav_position_std_m: float = spec(0.0, "Navigation noise on an AUV's own position "
                                     "(per axis).", "m", lo=0.0)
    nav_velocity_std_mps: float = spec(0.0, "Navigation noise on an AUV's own velocity "
                                       "(per axis).", "m/s", lo=0.0)
    target_position_std_m: float = spec(0.0, "Detection noise on the target's position.",
                                        "m", lo=0.0)
    target_velocity_std_mps: float = spec(0.0, "Detection noise on the target's "
                                          "velocity.", "m/s", lo=0.0)
    obstacle_position_std_m: float = spec(0.0, "Detection noise on obstacle centres.",
                                          "m", lo=0.0)
    target_range_m: float = spec(0.0, "Target detection range; 0 means L.", "m", lo=0.0)
    obstacle_range_m: float = spec(0.0, "Obstacle detection range; 0 means L.", "m",
                                   lo=0.0)
    contact_range_m: float = spec(0.0, "Range of each AUV's own sonar for nearby bodies "
                                  "(other hulls and obstacles, with no identity; their "
                                  "relative positions get world.obstacle_position_std_m "
                                  "of noise); 0 means L. Sensed only when "
                                  "fleet.safety_barrier is on, its one reader.", "m", lo=0.0)
    generate: GenerateConfig = field(default_factory=GenerateConfig)


@dataclass(frozen=True)
class EstimationConfig:
    neighbour_accel_std_mps2: float = spec(0.75, "Kalman process noise of neighbour "
                                           "tracks (white acceleration).", "m/s^2",
                                           lo=0.0, strict_lo=True)
    target_accel_std_mps2: float = spec(0.75, "Kalman process noise of the target "
                                        "track.", "m/s^2", lo=0.0, strict_lo=True)
    prior_position_std_m: float = spec(10.0, "Standard deviation of the a-priori "
                                       "target position (the track's start).", "m",
                                       lo=0.0, strict_lo=True)


@dataclass(frozen=True)
class TaskConfig:
    hunt_radius_m: float = spec(10.0, "Hunting convergence parameter R_T.", "m",
                                lo=0.0, strict_lo=True)
    centroid_tolerance_m: float = spec(1.0, "Completion: formation centre within this "
                                       "distance of the target.", "m", lo=0.0,
                                       strict_lo=True)
    ring_tolerance: float = spec(0.5, "Completion: every AUV within "
                                 "[1 - tol, 1 + tol] x R_T of the target.", lo=0.0, hi=1.0)


@dataclass(frozen=True)
class HapIapfConfig:
    obstacle_range_m: float = spec(8.0, "Obstacle influence range R.", "m", lo=0.0,
                                   strict_lo=True)
    neighbour_constant: float = spec(1.0, "Friendly neighbour repulsion constant h_0.",
                                     lo=0.0)
    perturbation: float = spec(0.1, "Perturbation omega added perpendicular to the "
                               "target line when the force vanishes.", "m/s", lo=0.0)
    weights: str = spec("complement", "Attraction weight k_a: 'complement' = "
                        "2(1 - mu(c_In)) (our reading), 'literal' = 2 mu(c_In) "
                        "(eq. 16 as printed, cannot hunt).", choices=("complement", "literal"))
    neighbour_balance: str = spec(
        "literal", "Where the neighbour term of eqs. (11)-(12) changes sign: 'literal' "
        "at L / (2 sin(pi/n)) (13.1 m, beyond L), 'chord' at the ring chord "
        "2 R_T sin(pi/n) (7.65 m), so the even ring is an equilibrium (open point 2).",
        choices=("literal", "chord"))
    target_gain: float = spec(0.375, "Gain on F_T; with k_a = 2 far from obstacles the "
                              "radial error shrinks by 0.75 per step at dt = 1 s "
                              "(open points 4, 5 and 12).", "1/s", lo=0.0, strict_lo=True)
    target_force_max: float = spec(1.95, "Saturation of |F_T|: k_a F_T asks for less "
                                   "than V_max = 3 m/s once k_a < 1.54, within 6.5 m "
                                   "of an obstacle centre (open points 4 and 12).", "m/s",
                                   lo=0.0, strict_lo=True)
    target_feedforward: bool = spec(True, "Add the estimated target velocity "
                                    "(eq. 4 lists it as known) times k_a/2 to the "
                                    "desired velocity (ours).")
    neighbour_gain: float = spec(61.0, "Gain on F_ij (open point 4).", lo=0.0)
    neighbour_force_max: float = spec(1.0, "Saturation of the weighted neighbour term "
                                      "|k_b x gain x F_ij|, like target_force_max: a "
                                      "neighbour, or a stale report of one, asks for at "
                                      "most this speed (ours; open point 4).", "m/s",
                                      lo=0.0, strict_lo=True)
    obstacle_gain: float = spec(48.0, "Gain on F_O (open point 4).", lo=0.0)
    ring_margin: float = spec(0.0, "A ring the fleet can hold (ours; 0: off, the "
                              "paper's R_T): the controller's encirclement radius "
                              "shrinks so that ring neighbours stay (1 - margin) L apart "
                              "at most, 2 R sin(pi/n) <= (1 - margin) L, and the target "
                              "stays within each AUV's own sensing range, R <= (1 - "
                              "margin) L, but not below "
                              "1.1 (1 - task.ring_tolerance) R_T, inside the completion "
                              "band; the neighbour term then changes sign at that "
                              "ring's chord or at L / (2 sin(pi/n)), whichever is "
                              "farther (small fleets: the chord, so that the even ring "
                              "is an equilibrium).", lo=0.0, hi=0.9)
    comms_aware: bool = spec(False, "Every communication-aware extension on at its "
                             "chosen settings (ours): the values of COMMS_AWARE go under "
                             "the extension keys this scenario leaves out, and for a "
                             "HAP-IAPF fleet fleet.safety_barrier = true unless set, so "
                             "each can still be set, or turned off, by its own key "
                             "(docs/robustness.md).")
    ring_spacing_gain: float = spec(0.0, "Ring spacing by bearings (ours; 0: off): on "
                                    "the ring (within [0.5, 1.5] of its radius), an AUV "
                                    "also moves along it at gain x (gap ahead - gap "
                                    "behind) / 2 x radius, within neighbour_force_max, so "
                                    "the angular gaps to its ring neighbours even out; a "
                                    "bearing drifts less than a position between stale "
                                    "reports.", "1/s", lo=0.0)
    connectivity_gain: float = spec(0.0, "Connectivity keeping (ours; 0: off): a link "
                                    "to a believed neighbour that no other neighbour "
                                    "could relay for pulls the two together, from 0 at "
                                    "0.7 L to this speed at L, weighted by k_a / 2 so it "
                                    "fades near obstacles (the braking governor still "
                                    "has the last word).", "m/s", lo=0.0)
    rejoin_silence_s: float = spec(0.0, "Straggler rejoin (ours; 0: off): an AUV that "
                                   "has heard no neighbour for this long and holds no "
                                   "target fix younger than that steers for the "
                                   "predicted centre of the neighbours it heard last "
                                   "instead of the a-priori point or an old fix, until "
                                   "it hears one again (agents/comms_aware.py).", "s",
                                   lo=0.0)
    search_speed_mps: float = spec(0.0, "Search where the target is not (ours; 0: off): "
                                   "an AUV on its ring that holds no target fix younger "
                                   "than rejoin_silence_s (or 5 s) widens its ring at this "
                                   "speed, up to search_max_m more, until a fresh fix "
                                   "comes (agents/comms_aware.py: Search).", "m/s", lo=0.0)
    search_max_m: float = spec(20.0, "How much the search may widen the ring.", "m",
                               lo=0.0)
    rejoin_horizon_s: float = spec(20.0, "How far ahead a rejoining AUV moves its last "
                                   "neighbours' reports on at their reported "
                                   "velocities, at most.", "s", lo=0.0)


@dataclass(frozen=True)
class ApfConfig:
    attraction_gain: float = spec(0.3, "k_1 of eq. (6).", "1/s", lo=0.0, strict_lo=True)
    obstacle_gain: float = spec(40.0, "k_2 of eq. (8).", lo=0.0)
    obstacle_range_m: float = spec(8.0, "rho_0 of eq. (8).", "m", lo=0.0, strict_lo=True)
    neighbour_gain: float = spec(150.0, "Gain of the neighbour repulsion (eq. 8 "
                                 "applied to neighbours within L).", lo=0.0)


@dataclass(frozen=True)
class OapfConfig:
    attraction_gain: float = spec(0.3, "k_1 of the attractive field.", "1/s", lo=0.0,
                                  strict_lo=True)
    obstacle_gain: float = spec(0.1, "Gain of the goal-weighted repulsion "
                                "(repulsion x distance-to-target^2).", lo=0.0)
    obstacle_range_m: float = spec(8.0, "Obstacle influence range.", "m", lo=0.0,
                                   strict_lo=True)
    neighbour_gain: float = spec(150.0, "Gain of the neighbour repulsion.", lo=0.0)
    step_fractions: list[float] = spec(
        [0.25, 0.5, 0.75, 1.0], "Step-length adjustment unit: candidate speeds as "
        "fractions of V_max; the one of lowest potential is taken.")


@dataclass(frozen=True)
class ControllerConfig:
    hap_iapf: HapIapfConfig = field(default_factory=HapIapfConfig)
    apf: ApfConfig = field(default_factory=ApfConfig)
    oapf: OapfConfig = field(default_factory=OapfConfig)


# Modem presets: approximations of public modem classes. Figures marked
# "assumed" are not published with the modem; see docs/channel.md.
CHANNEL_PRESETS: dict[str, dict[str, Any]] = {
    # Newcastle nanomodem V3: 24-32 kHz, ~168 dB re 1 uPa @ 1 m, 640 bit/s raw,
    # BPSK-based keying, messages up to 64 B, > 2 km. Preamble assumed.
    "nanomodem-v3": {"carrier_khz": 28.0, "bandwidth_hz": 8000.0, "bitrate_bps": 640.0,
                     "source_level_db": 168.0, "modulation": "bpsk", "preamble_s": 0.1,
                     "frame_bytes": 64},
    # WHOI Micro-Modem, PSK: 5 kHz band, burst ~5000 bit/s, ~0.3 s probe and null
    # before the packet. Band centre, modulation order and source level assumed.
    "micromodem-psk": {"carrier_khz": 25.0, "bandwidth_hz": 5000.0, "bitrate_bps": 5000.0,
                       "source_level_db": 185.0, "modulation": "qpsk", "preamble_s": 0.3,
                       "frame_bytes": 64},
    # WHOI Micro-Modem, FH-FSK: 4 kHz band, 80 bit/s. Band centre and source
    # level assumed.
    "micromodem-fsk": {"carrier_khz": 25.0, "bandwidth_hz": 4000.0, "bitrate_bps": 80.0,
                       "source_level_db": 185.0, "modulation": "bfsk", "preamble_s": 0.3,
                       "frame_bytes": 64},
}


@dataclass(frozen=True)
class ChannelConfig:
    model: str = spec("ideal", "Channel model: 'ideal' (paper assumption 3) or "
                      "'acoustic' (delay, airtime, link budget, collisions).",
                      choices=("ideal", "acoustic"))
    preset: str = spec("", "Modem preset giving defaults for the modem keys "
                       "(explicit keys win): " + ", ".join(CHANNEL_PRESETS) + ".",
                       choices=("", *CHANNEL_PRESETS))
    range_m: float = spec(0.0, "Hard range limit; 0 means the fleet's sensing range L "
                          "for 'ideal' and none (the link budget decides) for "
                          "'acoustic'.", "m", lo=0.0)
    mac: str = spec("every_tick", "Medium access: 'every_tick' (every AUV sends at "
                    "each tick), 'tdma' (own slot in a frame of n slots), 'aloha' "
                    "(send with a probability, at a random instant of the tick).",
                    choices=("every_tick", "tdma", "aloha"))
    tdma_slot_s: float = spec(0.0, "TDMA slot length; 0 means the airtime of a full "
                              "frame plus the guard time.", "s", lo=0.0)
    tdma_guard_s: float = spec(0.1, "TDMA guard time (covers propagation delay).", "s",
                               lo=0.0)
    aloha_probability: float = spec(0.5, "ALOHA: probability of sending a tick's "
                                    "packet.", lo=0.0, hi=1.0)
    loss_probability: float = spec(0.0, "Impairment: a delivered packet is then lost "
                                   "with this probability.", lo=0.0, hi=1.0)
    extra_delay_s: float = spec(0.0, "Impairment: added to every arrival.", "s", lo=0.0)
    jitter_s: float = spec(0.0, "Impairment: uniform [0, jitter] added to every "
                           "arrival.", "s", lo=0.0)
    frame_bytes: int = spec(64, "Largest frame the modem carries.", "bytes", lo=16)
    carrier_khz: float = spec(28.0, "Carrier frequency.", "kHz", lo=0.0, strict_lo=True)
    bandwidth_hz: float = spec(8000.0, "Signal bandwidth B.", "Hz", lo=0.0, strict_lo=True)
    bitrate_bps: float = spec(640.0, "Bit rate R.", "bit/s", lo=0.0, strict_lo=True)
    source_level_db: float = spec(168.0, "Source level SL.", "dB re 1 uPa @ 1 m")
    modulation: str = spec("bpsk", "Modulation for the BER formula.",
                           choices=("bpsk", "qpsk", "bfsk"))
    preamble_s: float = spec(0.1, "Preamble before the data bits.", "s", lo=0.0)
    spreading: float = spec(1.5, "Spreading factor k (1 cylindrical, 1.5 practical, "
                            "2 spherical).", lo=1.0, hi=2.0)
    fading: str = spec("none", "Acoustic model: small-scale fading of each reception's "
                       "received power, 'none' or 'rayleigh' (a power gain drawn from "
                       "Exp(1) per packet and receiver: flat, block fading).",
                       choices=("none", "rayleigh"))
    shadowing_std_db: float = spec(0.0, "Acoustic model: log-normal shadowing, a "
                                   "N(0, sigma) dB offset of each reception's "
                                   "received level.", "dB", lo=0.0)
    shipping: float = spec(0.5, "Shipping activity s of the noise model.", lo=0.0, hi=1.0)
    wind_mps: float = spec(5.0, "Wind speed of the noise model.", "m/s", lo=0.0)
    sound_speed_mps: float = spec(1500.0, "Sound speed; 0 means Mackenzie (1981) from "
                                  "temperature, salinity and depth.", "m/s", lo=0.0)
    temperature_c: float = spec(10.0, "Water temperature (Mackenzie).", "degC",
                                lo=-2.0, hi=30.0)
    salinity_ppt: float = spec(35.0, "Salinity (Mackenzie).", "ppt", lo=25.0, hi=40.0)
    depth_m: float = spec(20.0, "Depth (Mackenzie).", "m", lo=0.0, hi=8000.0)


@dataclass(frozen=True)
class MetricsConfig:
    path_window: list[int] = spec([20, 40], "Steps [first, last], both included, "
                                  "whose moves path_length_m adds up (paper Tables 2-3: "
                                  "[20, 40] is 21 moves).", "steps")


FAULT_KINDS = ("kill", "pause", "cut")


@dataclass(frozen=True)
class FaultConfig:
    kind: str = spec("kill", "What happens: 'kill' (the node's process is killed; "
                     "in-process, the agent is lost), 'pause' (the process is stopped "
                     "for duration_s, then continued), 'cut' (the link ``device`` of "
                     "network namespace ``netns`` is down for duration_s). The "
                     "launcher carries faults out; in-process only 'kill' of an agent "
                     "has a meaning.", choices=FAULT_KINDS)
    node: str = spec("", "kill, pause: the node, 'agent N', 'channel', 'recorder' or "
                     "'world'.")
    at_tick: int = spec(0, "The tick at which the fault begins (the launcher acts as "
                        "soon as the world reaches it).", "ticks", lo=0)
    duration_s: float = spec(0.0, "pause, cut: how long it lasts (wall clock).", "s",
                             lo=0.0)
    netns: str = spec("", "cut: the network namespace whose link goes down (one "
                      "that the deployment test made: ip netns).")
    device: str = spec("eth0", "cut: the link inside netns.")

    def agent(self) -> int | None:
        """The agent id of ``node`` ('agent N'), None for another node."""
        role, _, index = self.node.partition(" ")
        return int(index) if role == "agent" and index.isdigit() else None


@dataclass(frozen=True)
class Scenario:
    run: RunConfig = field(default_factory=RunConfig)
    fleet: FleetConfig = field(default_factory=FleetConfig)
    target: TargetConfig = field(default_factory=TargetConfig)
    obstacles: list[ObstacleConfig] = field(default_factory=list)
    world: WorldConfig = field(default_factory=WorldConfig)
    task: TaskConfig = field(default_factory=TaskConfig)
    estimation: EstimationConfig = field(default_factory=EstimationConfig)
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    channel: ChannelConfig = field(default_factory=ChannelConfig)
    metrics: MetricsConfig = field(default_factory=MetricsConfig)
    faults: list[FaultConfig] = field(default_factory=list)
    source: str = field(default="<defaults>", compare=False)
    # The TOML-shaped values it was built from (file and overrides, before
    # presets and derived values): ``replace`` starts again from them.
    raw: dict = field(default_factory=dict, compare=False, repr=False)
    # A realised world (scenarios/generate.py): the [world.generate] table it
    # was drawn by, and how many of ``obstacles`` were drawn; empty otherwise.
    drawn: dict = field(default_factory=dict, compare=False, repr=False)

    def replace(self, changes: Mapping[str, Any] | Sequence[str]) -> Scenario:
        """A new, validated scenario with these values changed: dotted keys and
        typed values, ``{"channel.loss_probability": 0.3}`` (or ``KEY=VALUE``
        strings, as ``--set`` takes them). A bad key or value raises
        ScenarioError naming it."""
        return from_dict(self.raw, self.source, changes)

    @property
    def comm_range_m(self) -> float:
        """The channel's hard range limit (inf: none)."""
        if self.channel.range_m > 0:
            return self.channel.range_m
        return self.fleet.sensing_range_m if self.channel.model == "ideal" else math.inf


# Fields of Scenario that are not scenario keys.
_META = ("source", "raw", "drawn")
# TOML spelling of sections whose Python name differs.
_TOML_NAMES = {"hap_iapf": "hap-iapf"}
_PY_NAMES = {v: k for k, v in _TOML_NAMES.items()}


def _fail(source: str, key: str, msg: str) -> ScenarioError:
    return ScenarioError(f"{source}: {key}: {msg}")


def _check_scalar(source: str, key: str, value: Any, typ: Any, meta: dict) -> Any:
    if typ is bool:
        if not isinstance(value, bool):
            raise _fail(source, key, f"expected true or false, got {value!r}")
        return value
    if typ is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise _fail(source, key, f"expected an integer, got {value!r}")
    elif typ is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise _fail(source, key, f"expected a number, got {value!r}")
        value = float(value)
        if not math.isfinite(value):
            raise _fail(source, key, f"expected a finite number, got {value!r}")
    elif typ is str:
        if not isinstance(value, str):
            raise _fail(source, key, f"expected a string, got {value!r}")
        choices = meta.get("choices")
        if choices and value not in choices:
            near = difflib.get_close_matches(value, choices, n=1)
            hint = f" (did you mean {near[0]!r}?)" if near else ""
            raise _fail(source, key, f"{value!r} is not one of {', '.join(choices)}{hint}")
        return value
    lo, hi = meta.get("lo"), meta.get("hi")
    if lo is not None and (value < lo or (meta.get("strict_lo") and value == lo)):
        rel = "greater than" if meta.get("strict_lo") else "at least"
        raise _fail(source, key, f"must be {rel} {lo:g}, got {value!r}")
    if hi is not None and value > hi:
        raise _fail(source, key, f"must be at most {hi:g}, got {value!r}")
    return value


def _check_value(source: str, key: str, value: Any, typ: Any, meta: dict) -> Any:
    origin = getattr(typ, "__origin__", None)
    if origin is list:
        (inner,) = typ.__args__
        if not isinstance(value, list):
            raise _fail(source, key, f"expected a list, got {value!r}")
        return [_check_value(source, f"{key}[{i}]", v, inner, meta)
                for i, v in enumerate(value)]
    if dataclasses.is_dataclass(typ):
        return _build(source, key, value, typ)
    return _check_scalar(source, key, value, typ, meta)


def _build(source: str, prefix: str, table: Any, cls: Any) -> Any:
    if not isinstance(table, dict):
        raise _fail(source, prefix, f"expected a table, got {table!r}")
    fields = {f.name: f for f in dataclasses.fields(cls) if f.name not in _META}
    hints = _type_hints(cls)
    kwargs: dict[str, Any] = {}
    for raw_key, value in table.items():
        name = _PY_NAMES.get(raw_key, raw_key)
        key = f"{prefix}.{raw_key}" if prefix else raw_key
        if name not in fields or raw_key in _TOML_NAMES:
            valid = [_TOML_NAMES.get(n, n) for n in fields]
            near = difflib.get_close_matches(raw_key, valid, n=1, cutoff=0.5)
            hint = f" (did you mean {near[0]!r}?)" if near else ""
            raise _fail(source, key, f"unknown key{hint}")
        kwargs[name] = _check_value(source, key, value, hints[name],
                                    dict(fields[name].metadata))
    return cls(**kwargs)


_HINTS: dict[Any, dict[str, Any]] = {}


def _type_hints(cls: Any) -> dict[str, Any]:
    if cls not in _HINTS:
        import typing
        _HINTS[cls] = typing.get_type_hints(cls)
    return _HINTS[cls]


def _vec(source: str, key: str, value: list[float], n: int = 2) -> None:
    if len(value) != n:
        raise _fail(source, key, f"expected {n} numbers, got {value!r}")


def _validate(sc: Scenario) -> None:
    """Cross-field checks that single-key limits cannot express."""
    src = sc.source
    f, t = sc.fleet, sc.target
    _vec(src, "fleet.start_center_m", f.start_center_m)
    _vec(src, "target.start_m", t.start_m)
    if f.min_speed_mps > f.max_speed_mps:
        raise _fail(src, "fleet.min_speed_mps",
                    f"V_min {f.min_speed_mps:g} exceeds fleet.max_speed_mps {f.max_speed_mps:g}")
    _vec(src, "target.cruise_velocity_mps", t.cruise_velocity_mps)
    if f.start_positions_m:
        if len(f.start_positions_m) != f.count:
            raise _fail(src, "fleet.start_positions_m",
                        f"{len(f.start_positions_m)} positions for fleet.count = {f.count}")
        for i, p in enumerate(f.start_positions_m):
            _vec(src, f"fleet.start_positions_m[{i}]", p)
    for i, ob in enumerate(sc.obstacles):
        _vec(src, f"obstacles[{i}].center_m", ob.center_m)
        _vec(src, f"obstacles[{i}].velocity_mps", ob.velocity_mps)
    w = sc.metrics.path_window
    if len(w) != 2 or not 0 <= w[0] <= w[1]:
        raise _fail(src, "metrics.path_window", f"expected [first, last] with "
                    f"0 <= first <= last, got {w!r}")
    if len(sc.controller.oapf.step_fractions) == 0 or any(
            not 0 < s <= 1 for s in sc.controller.oapf.step_fractions):
        raise _fail(src, "controller.oapf.step_fractions",
                    f"expected fractions in (0, 1], got {sc.controller.oapf.step_fractions!r}")
    ch = sc.channel
    if not F_MIN_KHZ <= ch.carrier_khz <= F_MAX_KHZ:
        raise _fail(src, "channel.carrier_khz",
                    f"{ch.carrier_khz:g} kHz is outside the range of the absorption and "
                    f"noise formulas ({F_MIN_KHZ:g}-{F_MAX_KHZ:g} kHz)")
    if ch.mac == "tdma" and ch.tdma_slot_s > 0:
        need = frame_airtime_s(ch)
        if ch.tdma_slot_s < need:
            raise _fail(src, "channel.tdma_slot_s",
                        f"{ch.tdma_slot_s:g} s is shorter than the airtime of a "
                        f"{ch.frame_bytes}-byte frame ({need:.3f} s)")
    if ch.mac == "tdma" and ch.tdma_slot_s == 0 and ch.model == "ideal" and \
            ch.tdma_guard_s == 0:
        raise _fail(src, "channel.tdma_guard_s", "a zero slot: set tdma_slot_s or a guard")
    for i, fault in enumerate(sc.faults):
        _check_fault(src, f"faults[{i}]", fault, f.count)
    _check_generate(sc)
    if f.safety_barrier:  # its sonar tells a hull from an obstacle by size alone
        rb = f.body_radius_m
        for i, ob in enumerate(sc.obstacles):
            if ob.radius_m <= rb:
                raise _fail(src, f"obstacles[{i}].radius_m",
                            f"{ob.radius_m:g} m is no larger than a hull ({rb:g} m): the "
                            "safety layer (fleet.safety_barrier) would take it for a peer "
                            "that gives way")
        g = sc.world.generate
        if g.active and g.radius_m[0] <= rb:
            raise _fail(src, "world.generate.radius_m",
                        f"{g.radius_m!r}: radii no larger than a hull ({rb:g} m) would be "
                        "taken for peers that give way by the safety layer "
                        "(fleet.safety_barrier)")
    # A start inside an obstacle is a scenario error, not a collision to record.
    starts = start_positions(f, rng=None)
    for i, ob in enumerate(sc.obstacles):
        for j, p in enumerate(starts):
            d = math.dist(p, ob.center_m)
            if d <= ob.radius_m + f.start_jitter_m * math.sqrt(2):
                raise _fail(src, f"obstacles[{i}].center_m",
                            f"{ob.center_m!r} (radius {ob.radius_m:g} m) covers the start "
                            f"of AUV {j} at [{p[0]:g}, {p[1]:g}]")


def _check_generate(sc: Scenario) -> None:
    """A generator that can draw what it is asked to, and never on a start."""
    from auvhunt.scenarios.generate import capacity

    src, g = sc.source, sc.world.generate
    key = "world.generate"
    for name, lo in (("radius_m", 0.0), ("speed_mps", 0.0)):
        v = getattr(g, name)
        if len(v) != 2 or not lo <= v[0] <= v[1] or (name == "radius_m" and v[0] <= 0):
            raise _fail(src, f"{key}.{name}", f"expected [min, max] with "
                        f"{'0 < min' if name == 'radius_m' else '0 <= min'} <= max, got {v!r}")
    if not g.active:
        return
    need = sc.world.safety_distance_m + sc.fleet.start_jitter_m * math.sqrt(2)
    if g.clearance_m < need:
        raise _fail(src, f"{key}.clearance_m",
                    f"{g.clearance_m:g} m lets an obstacle be drawn on the start grid: it "
                    f"must be at least world.safety_distance_m plus the start jitter "
                    f"({need:.2f} m)")
    for where, count, most in capacity(sc):
        if count > most:
            raise _fail(src, f"{key}.obstacles",
                        f"{count} obstacles of radius up to {g.radius_m[1]:g} m "
                        f"{g.min_gap_m:g} m apart cannot fit in the {where}: at most "
                        f"{most} (fewer obstacles, smaller radii, a smaller min_gap_m, or a "
                        "wider approach_width_m / area_margin_m)")


def _check_fault(src: str, key: str, fault: FaultConfig, count: int) -> None:
    if fault.kind in ("kill", "pause"):
        agent = fault.agent()
        if fault.node not in ("channel", "recorder", "world") and (
                agent is None or agent >= count):
            raise _fail(src, f"{key}.node", f"{fault.node!r} is not a node: give "
                        f"'agent N' (N from 0 to {count - 1}), 'channel', 'recorder' or "
                        "'world'")
    elif fault.node:
        raise _fail(src, f"{key}.node", "a cut takes netns and device, not a node")
    if fault.kind == "cut" and not fault.netns:
        raise _fail(src, f"{key}.netns", "a cut needs the network namespace whose "
                    "link goes down")
    if fault.kind in ("pause", "cut") and fault.duration_s <= 0:
        raise _fail(src, f"{key}.duration_s", f"a {fault.kind} needs a duration above 0 s, "
                    f"got {fault.duration_s:g}")
    if fault.kind == "kill" and fault.duration_s:
        raise _fail(src, f"{key}.duration_s", "a kill lasts for good: leave it out")


def parse_override(text: str) -> tuple[list[str], Any]:
    """Parse ``KEY=VALUE`` with a TOML value (bare words are strings)."""
    if "=" not in text:
        raise ScenarioError(f"--set {text}: expected KEY=VALUE")
    key, raw = text.split("=", 1)
    key = key.strip()
    if not key:
        raise ScenarioError(f"--set {text}: empty key")
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw.strip()
    return key.split("."), value


def _apply(data: dict, path: list[str], value: Any, what: str) -> None:
    node = data
    for part in path[:-1]:
        node = node.setdefault(part, {})
        if not isinstance(node, dict):
            raise ScenarioError(f"{what}: {part} is not a table")
    old = node.get(path[-1])
    if isinstance(value, Mapping) and isinstance(old, dict):  # a table merges key by key
        for k, v in value.items():
            _apply(old, [str(k)], v, what)
    else:
        node[path[-1]] = _deepcopy(value)


Overrides = Mapping[str, Any] | Sequence[str]


def _changes(overrides: Overrides) -> list[tuple[list[str], Any, str]]:
    """(key path, value, how to name it in an error) of each override."""
    if isinstance(overrides, Mapping):
        out = []
        for key, value in overrides.items():
            if not isinstance(key, str) or not key.strip() or "" in key.split("."):
                raise ScenarioError(f"override {key!r}: expected a dotted key such as "
                                    "'fleet.count'")
            out.append((key.strip().split("."), value, f"override {key}"))
        return out
    if isinstance(overrides, str):
        raise ScenarioError(f"overrides {overrides!r}: expected a dict of dotted keys "
                            "or a list of KEY=VALUE strings")
    return [(*parse_override(text), f"--set {text}") for text in overrides]


def from_dict(data: dict, source: str = "<dict>", overrides: Overrides = ()) -> Scenario:
    """Build and validate a scenario from a TOML-shaped dict plus overrides
    (dotted keys and typed values, or ``KEY=VALUE`` strings)."""
    data = _deepcopy(data)
    for path, value, what in _changes(overrides):
        _apply(data, path, value, what)
    raw = _deepcopy(data)
    _apply_preset(data, source)
    _apply_comms_aware(data)
    sc = _build(source, "", data, Scenario)
    sc = dataclasses.replace(sc, source=source, raw=raw)
    _validate(sc)
    return _resolve_slot(sc)


# The communication-aware extensions' settings (controller.hap-iapf.comms_aware),
# chosen on seeds 0-99 (the rejoin on the paper's static world at 50 % loss with
# Kalman tracks, the ring spacing on acoustic_static, the search speed, 0.25
# against 0.5 m/s, on the paper worlds at 60 % loss, acoustic_static and the
# three families) and checked on other seeds (1000-1199 for the search) and on
# the dynamic world (docs/robustness.md).
COMMS_AWARE: dict[str, Any] = {"ring_margin": 0.1, "ring_spacing_gain": 0.1,
                               "rejoin_silence_s": 5.0, "search_speed_mps": 0.25}


# ... and the fleet keys it sets when left out, for a HAP-IAPF fleet only (the
# baselines keep their own method under a comms_aware axis).
COMMS_AWARE_FLEET: dict[str, Any] = {"safety_barrier": True}


def _apply_comms_aware(data: dict) -> None:
    """Put COMMS_AWARE under the extension keys left out, when asked for."""
    hap = data.get("controller", {})
    hap = hap.get("hap-iapf") if isinstance(hap, dict) else None
    if isinstance(hap, dict) and hap.get("comms_aware") is True:
        for k, v in COMMS_AWARE.items():
            hap.setdefault(k, v)
        fleet = data.setdefault("fleet", {})
        if isinstance(fleet, dict) and fleet.get("controller", "hap-iapf") == "hap-iapf":
            for k, v in COMMS_AWARE_FLEET.items():
                fleet.setdefault(k, v)


def _apply_preset(data: dict, source: str) -> None:
    """Put a channel preset's values under the keys the file leaves out."""
    ch = data.get("channel")
    if not isinstance(ch, dict) or not ch.get("preset"):
        return
    name = ch["preset"]
    if not isinstance(name, str) or name not in CHANNEL_PRESETS:
        near = difflib.get_close_matches(str(name), list(CHANNEL_PRESETS), n=1)
        hint = f" (did you mean {near[0]!r}?)" if near else ""
        raise _fail(source, "channel.preset",
                    f"{name!r} is not one of {', '.join(CHANNEL_PRESETS)}{hint}")
    data["channel"] = {**CHANNEL_PRESETS[name], **ch}


def frame_airtime_s(ch: ChannelConfig) -> float:
    """Airtime of a full frame; zero on the ideal channel."""
    if ch.model == "ideal":
        return 0.0
    return ch.preamble_s + 8 * ch.frame_bytes / ch.bitrate_bps


def _resolve_slot(sc: Scenario) -> Scenario:
    ch = sc.channel
    if ch.mac != "tdma" or ch.tdma_slot_s > 0:
        return sc
    slot = frame_airtime_s(ch) + ch.tdma_guard_s
    return dataclasses.replace(sc, channel=dataclasses.replace(ch, tdma_slot_s=slot))


def load(path: str | Path, overrides: Overrides = ()) -> Scenario:
    """Read and validate a scenario file, with overrides (dotted keys and
    typed values, ``{"fleet.count": 12}``, or ``KEY=VALUE`` strings); every
    failure is a ScenarioError that names the file, the key and the value."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ScenarioError(f"{p}: file not found") from None
    except OSError as exc:
        raise ScenarioError(f"{p}: cannot read: {exc.strerror}") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{p}: not valid TOML: {exc}") from None
    return from_dict(data, str(p), overrides)


def digest(sc: Scenario) -> str:
    """A short digest of every value of a scenario (file, overrides and seed
    together; not the file's path): equal for equal scenarios, on any host."""
    import hashlib

    import msgpack

    return hashlib.sha256(msgpack.packb(to_dict(sc))).hexdigest()[:16]


def to_dict(sc: Scenario) -> dict:
    """The scenario as a TOML-shaped dict (round-trips through from_dict)."""
    def conv(obj: Any) -> Any:
        if dataclasses.is_dataclass(obj):
            return {_TOML_NAMES.get(f.name, f.name): conv(getattr(obj, f.name))
                    for f in dataclasses.fields(obj) if f.name not in _META}
        if isinstance(obj, list):
            return [conv(v) for v in obj]
        return obj
    return conv(sc)


def _deepcopy(obj: Any) -> Any:
    if isinstance(obj, Mapping):
        return {k: _deepcopy(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_deepcopy(v) for v in obj]
    return obj


def describe() -> list[tuple[str, str, str, str]]:
    """(key, unit, default, doc) for every key, for docs/scenarios.md."""
    rows: list[tuple[str, str, str, str]] = []

    def walk(cls: Any, prefix: str) -> None:
        hints = _type_hints(cls)
        for f in dataclasses.fields(cls):
            if f.name in _META:
                continue
            key = prefix + _TOML_NAMES.get(f.name, f.name)
            typ = hints[f.name]
            if dataclasses.is_dataclass(typ):
                walk(typ, key + ".")
            elif getattr(typ, "__origin__", None) is list and dataclasses.is_dataclass(
                    typ.__args__[0]):
                walk(typ.__args__[0], f"{key}[].")
            else:
                default = (f.default_factory() if f.default_factory is not dataclasses.MISSING
                           else f.default)
                rows.append((key, f.metadata.get("unit", "-"),
                             _fmt_default(default), f.metadata.get("doc", "")))
    walk(Scenario, "")
    return rows


def _fmt_default(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return f'"{v}"'
    return repr(v)


def keys_markdown() -> str:
    """The table of every key for docs/scenarios.md (``auvhunt keys``)."""
    lines = ["| key | unit | default | meaning |", "|---|---|---|---|"]
    for key, unit, default, doc in describe():
        lines.append(f"| `{key}` | {unit} | `{default}` | {doc} |")
    return "\n".join(lines)
