"""The TLS sessions Zenoh itself refused, as its own log in the node logs tells it.

A TLS handshake that fails (a certificate of another CA, none at all, an
expired one) never reaches a node's code: Zenoh reports it only in its log,
which a node writes to its stderr (its ``logs/NODE.log``). A secure node
logs Zenoh's TLS accept errors whatever ``RUST_LOG`` says
(``node_log_filter``); of them, those that refuse the peer's certificate or
TLS (an alert, a certificate error) are counted, not a connection closed
before its handshake (a TCP probe) or one that timed out. The launcher
counts them in the node logs of its host at the end of a run (``refusals``).

The access rules' decisions are not counted: at trace level Zenoh logs an
"unauthorized" line for every subject a message is checked against, so a
clean secure run of 8 AUVs has thousands of them (docs/distributed.md).
"""

from __future__ import annotations

import os
import re
import sys
from pathlib import Path
from typing import TypedDict

import zenoh

# Zenoh's TLS listener logs each failed accept (a refused handshake) at warn
SECURE_DEFAULT = "error,zenoh_link_tls::unicast=warn"
TLS_TARGET = "zenoh_link_tls::unicast=warn"

# '2026-12-23T22:28:57.598662Z  WARN acc-0 ThreadId(05) zenoh_link_tls::unicast:
# received fatal alert: DecryptError. Hint: increase the system open file limit.'
_REFUSED = re.compile(r"^(\S+)\s+(?:WARN|ERROR) \S+ \S+ zenoh_link_tls::unicast: (.*?)"
                      r"(?:\.? Hint: .*)?$")
# what makes an accept error a refusal of the peer's certificate or TLS (a
# plain peer's bytes are a "corrupt message of type InvalidContentType"), not
# a closed or idle connection (a TCP probe, a timeout) or the machine's limits
_REFUSAL = re.compile(r"alert|certificate|corrupt message", re.IGNORECASE)
_NOT_REFUSAL = re.compile(r"eof|timeout|timed out|open files|NODELAY|LINGER|reset by peer",
                          re.IGNORECASE)


def node_log_filter(user: str | None) -> str:
    """The ``RUST_LOG`` of a secure node: the user's, with Zenoh's TLS accept
    errors added unless it says something of its own about them."""
    if not user:
        return SECURE_DEFAULT
    return user if "zenoh_link_tls" in user else f"{user},{TLS_TARGET}"


def init_zenoh_log(secure_node: bool) -> None:
    """Zenoh's log from RUST_LOG (with the TLS accept errors of a secure
    node added), set only while Zenoh reads it: the launcher's own session
    and later launches in this process keep the user's setting."""
    user = os.environ.get("RUST_LOG")
    spec = node_log_filter(user) if secure_node else user
    if not spec:
        return
    if not sys.stdout.isatty():  # a log file: no colour codes in it
        os.environ.setdefault("NO_COLOR", "1")
    os.environ["RUST_LOG"] = spec
    try:
        zenoh.try_init_log_from_env()
    finally:
        if user is None:
            del os.environ["RUST_LOG"]
        else:
            os.environ["RUST_LOG"] = user


class ZenohRefusals(TypedDict):
    """Counts from Zenoh's log lines in a run's node logs."""

    refused_sessions: int   # TLS handshakes the listening nodes refused
    first: str              # the earliest such line's message, '' when none


def refusals(logs: Path) -> ZenohRefusals:
    """Count the refused handshakes in ``logs/*.log`` (the node logs of this
    host's part of one run: a launch clears the folder's before it starts;
    none when the folder is missing)."""
    out: ZenohRefusals = {"refused_sessions": 0, "first": ""}
    first = ("~", "")  # (time stamp, 'node: message'); '~' sorts after any stamp
    for path in sorted(logs.glob("*.log")) if logs.is_dir() else []:
        with path.open(errors="replace") as f:
            for line in f:
                m = _REFUSED.match(line)
                if (m is None or _NOT_REFUSAL.search(m.group(2))
                        or not _REFUSAL.search(m.group(2))):
                    continue
                out["refused_sessions"] += 1
                first = min(first, (m.group(1), f"{path.stem}: {m.group(2).strip()}"))
    out["first"] = first[1]
    return out
