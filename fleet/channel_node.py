"""The channel node: the emulated acoustic medium between agent processes.

Per tick k: collect the world's ``truth`` (positions, who is active) and every
active agent's ``tx/<i>`` of tick k; schedule them; report tick k's fates and
transmissions on ``chan``; then settle receptions up to t_{k+1} and hand out
every live agent's ``inbox/<i>`` of tick k+1 (an empty one too, so the agent
knows the tick is complete) at once: an inbox depends only on what was sent
before, so it is ready before the world asks, and the tick's critical path
loses a hop. The channel object sees the same calls in the same order as
in-process (deliver t_0, transmit t_0, deliver t_1, ...). Under the real-time
clock a tick closes without the outboxes of the agents the world found late
in it (its next ``truth``, or its ``end``, lists them), or when its time is
up (a period after its ``truth`` came), whichever is first: a late host's
packets then miss their tick, and the other agents' inboxes do not wait.
"""

from __future__ import annotations

import time
from typing import Any

import msgpack
import numpy as np

from auvhunt.channel import make_channel
from auvhunt.fleet.bus import AHEAD, NodeOptions, decode_map, key_index, open_bus, parse_alive, say
from auvhunt.fleet.telemetry import Telemetry
from auvhunt.messages import MessageError, Outbox, inbox_wire
from auvhunt.scenarios.schema import Scenario
from auvhunt.scenarios.seeding import ROLE_CHANNEL, stream


