"""The raw bus of a run as an MCAP file (``launch --record-bus FILE``).

Every sample on the run's keys, as it reached a session of the launcher:
its key as the topic (``/bus/truth``, ``/bus/cmd/3``), its msgpack bytes as
the message (encoding ``msgpack``, a schema named after the key's kind), and
the wall-clock time it arrived as its log time. The agents' ``ready`` (their
command keys, secrets) is left out, and so is liveliness, which carries no
data. In secure mode it reads as the launcher, whose access rules let it read
the run's data keys (``secure.BUS_KEYS``). On the world's host the world waits for it as for any
node (it answers the start call as ``launcher 1``, told by ``WAIT_ENV``), so
the file begins at tick 0: the tap answers only once it has a link to every
process of the fleet (a peer forwards nothing for another, so a node publishes
to the tap only over a link of their own; agents sharing a process share its
link). Elsewhere it records from the
moment its session joins. ``first_truth_tick`` in its summary says where it began.

Zenoh's callback only queues; a thread writes the file (foxglove SDK) and
answers the world's start call.
"""

from __future__ import annotations

import queue
import threading
import time
from pathlib import Path
from types import TracebackType

import msgpack

from auvhunt.fleet.names import NodeName
from auvhunt.fleet.options import NodeOptions, zenoh_config
from auvhunt.fleet.secure import BUS_KEYS
from auvhunt.messages import JsonMap, Ready, Start
from auvhunt.scenarios.schema import Scenario

# Set in the world's environment by a launcher that records the bus: the world
# then waits for the tap's answer (fleet/world_node.py) before its first tick.
WAIT_ENV = "AUVHUNT_BUS_TAP"
TAP = NodeName("launcher", 1)
Sample = tuple[str, bytes, int]  # key under the run's base, payload, arrival (ns)
START = Start().to_wire()


class BusTap:
    """A Zenoh session that writes every sample of run ``opts.run_id`` to
    ``path``, for a ``with`` block; ``counts`` per topic afterwards."""

    def __init__(self, path: Path, opts: NodeOptions, metadata: dict[str, str],
                 peers: int = 0) -> None:
        self.path, self.opts, self.metadata = path, opts, metadata
        # the nodes of the fleet: the tap answers the world's start call only
        # once it has a link to each (their publishers then know its
        # subscriptions: peers forward nothing for one another)
        self.peers = peers
        self.base = f"auvhunt/{opts.run_id}/"
        self.q: queue.SimpleQueue[Sample | None] = queue.SimpleQueue()
        self.counts: dict[str, int] = {}
        self.first_truth_tick: int | None = None
        self._thread = threading.Thread(target=self._write, daemon=True, name="bus-tap")

    def __enter__(self) -> BusTap:
        import foxglove
        import zenoh

        self.ctx = foxglove.Context()
        self.writer = foxglove.open_mcap(str(self.path), allow_overwrite=True, context=self.ctx)
        self.writer.write_metadata("auvhunt bus", self.metadata)
        self.session = zenoh.open(zenoh_config(self.opts, "launcher"))
        self._thread.start()

        def on(sample: zenoh.Sample) -> None:
            self.q.put((str(sample.key_expr)[len(self.base):], sample.payload.to_bytes(),
                        time.time_ns()))
        # one subscriber per data key: in secure mode the access rules allow
        # the launcher these, not '**'
        self.subs = [self.session.declare_subscriber(f"{self.base}{k}", on) for k in BUS_KEYS]
        self.ready = self.session.declare_publisher(f"{self.base}ready/{TAP.key}")
        self.token = self.session.liveliness().declare_token(f"{self.base}alive/{TAP.key}")
        return self

    def __exit__(self, kind: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        # closes what __enter__ opened, also when it failed half-way
        try:
            if hasattr(self, "token"):
                self.token.undeclare()
            for sub in getattr(self, "subs", []):
                sub.undeclare()
            if hasattr(self, "session"):
                self.session.close()
        finally:
            if self._thread.is_alive():
                self.q.put(None)
                self._thread.join(timeout=30)
            if hasattr(self, "writer"):
                self.writer.close()

    def summary(self) -> JsonMap:
        return {"file": str(self.path), "messages": sum(self.counts.values()),
                "topics": len(self.counts), "first_truth_tick": self.first_truth_tick}

    def _write(self) -> None:
        import foxglove

        channels: dict[str, foxglove.Channel] = {}
        while (item := self.q.get()) is not None:
            key, payload, at_ns = item
            if (key == "ctl" and payload == START and self.first_truth_tick is None
                    and len(list(self.session.info.peers_zid())) >= self.peers):
                # the world's start call: answer it (it waits for this tap)
                self.ready.put(Ready(self.opts.scenario_digest, self.opts.scenario_values,
                                     "", "", []).to_wire())
            topic = f"/bus/{key}"
            ch = channels.get(topic)
            if ch is None:
                kind = key.split("/")[0]
                ch = channels[topic] = foxglove.Channel(
                    topic, message_encoding="msgpack", context=self.ctx,
                    schema=foxglove.Schema(name=f"auvhunt {kind}", encoding="", data=b""))
            ch.log(payload, log_time=at_ns)
            self.counts[topic] = self.counts.get(topic, 0) + 1
            if key == "truth" and self.first_truth_tick is None:
                try:
                    self.first_truth_tick = int(msgpack.unpackb(payload)["tick"])
                except (ValueError, KeyError, TypeError, msgpack.UnpackException):
                    pass  # another peer's; the file has it as it came


def tap_for(path: Path, sc: Scenario, opts: NodeOptions, agents_per_process: int = 1,
            hub: bool = False) -> BusTap:
    """The tap of a launch of ``sc`` (the launcher's ``opts``): the run's
    metadata, and a link to every process of the fleet before it answers
    (agents sharing processes, ``agents_per_process``, share a link; with
    the ``hub``, the world's process hosts the channel and the recorder)."""
    from auvhunt.fleet.names import agent_groups, all_nodes_of
    from auvhunt.fleet.recording import auvhunt_version
    from auvhunt.scenarios.schema import digest

    return BusTap(path, opts, {"run_id": opts.run_id, "scenario": sc.run.name,
                               "digest": digest(sc), "seed": str(sc.run.seed),
                               "version": auvhunt_version()},
                  peers=len(agent_groups(all_nodes_of(sc.fleet.count), agents_per_process))
                  - 2 * hub)
