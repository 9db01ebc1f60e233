"""The channel node: the emulated acoustic medium between agent processes.

Per tick k, on the world's ``truth``: settle receptions and hand out every
active agent's ``inbox/<i>`` (an empty one too, so the agent knows the tick
is complete); collect every active agent's ``tx/<i>`` of tick k; schedule them
from the true positions; report fates and transmissions on ``chan``. Messages
that arrive early wait in per-tick buffers; ticks are handled strictly in
order, so the channel object sees the same calls as in-process.
"""

from __future__ import annotations

from typing import Any

import msgpack
import numpy as np
import zenoh

from agents.messages import MessageError, Outbox, inbox_wire
from channel import make_channel
from scenarios.node import Bus, decode_map, key_index, parse_alive
from scenarios.runtime import ROLE_CHANNEL, stream
from scenarios.schema import Scenario


def channel_main(sc: Scenario):
    n = sc.fleet.count

    def main(session: zenoh.Session, bus: Bus) -> int:
        k = bus.keys
        bus.subscribe(k("truth"), "truth")
        bus.subscribe(k("tx/*"), "tx")
        bus.subscribe(k("ctl"), "ctl")
        bus.watch_liveliness()
        mine = [k(f"inbox/{i}") for i in range(n)] + [k("chan")]
        bus.declare(*mine, k("ready/channel/0"), k("stats/channel/0"))
        bus.announce()
        channel = make_channel(sc, stream(sc.run.seed, ROLE_CHANNEL))
        lost: set[int] = set()
        truths: dict[int, dict[str, Any]] = {}
        outboxes: dict[int, dict[int, Outbox]] = {}
        tick, collecting = 0, None  # collecting: (t_s, pos, active) of `tick`
        while True:
            tag, key, payload, deleted = bus.get()
            if tag == "alive":
                who = parse_alive(key)
                if deleted and who and who[0] == "agent":
                    lost.add(who[1])
            elif tag == "ctl":
                try:
                    kind = decode_map(payload, ("type",))["type"]
                    if kind == "start":
                        bus.ready(mine)
                    elif kind in ("end", "abort"):
                        bus.publish_stats()
                        return 0
                except MessageError:
                    bus.dropped += 1
            elif tag == "truth":
                try:
                    tr = decode_map(payload, ("tick", "t", "pos", "active"))
                    tr["pos"] = np.asarray(tr["pos"], dtype=float).reshape(n, 2)
                    tr["active"] = np.asarray(tr["active"], dtype=bool).reshape(n)
                    truths[int(tr["tick"])] = tr
                except (MessageError, TypeError, ValueError):
                    bus.dropped += 1
            elif tag == "tx":
                i = key_index(key)
                try:
                    out = Outbox.from_wire(payload)
                    if i is None or out.agent != i or not 0 <= i < n or any(
                            p.sender != i for p in out.packets):
                        raise MessageError("sender does not match its key")
                    outboxes.setdefault(out.tick, {})[i] = out
                except MessageError:
                    bus.dropped += 1
            # advance as far as the buffers allow
            while True:
                if collecting is None:
                    if tick not in truths:
                        break
                    tr = truths.pop(tick)
                    inboxes, fates = channel.deliver(float(tr["t"]))
                    for i in range(n):
                        if tr["active"][i]:
                            bus.put(k(f"inbox/{i}"), inbox_wire(i, tick, inboxes[i]))
                    collecting = (float(tr["t"]), tr["pos"], tr["active"], fates)
                t_s, pos, active, fates = collecting
                have = outboxes.get(tick, {})
                need = [i for i in range(n) if active[i] and i not in lost]
                if any(i not in have for i in need):
                    break
                packets = [p for i in sorted(have) if i in need for p in have[i].packets]
                channel.transmit(t_s, packets, pos, active)
                sent, dropped = channel.take_sent()
                bus.put(k("chan"), msgpack.packb({
                    "tick": tick, "fates": [list(f) for f in fates],
                    "sent": [list(x) for x in sent],
                    "mac_dropped": [list(x) for x in dropped]}))
                outboxes.pop(tick, None)
                tick, collecting = tick + 1, None
    return main
