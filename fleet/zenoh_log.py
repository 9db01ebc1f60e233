"""What Zenoh itself refused, as its own log in the node logs tells it.

A TLS handshake that fails (a certificate of another CA, none at all, an
expired one) and a message the access rules deny never reach a node's code:
Zenoh reports them only in its log, which a node writes to its stderr (its
``logs/NODE.log``) when ``RUST_LOG`` asks for it. In secure mode a node
without ``RUST_LOG`` logs Zenoh's TLS accept errors (``SECURE_DEFAULT``: one
line per refused handshake, nothing in a clean run); the access decisions are
at trace level, one line per message, so they are counted only when the user
asks for them (docs/distributed.md, secure mode). The launcher counts both
in the node logs of its host at the end of a run (``refusals``).
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import TypedDict

# Zenoh's TLS listener logs each failed accept (a refused handshake) at warn
SECURE_DEFAULT = "error,zenoh_link_tls::unicast=warn"

# '... WARN acc-0 ThreadId(05) zenoh_link_tls::unicast: received fatal alert:
# DecryptError. Hint: increase the system open file limit.'
_REFUSED = re.compile(r"\b(?:WARN|ERROR)\b.*\bzenoh_link_tls::unicast: (.*?)"
                      r"(?:\.? Hint: .*)?$")
# '... CertCommonName(agent-3) ... is unauthorized to Put (ingress) on KEY'
_DENIED = re.compile(r"\bis unauthorized to (\w+)")


class ZenohRefusals(TypedDict):
    """Counts from Zenoh's log lines in a run's node logs."""

    refused_sessions: int   # TLS handshakes the listening nodes refused
    denied: int             # messages the access rules denied (RUST_LOG at trace)
    first: str              # the first such line's message, '' when none


def refusals(logs: Path) -> ZenohRefusals:
    """Count the refused handshakes and denied messages in ``logs/*.log``
    (the node logs of this host; none when the folder is missing)."""
    out: ZenohRefusals = {"refused_sessions": 0, "denied": 0, "first": ""}
    for path in sorted(logs.glob("*.log")) if logs.is_dir() else []:
        with path.open(errors="replace") as f:
            for line in f:
                if (m := _REFUSED.search(line)) is not None:
                    out["refused_sessions"] += 1
                    out["first"] = out["first"] or f"{path.stem}: {m.group(1)}"
                elif _DENIED.search(line):
                    out["denied"] += 1
                    out["first"] = out["first"] or f"{path.stem}: {line.split(': ', 1)[-1]}"
    out["first"] = out["first"].strip()
    return out
