"""The values that go into JSON files, tables and the record's maps, as
types: what every layer above may write and read back.

``Json`` is any JSON value (a recursive alias), ``JsonMap`` a JSON object
(``study.json``, the record's header, a scenario's values). ``Value`` is a
scenario value as a study varies it and a cell of ``runs.csv``: a scalar, or
a list (a point such as ``target.start_m``; the events), which the table
writes as JSON text; ``Row`` is one row of it. ``Event`` is one entry of a
record's events (and of the fleet's telemetry): a map with its ``tick`` and
its ``event`` name, then the fields of its kind.
"""

# Annotations evaluated at class creation (no __future__ import): a TypedDict
# then knows its Required and NotRequired keys at run time too.
from typing import Required, TypeAlias, TypedDict

Scalar: TypeAlias = bool | int | float | str | None
Json: TypeAlias = Scalar | list["Json"] | dict[str, "Json"]
JsonMap: TypeAlias = dict[str, Json]
Value: TypeAlias = Scalar | list[Json]
Row: TypeAlias = dict[str, Value]


class Event(TypedDict, total=False):
    """One event: ``tick`` and ``event`` always, the others by kind (the
    world's ``collision``, ``safety_breach``; the tick's ``agent_lost``,
    ``command_late``; the fleet's ``stall``, ``liveliness_lost``,
    ``liveliness_back``; the launcher's ``fault``, ``fault_end``)."""

    tick: Required[int]
    event: Required[str]
    agent: int                      # the AUV it happened to
    other_agent: int                # collision: the other hull
    obstacle: int                   # collision, safety_breach: the obstacle's index
    distance_m: float               # collision, safety_breach: centre to centre
    cause: str                      # agent_lost: "scripted" (a scenario fault in-process)
    until_tick: int                 # stall: its last tick
    wall_s: float                   # stall: its wall time; fault: since the launch
    median_tick_s: float | None     # stall: a normal tick's wall time
    waited_for: list[str]           # stall: the nodes the world waited for
    channel_waited_for: list[str]   # stall: the agents the channel waited for (metrics)
    node: str                       # liveliness_*, fault (kill, pause): the node's label
    kind: str                       # fault: kill, pause or cut
    at_tick: int                    # fault: the tick the scenario gives
    netns: str                      # fault (cut): the network namespace
    device: str                     # fault (cut): its link
    duration_s: float               # fault (pause, cut), net_fault
    nodes: list[str]                # net_fault (partition): the nodes of one side
    delay_ms: float                 # net_fault (delay)
    probability: float              # net_fault (loss)
    dropped: int                    # net_fault_effect: messages a node dropped
    delayed: int                    # net_fault_effect: messages a node held
