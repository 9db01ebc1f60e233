"""The scenario's typed schema: a frozen dataclass per TOML table, every key
declared once with its type, unit, default and limits (``spec``).

The controller and channel tables live in ``controller_config`` and
``channel_config``; ``Scenario`` holds them all.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from auvhunt.scenarios.channel_config import ChannelConfig
from auvhunt.scenarios.controller_config import ControllerConfig
from auvhunt.scenarios.fields import PluginTables, plugin_tables, spec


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
    count: int = spec(8, "Number of hunter AUVs n.", lo=1, hi=1024)
    controller: str = spec("hap-iapf", "Controller of every AUV: 'hap-iapf', 'apf', "
                           "'oapf', or a plugin's name (docs/plugins.md).",
                           plugin="controller")
    estimator: str = spec("dead-reckoning", "Neighbour and target estimator: 'last' "
                          "(last report as is), 'dead-reckoning' (moved on at its "
                          "reported velocity), 'kalman' (filterpy tracks), or a "
                          "plugin's name (docs/plugins.md).", plugin="estimator")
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
class EstimationConfig(PluginTables):
    plugin_kind = "estimator"
    neighbour_accel_std_mps2: float = spec(0.75, "Kalman process noise of neighbour "
                                           "tracks (white acceleration).", "m/s^2",
                                           lo=0.0, strict_lo=True)
    target_accel_std_mps2: float = spec(0.75, "Kalman process noise of the target "
                                        "track.", "m/s^2", lo=0.0, strict_lo=True)
    prior_position_std_m: float = spec(10.0, "Standard deviation of the a-priori "
                                       "target position (the track's start).", "m",
                                       lo=0.0, strict_lo=True)
    plugins: dict[str, object] = plugin_tables()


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
class MetricsConfig:
    path_window: list[int] = spec([20, 40], "Steps [first, last], both included, "
                                  "whose moves path_length_m adds up (paper Tables 2-3: "
                                  "[20, 40] is 21 moves; a run that ends before the "
                                  "window's last move has none: empty, not a part of "
                                  "the window).", "steps")


FAULT_KINDS = ("kill", "pause", "cut", "delay", "loss", "partition")
# The kinds the fleet applies itself, in every node's bus (no netem, no root).
NETWORK_FAULTS = ("delay", "loss", "partition")


@dataclass(frozen=True)
class FaultConfig:
    kind: str = spec("kill", "What happens: 'kill' (the node's process is killed; "
                     "in-process, the agent is lost), 'pause' (the process is stopped "
                     "for duration_s, then continued), 'cut' (the link ``device`` of "
                     "network namespace ``netns`` is down for duration_s), and, applied "
                     "by the fleet itself with no netem or root, 'delay' (every message "
                     "node sends is held delay_ms by its receivers), 'loss' (each is "
                     "dropped with probability) and 'partition' (nodes and the rest "
                     "hear nothing of each other), each for duration_s. The launcher "
                     "carries out kills, pauses and cuts, the world starts the network "
                     "faults; in-process only 'kill' of an agent has a meaning.",
                     choices=FAULT_KINDS)
    node: str = spec("", "kill, pause, delay, loss: the node, 'agent N', 'channel', "
                     "'recorder' or 'world'.")
    nodes: list[str] = spec([], "partition: the nodes on one side ('agent 4', ...); "
                            "the others are on the other.")
    delay_ms: float = spec(0.0, "delay: how long each message is held.", "ms", lo=0.0)
    probability: float = spec(0.0, "loss: the share of messages dropped, drawn per "
                              "message and receiver.", lo=0.0, hi=1.0)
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
    # The overrides in ``raw``: dotted key -> how an error names the one that
    # set it (``--set fleet.count=8``); ``replace`` keeps naming them.
    changed: dict = field(default_factory=dict, compare=False, repr=False)

    def replace(self, changes: Mapping[str, Any] | Sequence[str],
                said: Mapping[str, str] | None = None) -> Scenario:
        """A new, validated scenario with these values changed: dotted keys and
        typed values, ``{"channel.loss_probability": 0.3}`` (or ``KEY=VALUE``
        strings, as ``--set`` takes them). A bad key or value raises
        ScenarioError naming it: as an override, or as ``said`` names that
        key's change (``{"run.seed": "--seed -3"}``)."""
        from auvhunt.scenarios.loader import from_dict

        return from_dict(self.raw, self.source, changes, said, self.changed)

    @property
    def comm_range_m(self) -> float:
        """The channel's hard range limit (inf: none)."""
        if self.channel.range_m > 0:
            return self.channel.range_m
        return self.fleet.sensing_range_m if self.channel.model == "ideal" else math.inf


# Fields of Scenario that are not scenario keys.
_META = ("source", "raw", "drawn", "changed", "plugins")
# TOML spelling of sections whose Python name differs.
_TOML_NAMES = {"hap_iapf": "hap-iapf"}
_PY_NAMES = {v: k for k, v in _TOML_NAMES.items()}
