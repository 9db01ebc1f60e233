"""A hostile peer for the deployment tests (tests/test_secure.py).

Joins a run's Zenoh network as IDENTITY for SECONDS and attacks it from the
first tick it learns of: well-formed commands for AUV 3 at the current tick,
an inbox for agents 2 and 3 with a ghost packet from "sender 5" at
(-50, -50), a ``ctl`` abort, a forged ``truth`` and ``rec``. IDENTITY is a
certificate name of ``--certs`` (``agent-2``, ``viewer``), ``none`` (TLS
with the fleet's CA but no certificate of its own), or ``plain`` (no TLS).
Prints one JSON object: the puts it made, the samples it received per
subscription and how many peers it ever had. Bounded: it ends after SECONDS.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import msgpack
import zenoh

from auvhunt.fleet.options import CONNECT_RETRY
from auvhunt.fleet.secure import tls_settings
from auvhunt.messages import Command, Inbox, Packet

MARK = b"intruder"  # the attachment of every put: received counts only the fleet's
READS = ("obs/2", "obs/3", "inbox/2", "ctl", "truth", "cmd/*", "rec")


def config(args: argparse.Namespace) -> zenoh.Config:
    conf = zenoh.Config()
    conf.insert_json5("mode", '"peer"')
    conf.insert_json5("scouting/multicast/enabled", "false")
    proto = "tcp" if args.identity == "plain" else "tls"
    conf.insert_json5("connect/endpoints", json.dumps([args.connect]))
    # started before the fleet: it tries the world's listener as often as the
    # fleet's own nodes do, not at Zenoh's growing default intervals (which
    # could first reach it after a short run had ended)
    conf.insert_json5("connect/retry", json.dumps(CONNECT_RETRY))
    conf.insert_json5("listen/endpoints", json.dumps([f"{proto}/{args.address}:0"]))
    if args.identity == "none":
        ca = str((Path(args.certs) / "ca.pem").resolve())
        conf.insert_json5("transport/link/tls", json.dumps(
            {"root_ca_certificate": ca, "verify_name_on_connect": False}))
    elif args.identity != "plain":
        conf.insert_json5("transport/link/tls", json.dumps(
            tls_settings(Path(args.certs), args.identity)))
    return conf


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--connect", required=True)
    ap.add_argument("--address", required=True, help="this host's address")
    ap.add_argument("--run-id", required=True)
    ap.add_argument("--identity", required=True)
    ap.add_argument("--certs", default="")
    ap.add_argument("--seconds", type=float, default=20.0)
    args = ap.parse_args()
    base = f"auvhunt/{args.run_id}"
    received = dict.fromkeys(READS, 0)
    ticks = [-1]

    def on(name: str):
        def cb(sample: zenoh.Sample) -> None:
            mark = sample.attachment
            if mark is not None and mark.to_bytes() == MARK:
                return  # another intruder's (they reach each other unhindered)
            received[name] += 1
            if name in ("obs/2", "obs/3", "truth"):  # agent-3's certificate reads obs/3
                try:
                    raw = msgpack.unpackb(sample.payload.to_bytes())
                    ticks[0] = max(ticks[0], raw["tick"] if name == "truth" else raw[1])
                except Exception:  # noqa: BLE001 - a hostile peer reads what it can
                    pass
        return cb

    ghost = Packet(5, 1, 0, (-5000, -5000), (0, 0), (0, 0), (0, 0), -1, 0)
    puts, peers = 0, 0
    try:
        session = zenoh.open(config(args))
    except zenoh.ZError as exc:
        print(json.dumps({"open_error": str(exc), "puts": 0, "received": received,
                          "peers": 0}))
        return 0
    with session as s:
        subs = [s.declare_subscriber(f"{base}/{k}", on(k)) for k in READS]
        pubs = {k: s.declare_publisher(f"{base}/{k}") for k in (
            "cmd/3", "inbox/2", "inbox/3", "ctl", "truth", "rec")}
        deadline = time.monotonic() + args.seconds
        while time.monotonic() < deadline:
            peers = max(peers, len(list(s.info.peers_zid())))
            k = max(ticks[0], 0)
            pubs["cmd/3"].put(Command(3, k, (9.0, 9.0), 0.0, [[], []]).to_wire(), attachment=MARK)
            for i in (2, 3):
                pubs[f"inbox/{i}"].put(Inbox(i, k + 1, [ghost]).to_wire(), attachment=MARK)
            pubs["ctl"].put(msgpack.packb({"type": "abort", "reason": "intruder"}), attachment=MARK)
            pubs["truth"].put(msgpack.packb({"tick": k + 1, "t": float(k + 1),
                                             "pos": [0.0] * 16, "active": [True] * 8}),
                              attachment=MARK)
            puts += 6
            time.sleep(0.02)
        del subs
    print(json.dumps({"puts": puts, "received": received, "peers": peers,
                      "last_tick": ticks[0]}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
