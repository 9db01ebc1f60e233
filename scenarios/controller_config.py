"""The controllers' keys: ``[controller.hap-iapf]``, ``[controller.apf]``,
``[controller.oapf]``."""

from __future__ import annotations

from dataclasses import dataclass, field

from auvhunt.scenarios.fields import PluginTables, plugin_tables, spec

# The paper's methods (plugins add to what fleet.controller may name:
# scenarios/registry.py).
CONTROLLERS = ("hap-iapf", "apf", "oapf")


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
    ring_spacing_sonar: bool = spec(False, "Ring spacing by sonar (ours): the ring "
                                    "spacing reads the bearings of the hull-sized bodies "
                                    "the AUV's own sonar senses (world.contact_range_m; "
                                    "they are sensed only with fleet.safety_barrier) "
                                    "instead of its believed neighbours, whenever it "
                                    "senses one: fresh each tick, with no packet.")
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
    sweep_spacing_m: float = spec(0.0, "Line-abreast sweep (ours; 0: off): until an AUV "
                                  "holds a target fix, it keeps a lane parallel to the "
                                  "line from the start grid's centre to the a-priori "
                                  "target point, lanes this far apart (keep it below the "
                                  "range the AUVs hear each other at), instead of "
                                  "steering for the point itself (agents/comms_aware.py: "
                                  "Sweep).", "m", lo=0.0)
    sweep_speed_mps: float = spec(2.4, "How fast the sweep's line advances at least "
                                  "(faster when every AUV a sweeping AUV believes in is "
                                  "ahead); below fleet.max_speed_mps, so that an AUV an "
                                  "obstacle held back can catch up.", "m/s", lo=0.0,
                                  strict_lo=True)
    sweep_beyond_m: float = spec(30.0, "How far past the a-priori point a sweeping AUV "
                                 "goes before it rings the point.", "m", lo=0.0)
    sweep_regroup: bool = spec(False, "Regroup (ours): a sweeping AUV without a fix "
                               "that has heard nobody for rejoin_silence_s (or 5 s) "
                               "keeps the line's centre instead of its lane (or the "
                               "rejoin point the same silence gives): the "
                               "neighbours it lost have most likely turned for a target "
                               "one of them found, and the ring they close is nearer the "
                               "line's middle than its end (agents/comms_aware.py: Sweep).")
    sweep_relay_s: float = spec(0.0, "Relay hold (ours; 0: off): an AUV of the sweep "
                                "whose fix came relayed (it does not sense the target "
                                "at that tick) keeps its lane, on each tick within this "
                                "long after its first fix came, "
                                "while a neighbour whose latest packet, sent "
                                "within the last 3 s, carried no fix is nearer to it than "
                                "to any other neighbour it believes in, so that neighbour "
                                "hears the fix before it is left behind "
                                "(agents/comms_aware.py: Relay).", "s", lo=0.0)
    fix_horizon_s: float = spec(0.0, "Fix horizon (ours; 0: off, the paper's "
                                "prediction): a target fix, sensed or relayed, is moved "
                                "on at its velocity for at most this long after it was "
                                "taken; an older one is believed where that put it (a "
                                "target that turned or stopped is not where the old "
                                "velocity runs on to).", "s", lo=0.0)
    rejoin_keeps_fix: bool = spec(False, "Fix before rejoin (ours): a silent AUV "
                                  "whose target fix was taken no more than "
                                  "rejoin_silence_s before the newest report it heard "
                                  "keeps to that fix instead of the rejoin point: the "
                                  "neighbours it heard last knew the target as well and "
                                  "went for it, not on along their old velocities "
                                  "(agents/comms_aware.py: Rejoin).")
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
class ControllerConfig(PluginTables):
    plugin_kind = "controller"
    hap_iapf: HapIapfConfig = field(default_factory=HapIapfConfig)
    apf: ApfConfig = field(default_factory=ApfConfig)
    oapf: OapfConfig = field(default_factory=OapfConfig)
    plugins: dict[str, object] = plugin_tables()
