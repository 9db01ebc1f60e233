"""What the network did during a run, as the world saw it (wall clock).

Per tick, when each agent's command reached the world after the tick's
start (ms); stalls, one event per stretch of ticks that took far longer than
the run's median tick (STALL_FACTOR times, and STALL_MIN_S more) or, under
the real-time clock, had late commands, naming the nodes the world waited
for; and every node's liveliness lost and regained. None of it goes into the
tick entries of the record, which stay the in-process ones bit for bit: the
ticks go to ``telemetry.jsonl`` beside the record (through the recorder), the
events and a summary into the record's footer, the logs and metrics.json.
The channel keeps one too, of how long each tick waited for the agents'
packets: a stall that starts there (a host whose packets do not come holds
back every agent's inbox) names its real cause.
"""

from __future__ import annotations

import statistics
import time
from collections import deque

from auvhunt.fleet.names import NodeName
from auvhunt.messages import Event, Spread, TelemetrySummary, WorldTelemetry

STALL_FACTOR = 10.0
STALL_MIN_S = 0.1
HISTORY = 50  # ticks whose median is "normal"


class Telemetry:
    """The world's wall-clock view of one run."""

    def __init__(self, realtime: bool) -> None:
        self.realtime = realtime
        self.events: list[Event] = []
        self._durations: deque[float] = deque(maxlen=HISTORY)
        self._t0 = 0.0
        self._arrivals: dict[int, float] = {}
        self._stall: Event | None = None  # the stall going on
        self.arrivals_ms: dict[int, list[float]] = {}
        self.tick_ms: list[float] = []

    def start(self) -> None:
        """A tick's exchange begins (the world publishes its observations)."""
        self._t0 = time.perf_counter()
        self._arrivals = {}

    def arrived(self, agent: int) -> None:
        self._arrivals[agent] = (time.perf_counter() - self._t0) * 1000.0

    def end(self, tick: int, active: list[bool], late: list[int]) -> WorldTelemetry:
        """The tick's exchange is over; its telemetry line. A stall that
        begins or ends here becomes an event."""
        dur_s = time.perf_counter() - self._t0
        self.observe(tick, dur_s, self._arrivals, late)
        return WorldTelemetry(
            tick, round(dur_s * 1000.0, 3),
            {str(a): round(t, 3) for a, t in sorted(self._arrivals.items())}, late, active)

    def observe(self, tick: int, dur_s: float, arrivals: dict[int, float],
                late: list[int]) -> None:
        """One tick that took ``dur_s`` of wall time, with when each agent's
        message came (ms after its start) and who was not in."""
        normal = statistics.median(self._durations) if len(self._durations) >= 5 else None
        slow = normal is not None and dur_s > max(STALL_FACTOR * normal,
                                                  normal + STALL_MIN_S)
        if slow or (self.realtime and late):
            # The real-time clock waits for nobody past the deadline: the late
            # ones are the ones it waited for. Lockstep waits for all: those
            # whose messages came in the second half of this slow tick (one
            # that came a few normal ticks in, while the tick took seconds,
            # was not what it waited for).
            cutoff_ms = max(1000.0 * (normal or 0.0) * 2, 500.0 * dur_s)
            waited = sorted(set(late) if self.realtime else
                            {*late, *(a for a, t in arrivals.items() if t > cutoff_ms)})
            if self._stall is None:
                self._stall = {"tick": tick, "event": "stall", "until_tick": tick,
                               "wall_s": 0.0, "median_tick_s": normal,
                               "waited_for": []}
            st = self._stall
            st["until_tick"], st["wall_s"] = tick, st["wall_s"] + dur_s
            st["waited_for"] = sorted({*st["waited_for"],
                                       *(NodeName("agent", a).label for a in waited)},
                                      key=NodeName.parse)
        else:
            self._close()
            self._durations.append(dur_s)
        for a, t in arrivals.items():
            self.arrivals_ms.setdefault(a, []).append(t)
        self.tick_ms.append(dur_s * 1000.0)

    def _close(self) -> None:
        if self._stall is not None:
            self.events.append(self._stall)
            self._stall = None

    def liveliness(self, role: str, index: int, lost: bool, tick: int) -> Event:
        e: Event = {"tick": tick, "event": "liveliness_lost" if lost else "liveliness_back",
             "node": NodeName(role, index).label}
        self.events.append(e)
        return e

    def summary(self) -> TelemetrySummary:
        """Per agent: when its commands reached the world (ms after the tick's
        start: mean, 95th percentile, max); the ticks' wall time; the events."""
        self._close()

        def stats(v: list[float]) -> Spread:
            if not v:
                return {"mean": None, "p95": None, "max": None}
            s = sorted(v)
            return {"mean": round(sum(s) / len(s), 3),
                    "p95": round(s[min(len(s) - 1, int(0.95 * len(s)))], 3),
                    "max": round(s[-1], 3)}
        return {"command_arrival_ms": {str(a): stats(v)
                                       for a, v in sorted(self.arrivals_ms.items())},
                "tick_ms": stats(self.tick_ms),
                "events": sorted(self.events, key=lambda e: e["tick"])}
