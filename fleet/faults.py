"""Scripted faults of a deployment test (the scenario's ``[[faults]]``).

The launcher carries them out on the nodes it started, as the world reaches
each fault's tick: it follows the world's ``truth`` with a session of its own
(it publishes nothing) and, on a thread of its own, kills a node's process
(SIGKILL), pauses it (SIGSTOP, SIGCONT after ``duration_s``), or takes a
network namespace's link down (``ip -n NS link set DEV down``, up again after
``duration_s``; the launcher that runs the world does the cuts). Each action
and each end of one is an event, with the tick the world was at once it was
done (the world runs on meanwhile: a link cut lands a few ticks after its
``at_tick`` in a fast lockstep run); they go
into ``metrics.json`` beside the world's own events (the loss of a killed
agent, the late commands of a paused one).
"""

from __future__ import annotations

import contextlib
import os
import queue
import signal
import subprocess
import threading
import time
from collections.abc import Callable, Iterator

from auvhunt.fleet.bus import Bus, NodeOptions, open_bus
from auvhunt.messages import Event, MessageError, Start, Truth, control_from_wire
from auvhunt.scenarios.schema import FaultConfig, Scenario


def _ip_link(netns: str, device: str, state: str) -> None:
    subprocess.run(["ip", "-n", netns, "link", "set", device, state], check=True,
                   capture_output=True, timeout=10)


class FaultRunner:
    """Carries out the faults of ``sc`` that fall to this launcher: kills and
    pauses of the nodes in ``pids`` (name -> pid, as in nodes.json), cuts when
    ``cuts`` (the launcher runs the world)."""

    def __init__(self, sc: Scenario, pids: dict[str, int], cuts: bool) -> None:
        self.pending = [f for f in sorted(sc.faults, key=lambda f: f.at_tick)
                        if (f.kind == "cut" and cuts)
                        or (f.kind in ("kill", "pause") and f.node in pids)]
        self.pids = pids
        self.events: list[Event] = []
        self.errors: list[str] = []
        self.tick = -1
        self._undo: list[tuple[float, Callable[[], None], FaultConfig]] = []
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._t0 = time.monotonic()
        self._bus: Bus | None = None
        self._later_items: list[tuple[str, bytes]] = []  # not truth, seen catching up

    def _event(self, what: str, f: FaultConfig) -> Event:
        e: Event = {"tick": max(self.tick, 0), "event": what, "kind": f.kind,
                    "at_tick": f.at_tick, "wall_s": time.monotonic() - self._t0}
        if f.kind == "cut":
            e["netns"], e["device"], e["duration_s"] = f.netns, f.device, f.duration_s
        else:
            e["node"] = f.node
            if f.kind == "pause":
                e["duration_s"] = f.duration_s
        return e

    def _begin(self, f: FaultConfig) -> None:
        try:
            if f.kind == "kill":
                os.killpg(self.pids[f.node], signal.SIGKILL)
            elif f.kind == "pause":
                pid = self.pids[f.node]
                os.killpg(pid, signal.SIGSTOP)
                self._later(f, lambda: os.killpg(pid, signal.SIGCONT))
            else:
                _ip_link(f.netns, f.device, "down")
                self._later(f, lambda: _ip_link(f.netns, f.device, "up"))
        except (OSError, subprocess.SubprocessError) as exc:
            self.errors.append(f"fault {f.kind} at tick {f.at_tick}: {exc}")
            return
        # the world runs on while the action is done (``ip`` takes a moment):
        # the event's tick is the world's when it was done
        self._catch_up()
        self.events.append(self._event("fault", f))

    def _later(self, f: FaultConfig, undo: Callable[[], None]) -> None:
        self._undo.append((time.monotonic() + f.duration_s, undo, f))

    def _finish(self, due_only: bool) -> None:
        now = time.monotonic()
        keep = []
        for due, undo, f in self._undo:
            if due_only and now < due:
                keep.append((due, undo, f))
                continue
            with contextlib.suppress(OSError, subprocess.SubprocessError):
                undo()
            self.events.append(self._event("fault_end", f))
        self._undo = keep

    def _catch_up(self) -> None:
        """Take the ticks the world reported meanwhile (without waiting)."""
        bus = self._bus
        while bus is not None:
            try:
                tag, _key, payload, _ = bus.q.get_nowait()
            except queue.Empty:
                return
            if tag == "truth":
                try:
                    self.tick = max(self.tick, Truth.from_wire(payload).tick)
                except MessageError:
                    pass
            else:
                self._later_items.append((tag, payload))

    def run(self, bus: Bus) -> None:
        """Follow the world's ticks and act, until ``stop``. The world waits
        for this Zenoh session's answer to its start call (when the scenario
        has faults), so that the first tick is seen."""
        self._bus = bus
        while not self._stop.is_set():
            try:
                if self._later_items:
                    tag, payload = self._later_items.pop(0)
                else:
                    tag, _key, payload, _ = bus.q.get(timeout=0.01)
                if tag == "truth":
                    self.tick = max(self.tick, Truth.from_wire(payload).tick)
                elif tag in ("ctl", "ctl_signed") and isinstance(
                        control_from_wire(payload), Start):
                    bus.ready([])
            except (queue.Empty, MessageError):
                pass
            while self.pending and self.pending[0].at_tick <= self.tick:
                self._begin(self.pending.pop(0))
            self._finish(due_only=True)
        self._finish(due_only=False)  # nothing stays paused or cut

    @contextlib.contextmanager
    def running(self, opts: NodeOptions, has_world: bool) -> Iterator[FaultRunner]:
        """The runner's thread and session for a ``with`` block; on the way
        out every paused node is continued and every cut link is up."""
        if not self.pending and not has_world:
            yield self
            return
        with open_bus(opts, "launcher") as bus:
            bus.listen("truth", "ctl")
            bus.declare(bus.keys("ready/launcher/0"))
            bus.announce()
            self._thread = threading.Thread(target=self.run, args=(bus,), daemon=True,
                                            name="faults")
            self._thread.start()
            try:
                yield self
            finally:
                self._stop.set()
                self._thread.join(timeout=15)
