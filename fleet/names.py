"""Node names, one type for all their spellings.

A node is a role (``world``, ``channel``, ``recorder``, ``agent``,
``launcher``, ``viewer``) and an index (the agent's id; 0 for the others).
It is spelt "agent 3" or "world" for people (logs, errors, `skip`,
``nodes.json``, faults), "agent-3" as a certificate's common name, "agent3.log"
as its log file, ``agent/3`` in its keys (``alive/``, ``ready/``, ``stats/``)
and "agent 3" or "world 0" at the head of its log lines.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

ROLES = ("world", "channel", "recorder", "agent", "launcher")


@dataclass(frozen=True, order=True)
class NodeName:
    """One node of a fleet; ordered as (kind, index)."""

    kind: str
    index: int = 0

    @classmethod
    def parse(cls, label: str) -> NodeName:
        """The node a ``label`` names ("agent 3", "world"); ValueError otherwise."""
        kind, _, index = label.partition(" ")
        if not kind or (index and not index.isdigit()):
            raise ValueError(f"not a node name: {label!r}")
        return cls(kind, int(index) if index else 0)

    @classmethod
    def from_key(cls, key: str, after: str, roles: tuple[str, ...] | None = None
                 ) -> NodeName | None:
        """The node of a key ``.../AFTER/<kind>/<index>`` (``alive``,
        ``ready``), None if it is not one (or its kind is not in ``roles``)."""
        parts = key.split("/")
        try:
            i = parts.index(after)
            kind, index = parts[i + 1], int(parts[i + 2])
        except (ValueError, IndexError):
            return None
        return cls(kind, index) if roles is None or kind in roles else None

    @property
    def label(self) -> str:
        """For people: "agent 3", "world"."""
        return f"{self.kind} {self.index}" if self.kind == "agent" else self.kind

    @property
    def identity(self) -> str:
        """The common name of its certificate: "agent-3", "world"."""
        return f"agent-{self.index}" if self.kind == "agent" else self.kind

    @property
    def log_file(self) -> str:
        """Its log's file name: "agent3.log", "world.log"."""
        return f"{self.kind}{self.index if self.kind == 'agent' else ''}.log"

    @property
    def key(self) -> str:
        """Its part of a key: "agent/3", "world/0"."""
        return f"{self.kind}/{self.index}"

    @property
    def tag(self) -> str:
        """The head of its log lines: "agent 3", "world 0"."""
        return f"{self.kind} {self.index}"

    def __str__(self) -> str:
        return self.label


def parse_alive(key: str) -> NodeName | None:
    """The node of a liveliness key, None if it is not one of ours."""
    return NodeName.from_key(key, "alive", ROLES)


def key_index(key: str) -> int | None:
    """The trailing integer of a per-agent key (``.../cmd/3`` -> 3)."""
    try:
        return int(key.rsplit("/", 1)[1])
    except (ValueError, IndexError):
        return None


def key_range(key: str) -> tuple[int, int] | None:
    """The agents of a batch key (``.../obs/0-7`` -> (0, 7); messages/batch.py),
    None for any other key."""
    first, dash, last = key.rsplit("/", 1)[-1].partition("-")
    if not (dash and first.isdigit() and last.isdigit()) or int(first) >= int(last):
        return None
    return int(first), int(last)


def parse_nodes(text: str, count: int) -> list[tuple[str, int]]:
    """``--nodes``: 'world,channel,recorder,agents:0-3,agent:5' (or 'agents',
    every agent) -> [(role, index), ...] in launch order. ValueError names the
    part that is wrong."""
    chosen: set[tuple[str, int]] = set()
    if not text.strip():
        raise ValueError("--nodes: empty; give the nodes of this machine, such as "
                         "world,channel,recorder,agents:0-3 (leave --nodes out for all)")
    for part in (p.strip() for p in text.split(",")):
        role, _, ids = part.partition(":")
        if role in ("world", "channel", "recorder") and not ids:
            _add(chosen, {(role, 0)}, part)
            continue
        if role not in ("agent", "agents") or (role == "agent" and not ids):
            raise ValueError(f"--nodes: {part!r} is not a node; give world, channel, "
                             f"recorder, agent:N or agents:A-B (or agents, every agent)")
        lo, _, hi = ids.partition("-") if ids else ("0", "", str(count - 1))
        try:
            first, last = int(lo), int(hi or lo)
        except ValueError:
            raise ValueError(f"--nodes: {part!r}: agent ids are integers") from None
        if first > last:
            raise ValueError(f"--nodes: {part!r}: the first agent id is above the last "
                             f"(give agents:{last}-{first})")
        if not 0 <= first <= last < count:
            raise ValueError(f"--nodes: {part!r}: agent ids go from 0 to {count - 1} "
                             f"(fleet.count = {count})")
        _add(chosen, {("agent", i) for i in range(first, last + 1)}, part)
    return [n for n in all_nodes_of(count) if n in chosen]


def _add(chosen: set[tuple[str, int]], more: set[tuple[str, int]], part: str) -> None:
    """``more`` into ``chosen``; ValueError if a node of ``part`` is there already."""
    twice = sorted(chosen & more)
    if twice:
        role, i = twice[0]
        name = role if role != "agent" else f"agent {i}"
        raise ValueError(f"--nodes: {part!r}: {name} is named twice")
    chosen |= more


def all_nodes_of(count: int) -> list[tuple[str, int]]:
    return [("world", 0), ("channel", 0), ("recorder", 0)] + [
        ("agent", i) for i in range(count)]


def agent_groups(specs: list[tuple[str, int]], per_process: int
                 ) -> list[tuple[str, int, int | None]]:
    """The processes of a launch: (role, index, last) per process, ``last``
    set for a process that hosts the agents index .. last
    (``--agents-per-process``): runs of consecutive agent ids, ``per_process``
    at most in each; every other node alone."""
    out: list[tuple[str, int, int | None]] = []
    run: list[int] = []

    def close() -> None:
        if run:
            out.append(("agent", run[0], run[-1] if per_process > 1 else None))
            run.clear()

    for role, i in specs:
        if role != "agent":
            close()
            out.append((role, i, None))
            continue
        if run and (i != run[-1] + 1 or len(run) == per_process):
            close()
        run.append(i)
    close()
    return out


def placed(processes: int) -> list[int]:
    """The CPU of each of ``processes`` in start order (``launch
    --pin-cores``): the CPUs this process may run on, in turn. A process
    that stays on one core is woken there: with few processes on few cores
    the fleet's hand-offs can cost less than when the scheduler moves the
    processes and their Zenoh threads between cores (docs/benchmarks.md)."""
    cores = sorted(os.sched_getaffinity(0))
    return [cores[j % len(cores)] for j in range(processes)]
