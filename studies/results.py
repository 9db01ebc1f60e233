"""What studies compute, as types: an episode's metrics (``metrics.json``,
``Episode.metrics``), what a launched run adds, and the summaries of many
runs (``summary.json``, ``sweep.json``).

Each is a ``TypedDict``: its natural form is the JSON object it is written
as, and the API hands it out as that dict (``ep.metrics["channel"]
["delivered"]``); the keys are the files' keys, in their order. A run's row
of ``runs.csv`` is these metrics flattened (``metrics.flat_metrics``).
"""

# Annotations evaluated at class creation (no __future__ import): a TypedDict
# then knows its Required and NotRequired keys at run time too.
from typing import NotRequired, TypedDict

from auvhunt.messages import Event, Spread, Value
from auvhunt.world.task import FormationValues


class SafetyMetrics(TypedDict):
    """Contacts that began (``world.safety.SafetyWatch``): collisions and
    safety-distance breaches, the first tick of each (None: none), and the
    collisions hull on hull and hull on obstacle."""

    collisions: int
    first_collision_tick: int | None
    breaches: int
    first_safety_breach_tick: int | None
    hull_contacts: int
    obstacle_contacts: int


class ChannelCounts(TypedDict):
    """Packets on the air, packets the MAC dropped, and the fate of every
    (packet, receiver) pair by outcome (``messages.OUTCOMES``)."""

    sent: int
    mac_dropped: int
    delivered: int
    lost_range: int
    lost_snr: int
    lost_collision: int
    lost_half_duplex: int
    lost_impairment: int


def no_packets() -> ChannelCounts:
    """Every count 0."""
    return {"sent": 0, "mac_dropped": 0, "delivered": 0, "lost_range": 0, "lost_snr": 0,
            "lost_collision": 0, "lost_half_duplex": 0, "lost_impairment": 0}


class Latency(TypedDict):
    """Delivery latency, s (None: nothing delivered)."""

    mean: float | None
    max: float | None


class ChannelMetrics(ChannelCounts):
    latency_s: Latency


class EstimationMetrics(TypedDict):
    """RMS errors (m) of what the controllers used against the truth (None:
    nothing to score); the target's also before and after the fleet's first
    detection."""

    neighbour_rmse_m: float | None
    target_rmse_m: float | None
    target_rmse_before_detection_m: float | None
    target_rmse_after_detection_m: float | None


class AgeMetrics(TypedDict):
    """Age of the target fix the AUVs hold (s), and the share of (tick, AUV)
    with none."""

    mean: float | None
    max: float | None
    no_fix_share: float


class ConnectivityMetrics(TypedDict):
    """The communication graph's algebraic connectivity over the run, and
    the share of ticks it was connected."""

    mean: float
    min: float
    connected_share: float


class WeakCommMetrics(TypedDict):
    """Age of the target fix, the communication graph's connectivity, and
    the stragglers at the end (docs/robustness.md)."""

    target_aoi_s: AgeMetrics
    connectivity: ConnectivityMetrics
    stragglers: int                 # AUVs out of everyone's range at the end


class EpisodeMetrics(TypedDict):
    """One episode's metrics, computed from its record alone (``metrics.json``)."""

    scenario: str
    controller: str
    estimator: str
    seed: int
    steps: int
    completed: bool
    completed_safely: bool          # captured, no collision, no safety breach
    completion_step: int | None
    centroid_step: int | None       # the paper's 1 m test alone
    min_obstacle_distance_m: float | None
    path_length_m: float | None     # over the paper's window of steps (None: run too short)
    path_to_completion_m: float | None  # None: not completed
    heading_deflections: float
    compute_time_s: float           # CPU time in the AUVs' decision code
    formation: FormationValues | None  # at the end (None: no AUV left)
    live_auvs: int
    first_detection_tick: int | None
    safety: SafetyMetrics
    channel: ChannelMetrics
    estimation: EstimationMetrics
    target_aoi_s: AgeMetrics
    connectivity: ConnectivityMetrics
    stragglers: int                 # AUVs out of everyone's range at the end
    events: list[Event]
    # what the scenario changes from its file (--set; the seed and controller
    # apart), as the run's figure names them: in metrics.json of run and launch
    overrides: NotRequired[dict[str, str]]


class HostMetrics(TypedDict):
    """One host's part of a launched run: its nodes, when their commands
    reached the world (the worst mean and max, ms), the stalls that waited
    for them and their wall time (s)."""

    nodes: list[str]
    arrival_mean_ms: float | None
    arrival_max_ms: float | None
    stalls: int
    stalled_s: float


class NetworkMetrics(TypedDict):
    """The world's telemetry of a launched run, with a summary per host."""

    stalls: list[Event]
    liveliness: list[Event]
    tick_ms: Spread | None
    command_arrival_ms: dict[str, Spread]
    by_host: dict[str, HostMetrics]


