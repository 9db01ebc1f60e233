"""The world's start handshake: every node there, hearing the world, with the
world's scenario; and each node's answer (its ``ready``) pinned.

The world repeats ``start`` on ``ctl`` until every node it waits for has
answered on ``ready/<role>/<i>`` and its own publishers reach their
subscribers; an answer carries the node's scenario digest (a node with
another scenario stops the start, named), an agent's command key (pinned:
a second key is a second peer under its identity), its host and the agents
its process hosts.
"""

from __future__ import annotations

import os
import time

from auvhunt.fleet.batching import Group
from auvhunt.fleet.bus import Bus, NodeError, say
from auvhunt.fleet.bustap import TAP, WAIT_ENV
from auvhunt.fleet.names import NodeName, parse_alive
from auvhunt.messages import Abort, JsonMap, MessageError, Ready, Start


def pin_answer(bus: Bus, who: NodeName, answer: Ready,
               hosts: dict[str, str] | None = None,
               groups: dict[int, Group] | None = None) -> None:
    """Pin an agent's command key (and note the node's host and the agents
    its process hosts); a second key is a second peer under its identity,
    said in the log (and named in the footer)."""
    if hosts is not None and answer.host:
        hosts.setdefault(who.key, answer.host)
    if not bus.auth.pin(who, answer.cmd_key):
        say("world", 0, "warning", f"{who.label} answered with a second command key: a "
            "second peer under its identity; only the first one's commands count")
        return
    if groups is not None and who.kind == "agent":
        span = answer.group
        if span and span[0] <= who.index <= span[1]:
            groups[who.index] = (span[0], span[1])
        else:
            groups.pop(who.index, None)


def wait_for_fleet(bus: Bus, n: int, mine: list[str], tap: bool = False,
                   hosts: dict[str, str] | None = None,
                   groups: dict[int, Group] | None = None, hub: bool = False) -> None:
    """Start only when every node is there and hears the world.

    Liveliness says a node exists; the start handshake (the world repeats
    ``start`` until every node answers on ``ready/<role>/<i>``) says its
    subscriptions reach the world's publications, so no first message is
    lost. Each answer carries the node's scenario digest: a node whose
    scenario differs from the world's stops the start at once, named. A start
    timeout names the nodes still missing.
    """
    want = {NodeName("agent", i) for i in range(n)}
    if not hub:  # the hub's channel and recorder are in this process
        want |= {NodeName("channel"), NodeName("recorder")}
    if tap:  # scripted faults: the launcher's session that carries them out
        want.add(NodeName("launcher"))
    if os.environ.get(WAIT_ENV):  # the launcher records the bus from tick 0
        want.add(TAP)
    seen: set[NodeName] = set()
    ready: set[NodeName] = set()
    deadline = time.monotonic() + bus.opts.start_timeout_s
    next_call = 0.0
    while not (want <= ready and bus.matched(mine)):
        now = time.monotonic()
        if now > deadline:
            reason = _start_failure(want, seen, ready, bus.opts.secure is not None)
            bus.put_ctl(Abort(reason))
            raise NodeError(f"start timeout ({bus.opts.start_timeout_s:g} s): {reason}")
        if want <= seen and now >= next_call:
            bus.put_ctl(Start())
            next_call = now + 0.2
        item = bus.poll(0.1)
        if item is None:
            continue
        tag, key, payload, deleted = item
        who = (parse_alive(key) if tag == "alive" else
               NodeName.from_key(key, "ready") if tag == "ready" else None)
        if who is None:
            continue
        if tag == "alive":
            (seen.discard if deleted else seen.add)(who)
            continue
        try:
            answer = Ready.from_wire(payload)
        except MessageError:
            bus.counts.drop()
            continue
        pin_answer(bus, who, answer, hosts, groups)
        if answer.digest != bus.opts.scenario_digest:
            # Across machines each node loads its own copy of the scenario:
            # one that differs would run another episode without a word.
            host = f" (on {answer.host})" if answer.host else ""
            reason = (f"{who.label}{host} runs another scenario than the world: "
                      f"{differences(bus.opts.scenario_values, answer.values)}")
            bus.put_ctl(Abort(reason))
            raise NodeError(reason)
        ready.add(who)


def differences(mine: JsonMap, theirs: object, most: int = 4) -> str:
    """The keys whose values differ between the world's scenario and a node's,
    as 'key: here VALUE, there VALUE' (at most ``most`` of them)."""
    def flat(d: object, prefix: str = "") -> dict[str, object]:
        if not isinstance(d, dict):
            return {prefix.rstrip("."): d}
        out: dict[str, object] = {}
        for k, v in d.items():
            out.update(flat(v, f"{prefix}{k}.") if isinstance(v, dict) else
                       {f"{prefix}{k}": v})
        return out
    a, b = flat(mine), flat(theirs)
    keys = sorted(k for k in a.keys() | b.keys() if a.get(k) != b.get(k))
    if not keys:
        return "(the same values, another digest: another version of auvhunt?)"
    shown = "; ".join(f"{k}: here {a.get(k)!r}, there {b.get(k)!r}" for k in keys[:most])
    more = f"; and {len(keys) - most} more" if len(keys) > most else ""
    return f"{shown}{more} (its scenario file, --set or --seed differ)"


def _start_failure(want: set[NodeName], seen: set[NodeName], ready: set[NodeName],
                   secure: bool = False) -> str:
    """Why the fleet did not start: nodes never seen (in secure mode perhaps
    kept out by this host's access rules), or seen but unable to reach the
    nodes they publish to (on several hosts: a node listening on an address
    the others cannot reach)."""
    def names(nodes: set[NodeName]) -> str:
        return ", ".join(n.label for n in sorted(nodes))
    if want - seen:
        # a certificate this host's names.json does not give the node (one
        # made by --revoke, names.json not copied here) is denied by the rules
        rules = ("; in secure mode also a certificate that this host's names.json does not "
                 "name (after auvhunt certs --revoke, copy names.json to every host)"
                 if secure else "")
        return f"missing {names(want - seen)}{rules}"
    if want - ready:
        return (f"{names(want - ready)} alive but not reaching the nodes they publish "
                "to (across hosts every node must listen on an address the other hosts "
                "can reach; see docs/distributed.md)")
    return "the world's publications reach no subscriber"