def main(sc: Scenario, opts: NodeOptions) -> int:
    """Run the channel node of ``opts.run_id`` until the world ends the run."""
    n = sc.fleet.count
    with open_bus(opts, "channel") as bus:
        k = bus.keys
        bus.subscribe(k("truth"), "truth")
        bus.subscribe(k("tx/*"), "tx")
        bus.subscribe(k("ctl"), "ctl")
        bus.watch_liveliness()
        mine = [k(f"inbox/{i}") for i in range(n)] + [k("chan")]
        bus.declare(*mine, k("ready/channel/0"), k("stats/channel/0"), k("tel/channel"))
        bus.announce()
        channel = make_channel(sc, stream(sc.run.seed, ROLE_CHANNEL))
        dt = sc.run.dt_s
        lost: set[int] = set()
        late_in: dict[int, set[int]] = {}  # tick -> agents late in it (real-time clock)
        truths: dict[int, dict[str, Any]] = {}
        heard: dict[int, float] = {}  # tick -> when its truth came (monotonic)
        tel = Telemetry(realtime=False)  # how long each tick waited for packets
        # Under the real-time clock a tick is closed when its time is up (a
        # period after its truth came), with the packets in by then: a host
        # whose packets are late must not hold back the others' inboxes.
        period = (sc.run.dt_s / sc.run.realtime_factor if sc.run.clock == "realtime"
                  else None)
        outbox_ms: dict[int, dict[str, float]] = {}  # tick -> agent -> ms after that
        outboxes: dict[int, dict[int, Outbox]] = {}
        tick = 0
        fates: list = []

        def hand_out(k_next: int) -> list:
            """deliver(t_k) and the inboxes of tick k: they depend only on what
            was transmitted before, so they go out before the world asks."""
            inboxes, settled = channel.deliver(k_next * dt)
            for i in range(n):
                if i not in lost:
                    bus.put(k(f"inbox/{i}"), inbox_wire(i, k_next, inboxes[i]))
            return settled

        started = False
        end_tick: int | None = None  # set by 'end': report every tick before it, then go
        while True:
            if end_tick is not None and tick >= end_tick:
                bus.publish_stats(tel.summary()["events"])
                return 0
            due = heard.get(tick) if period is not None and started else None
            item = bus.get() if due is None else bus.get_before(due + period)
            # the real-time clock: tick's time is up, close it with what came
            closing = item is None
            tag, key, payload, deleted = item or ("deadline", "", b"", False)
            if tag == "alive":
                who = parse_alive(key)
                if deleted and who and who[0] == "agent":
                    lost.add(who[1])
            elif tag == "ctl":
                try:
                    msg = decode_map(payload, ("type",))
                    kind = msg["type"]
                    if kind == "start":
                        bus.ready(mine)
                    elif kind == "abort":
                        bus.publish_stats()
                        return bus.aborted(msg)
                    elif kind == "end":
                        # 'end' may overtake the last outboxes (another key):
                        # finish the ticks the world completed first.
                        end_tick = int(msg["final_tick"])
                        late_in[end_tick - 1] = {int(i) for i in msg.get("late_before", [])}
                except (MessageError, KeyError, TypeError, ValueError):
                    bus.dropped += 1
            elif tag == "truth":
                try:
                    tr = decode_map(payload, ("tick", "t", "pos", "active"))
                    tr["pos"] = np.asarray(tr["pos"], dtype=float).reshape(n, 2)
                    tr["active"] = np.asarray(tr["active"], dtype=bool).reshape(n)
                    if int(tr["tick"]) > tick + AHEAD:
                        raise MessageError("truth too far ahead")
                    if int(tr["tick"]) < tick or int(tr["tick"]) in truths:
                        bus.duplicates += 1  # the first of a tick counts
                        continue
                    truths[int(tr["tick"])] = tr
                    heard[int(tr["tick"])] = time.monotonic()
                    # the world's list of agents late in the tick before
                    late_in[int(tr["tick"]) - 1] = {int(i) for i in tr.get("late_before", [])}
                except (MessageError, TypeError, ValueError):
                    bus.dropped += 1
            elif tag == "tx":
                i = key_index(key)
                try:
                    out = Outbox.from_wire(payload)
                    if i is None or out.agent != i or not 0 <= i < n or any(
                            p.sender != i for p in out.packets):
                        raise MessageError("sender does not match its key")
                    if out.tick > tick + AHEAD:
                        raise MessageError("outbox too far ahead")
                    if out.tick >= tick:  # older: a late agent's, its tick is closed
                        have = outboxes.setdefault(out.tick, {})
                        if i in have:
                            bus.duplicates += 1
                        else:
                            have[i] = out
                            if out.tick in heard:
                                outbox_ms.setdefault(out.tick, {})[str(i)] = round(
                                    (time.monotonic() - heard[out.tick]) * 1000.0, 3)
                except MessageError:
                    bus.dropped += 1
            if not started and 0 in truths:
                # the world has started: tick 0's inboxes
                fates, started = hand_out(0), True
            # advance as far as the buffers allow
            while started and tick in truths:
                tr = truths[tick]
                have = outboxes.get(tick, {})
                need = [i for i in range(n) if tr["active"][i] and i not in lost]
                if tick in late_in:  # real-time clock: late agents send nothing
                    need = [i for i in need if i not in late_in[tick]]
                if any(i not in have for i in need) and not closing:
                    break
                closing = False
                packets = [p for i in sorted(have) if i in need for p in have[i].packets]
                channel.transmit(float(tr["t"]), packets, tr["pos"], tr["active"])
                sent, dropped = channel.take_sent()
                bus.put(k("chan"), msgpack.packb({
                    "tick": tick, "fates": [list(f) for f in fates],
                    "sent": [list(x) for x in sent],
                    "mac_dropped": [list(x) for x in dropped]}))
                waits = outbox_ms.pop(tick, {})
                seen = len(tel.events)
                tel.observe(tick, time.monotonic() - heard.get(tick, time.monotonic()),
                            {int(a): t for a, t in waits.items()}, [])
                for e in tel.events[seen:]:
                    say("channel", 0, "event", f"stall at ticks {e['tick']}-{e['until_tick']}: "
                        f"{e['wall_s']:.2f} s waiting for the packets of "
                        f"{', '.join(e['waited_for']) or 'no agent'}")
                bus.put(k("tel/channel"), msgpack.packb({"tick": tick, "outbox_ms": waits}))
                del truths[tick]
                heard.pop(tick, None)
                outboxes.pop(tick, None)
                late_in.pop(tick, None)
                tick += 1
                fates = hand_out(tick)