class RefusedCounts(TypedDict):
    """What a launched run's nodes refused, as its metrics count it."""

    duplicate_commands: int         # a second command of a tick
    duplicates: dict[str, int]      # a second message of a key and tick, by node
    malformed_dropped: dict[str, int]  # by node
    foreign_ctl: int                # a 'ctl' the world did not send
    impostor_commands: int          # a command not signed by the admitted agent
    impostors_by_agent: dict[str, int]  # of them, by the agent they claimed to be
    duplicate_identities: list[str]  # nodes with a second peer
    refused_sessions: int           # TLS handshakes Zenoh refused (this host's node logs)
    zenoh_refusal: str              # the earliest, as Zenoh logged it ('' if none)


class SecurityMetrics(TypedDict):
    """What the nodes refused that the fleet's own nodes never send;
    ``events`` is their sum."""

    duplicate_commands: int
    duplicate_messages: int
    malformed: int
    foreign_ctl: int
    impostor_commands: int
    impostors_by_agent: dict[str, int]  # "agent 3" -> its forged commands (none: absent)
    duplicate_identities: list[str]
    refused_sessions: int
    zenoh_refusal: str
    events: int


class FleetMetrics(EpisodeMetrics):
    """A launched run's metrics: an episode's, then what only a distributed
    run has (``metrics.fleet_metrics``)."""

    runtime: str
    nodes: dict[str, int]
    malformed_dropped: dict[str, int]
    clock: str
    late_commands: int
    stale_commands: int
    auvs_lost: int                  # agents lost (their node vanished), once each time
    auvs_regained: int              # of them, re-admitted (fleet/rejoin.py)
    duplicate_commands: int
    duplicates: dict[str, int]
    foreign_ctl: int
    network: NetworkMetrics
    security: SecurityMetrics
    faults: list[Event]
    # a part of a fleet over machines: the scripted faults another part's
    # launcher carried out (in that part's faults.json), not in ``faults``
    faults_elsewhere: NotRequired[list[str]]
    partial: NotRequired[bool]      # cut short: the metrics of the record so far


class Stats(TypedDict):
    """Mean, median and normal 95 % interval of the mean of some runs' values."""

    n: int
    mean: float | None
    median: float | None
    ci95: list[float] | None


class ObstacleSummary(TypedDict):
    min: float | None
    mean: float | None


class ComputeSummary(TypedDict):
    total: float
    mean: float


class FormationSummary(TypedDict):
    max_gap_deg_max: float | None
    radius_std_m_max: float | None


class ChannelSummary(ChannelCounts):
    """The runs' channel counts summed; latency the mean of the runs' means
    and the max of their maxes; the delivered share of the pairs."""

    latency_s: Latency
    delivery_ratio: float | None


class EstimationSummary(TypedDict):
    neighbour_rmse_m: Stats
    target_rmse_m: Stats
    target_rmse_before_detection_m: Stats
    target_rmse_after_detection_m: Stats


class StragglerSummary(TypedDict):
    failed: int
    with_straggler: int


class ControllerSummary(TypedDict):
    """The aggregates of one controller's runs (``montecarlo.summarise``):
    rates with their Wilson 95 % intervals (None: an older table cannot say)."""

    runs: int
    success_rate: float
    success_ci95: list[float] | None
    safe_success_rate: float | None
    safe_success_ci95: list[float] | None
    hull_contacts: Stats
    hull_contact_free_rate: float | None
    hull_contact_free_ci95: list[float] | None
    completion_step: Stats
    completion_step_censored: Stats  # failed runs counted as run.steps
    centroid_step: Stats
    path_length_m: Stats
    path_to_completion_m: Stats
    heading_deflections: Stats
    min_obstacle_distance_m: ObstacleSummary
    compute_time_s: ComputeSummary
    final_formation: FormationSummary
    live_auvs_min: int | None
    channel: ChannelSummary
    estimation: EstimationSummary
    target_aoi_s: Stats
    target_no_fix_share: Stats
    connectivity: Stats
    connected_share: Stats
    failed_with_straggler: StragglerSummary


class Summary(TypedDict):
    """What ``summary.json`` holds: per controller the aggregates of its runs."""

    scenario: str
    source: str
    run_steps: int
    first_seed: int | None
    seeds: str                      # as ranges: '0-99'
    controllers: dict[str, ControllerSummary]
    paper_world: NotRequired[bool]  # Table 4's values stand beside these
    # of a paper world: how many of the seeds are among those the gains were
    # chosen on (studies/paper.py: CHOSEN_ON)
    seeds_chosen_on: NotRequired[int]
    wall_time_s: NotRequired[float]  # a Monte Carlo's: this call's wall time
    jobs: NotRequired[int]          # and its processes


class SweepPoint(TypedDict):
    """One point of a study, as ``sweep.json`` holds it: its axis values and
    the summary of its runs."""

    values: dict[str, Value]
    summary: Summary
