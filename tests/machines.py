"""Helpers of the tests of the fleet's node logic without a network
(tests/test_fleet_machines*.py): a small scenario, samples as a bus would
deliver them, a channel machine on a settable clock, a brain that records
its steps, and the recorder's inputs."""

from __future__ import annotations

from types import SimpleNamespace
from typing import Any

import msgpack
import numpy as np

from auvhunt.channel import make_channel
from auvhunt.fleet.channel_node import ChannelMachine, ChannelStep
from auvhunt.fleet.counters import Counters
from auvhunt.messages import (
    Control,
    End,
    Inbox,
    Observation,
    Outbox,
    Packet,
    Stats,
    TickEntry,
    Truth,
)
from auvhunt.scenarios.schema import Scenario, load
from tests.conftest import STATIC

BASE = "auvhunt/r1"


def _scenario(*overrides: str) -> Scenario:
    return load(STATIC, ["fleet.count=4", *overrides])


def _truth(sc: Scenario, tick: int, late_before: list[int] | None = None,
           groups: list[list[int]] | None = None) -> bytes:
    n = sc.fleet.count
    return Truth(tick, tick * sc.run.dt_s, [float(v) for i in range(n) for v in (10.0 * i, 0.0)],
                 [True] * n, late_before or [], groups or []).to_wire()


def _packet(sender: int, seq: int) -> Packet:
    return Packet(sender, seq, 0, (1000 * sender, 0), (0, 0), (0, 0), (0, 0), -1, 0)


def _tx(agent: int, tick: int) -> tuple[str, str, bytes, bool]:
    return ("tx", f"{BASE}/tx/{agent}",
            Outbox(agent, tick, [_packet(agent, tick)]).to_wire(), False)


def _ctl(msg: Control) -> tuple[str, str, bytes, bool]:
    return ("ctl", f"{BASE}/ctl", msg.to_wire(), False)


def _end(final_tick: int, n: int = 4) -> End:
    return End(final_tick, None, 0.0, [], 0, [0] * n, [], {}, 1.0, 2.0, [0] * n, [], {})


class Clock:
    def __init__(self) -> None:
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


def _channel(sc: Scenario, **kw: Any) -> tuple[ChannelMachine, Counters, Clock]:
    counts, clock = Counters(), Clock()
    machine = ChannelMachine(sc, make_channel(sc, np.random.default_rng(0)), counts,
                             clock=clock, **kw)
    return machine, counts, clock


def _senders(ch: ChannelMachine) -> list[list[int]]:
    """The senders of the packets handed to the channel model, per transmit
    call, from now on."""
    calls: list[list[int]] = []
    transmit = ch.channel.transmit

    def spy(t_s: float, packets: list[Packet], *args: Any) -> None:
        calls.append(sorted(p.sender for p in packets))
        transmit(t_s, packets, *args)
    ch.channel.transmit = spy  # type: ignore[method-assign]
    return calls


def _keys(puts: list[tuple[str, bytes]]) -> list[str]:
    return [k for k, _ in puts]


def _chan(step: ChannelStep) -> dict[str, Any]:
    """The one report of the tick a step closed, as ``chan`` carries it."""
    (rep,) = [msgpack.unpackb(r.to_wire()) for r in step.reports]
    return rep


class FakeBrain:
    def __init__(self) -> None:
        self.steps: list[tuple[int, int]] = []

    def step(self, obs: Observation, packets: list[Packet]) -> tuple[Any, list[Packet]]:
        self.steps.append((obs.tick, len(packets)))
        return SimpleNamespace(accel_mps2=(0.5, -0.5), belief=[[], []]), [
            _packet(obs.agent, obs.tick)]


def _obs(agent: int, tick: int) -> bytes:
    z = np.zeros((0, 2))
    return Observation(agent, tick, float(tick), np.zeros(2), np.zeros(2), z, z,
                       None).to_wire()


def _inbox(agent: int, tick: int, packets: int = 0) -> bytes:
    return Inbox(agent, tick, [_packet(9, s) for s in range(packets)]).to_wire()


def _entry(sc: Scenario, tick: int, final: bool = False) -> bytes:
    n, m = sc.fleet.count, len(sc.obstacles)
    return TickEntry(tick, float(tick), [0.0] * (2 * n), [0.0] * (2 * n), [0.0, 0.0],
                     [0.0, 0.0], [0.0] * (2 * m), None if final else [0.0] * (2 * n), [], [],
                     [], [[[], []]] * n, [True] * n, [], final).to_wire()


def _report(tick: int) -> bytes:
    return msgpack.packb({"tick": tick,
                          "fates": {"times": [0.0, 0.1], "rows": [[0, tick, 1, 0, 0, 1]]},
                          "sent": [[0, tick, 0.0, 0.1, 40]], "mac_dropped": [],
                          "telemetry": None})


def _stats(role: str, index: int, dropped: int = 0) -> bytes:
    return Stats(role, index, dropped, 0, 0, "h", []).to_wire()

