"""Benchmark: what one message costs between two Zenoh processes, by how a
sample reaches the Python code that waits for it.

Two processes on loopback (Zenoh peer mode, one worker per runtime pool as
the launcher gives every node) play ping-pong with 600-byte payloads: the
ping puts, the echo answers, the ping waits for the answer. Each hand-off is
one way for a subscriber's sample to reach the waiting (main) thread:

- ``queue``: a Python callback (zenoh-python runs it on a Python thread of
  its own) puts the sample on a ``queue.Queue``; the main thread waits on it;
- ``simple``: the same with a ``queue.SimpleQueue`` (fleet/bus.py);
- ``direct``: the callback runs on Zenoh's own receiving thread
  (``Callback(..., indirect=False)``), into a ``SimpleQueue``;
- ``fifo``: no callback: the main thread blocks in the subscriber's
  ``FifoChannel.recv()``;
- ``spin``: the main thread polls the channel (``try_recv()``) instead of
  blocking.

Two more rows vary the link and the publisher with the ``simple`` hand-off:
``unix``, a Unix-socket link (``unixsock-stream``) instead of TCP on
loopback; ``lazy``, publishers without ``express`` (Zenoh may batch).

Prints, per hand-off, the round trip's wall time, the time the ping spends
inside ``Publisher.put`` and the CPU each process spends per round trip
(all its threads), best of the rounds, alternating.
Usage: python benchmarks/handoff.py [--trips N] [--rounds R]
       [--modes queue,simple,direct,fifo,spin,unix,lazy]
"""

from __future__ import annotations

import argparse
import json
import os
import queue
import resource
import shutil
import subprocess
import sys
import time
from collections.abc import Callable
from typing import Any

MODES = ("queue", "simple", "direct", "fifo", "spin", "unix", "lazy")
PAYLOAD = b"x" * 600
WARM = 200  # round trips before the measured ones
# the launcher's pools (fleet/launcher.py: ZENOH_RUNTIME_SMALL)
RUNTIME = ("(app: (worker_threads: 1), acc: (worker_threads: 1), tx: (worker_threads: 1), "
           "rx: (worker_threads: 1), net: (worker_threads: 1))")


def cpu_s() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def peer_session(endpoint: str, listen: bool) -> Any:
    """A Zenoh peer session that listens on (or connects to) ``endpoint``
    only, no scouting."""
    import zenoh

    conf = zenoh.Config()
    conf.insert_json5("mode", '"peer"')
    conf.insert_json5("scouting/multicast/enabled", "false")
    where = "listen/endpoints" if listen else "connect/endpoints"
    conf.insert_json5(where, json.dumps([endpoint]))
    return zenoh.open(conf)


def side(role: str, mode: str, endpoint: str, trips: int) -> None:
    """One process of the pair: ``ping`` listens, ``echo`` connects."""
    import zenoh

    session = peer_session(endpoint, listen=role == "ping")
    mine, theirs = ("hb/ping", "hb/echo") if role == "ping" else ("hb/echo", "hb/ping")
    pub = session.declare_publisher(mine, congestion_control=zenoh.CongestionControl.BLOCK,
                                    reliability=zenoh.Reliability.RELIABLE,
                                    express=mode != "lazy")
    get: Callable[[], bytes]
    if mode in ("fifo", "spin"):
        sub = session.declare_subscriber(theirs, zenoh.handlers.FifoChannel(64))

        def get() -> bytes:
            if mode == "fifo":
                return sub.recv().payload.to_bytes()
            until = time.monotonic() + 30.0  # as the queues' wait
            while time.monotonic() < until:  # spin
                got = sub.try_recv()
                if got is not None:
                    return got.payload.to_bytes()
            raise SystemExit("spin: no answer within 30 s")
    else:
        q: queue.Queue[bytes] | queue.SimpleQueue[bytes] = (
            queue.Queue() if mode == "queue" else queue.SimpleQueue())

        def cb(sample: zenoh.Sample) -> None:
            q.put(sample.payload.to_bytes())
        handler = zenoh.handlers.Callback(cb, indirect=mode != "direct")
        sub = session.declare_subscriber(theirs, handler)
        get = lambda: q.get(timeout=30.0)  # noqa: E731
    deadline = time.monotonic() + 20.0
    while not pub.matching_status.matching:  # type: ignore[attr-defined]
        if time.monotonic() > deadline:
            raise SystemExit(f"{role}: no peer within 20 s")
        time.sleep(0.01)
    time.sleep(0.3)  # the other side's publisher matches too
    if role == "ping":
        for _ in range(WARM):
            pub.put(PAYLOAD)
            get()
        c0, t0, in_put = cpu_s(), time.perf_counter(), 0.0
        for _ in range(trips):
            t = time.perf_counter()
            pub.put(PAYLOAD)
            in_put += time.perf_counter() - t
            get()
        wall, cpu = time.perf_counter() - t0, cpu_s() - c0
        pub.put(b"stop")
        print(json.dumps({"rtt_us": 1e6 * wall / trips, "cpu_us": 1e6 * cpu / trips,
                          "put_us": 1e6 * in_put / trips}))
    else:
        n, c0 = 0, 0.0
        while get() != b"stop":
            n += 1
            if n == WARM + 1:
                c0 = cpu_s()
            pub.put(PAYLOAD)
        print(json.dumps({"cpu_us": 1e6 * (cpu_s() - c0) / max(1, n - WARM)}))
    session.close()


def pair(mode: str, trips: int) -> dict[str, float]:
    """One ping-pong of ``trips`` round trips between two fresh processes."""
    import tempfile

    from auvhunt.fleet.endpoints import free_port

    endpoint, folder = f"tcp/127.0.0.1:{free_port()}", ""
    if mode == "unix":
        folder = tempfile.mkdtemp(prefix="handoff-")
        endpoint = f"unixsock-stream/{folder}/link.sock"
    env = {**os.environ, "ZENOH_RUNTIME": RUNTIME}
    me = [sys.executable, __file__, "--side"]
    procs: list[subprocess.Popen[str]] = []
    try:
        ping = subprocess.Popen([*me, "ping", mode, endpoint, str(trips)], env=env,
                                stdout=subprocess.PIPE, text=True)
        procs.append(ping)
        time.sleep(0.3)
        echo = subprocess.Popen([*me, "echo", mode, endpoint, str(trips)], env=env,
                                stdout=subprocess.PIPE, text=True)
        procs.append(echo)
        out_ping, _ = ping.communicate(timeout=120)
        out_echo, _ = echo.communicate(timeout=30)
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
                p.wait()
        if folder:
            shutil.rmtree(folder, ignore_errors=True)
    a, b = json.loads(out_ping), json.loads(out_echo)
    return {"rtt_us": a["rtt_us"], "put_us": a["put_us"], "ping_cpu_us": a["cpu_us"],
            "echo_cpu_us": b["cpu_us"]}


def main() -> int:
    if len(sys.argv) > 1 and sys.argv[1] == "--side":
        side(sys.argv[2], sys.argv[3], sys.argv[4], int(sys.argv[5]))
        return 0
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trips", type=int, default=5000)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--modes", default=",".join(MODES))
    args = ap.parse_args()
    modes = args.modes.split(",")
    if bad := [m for m in modes if m not in MODES]:
        ap.error(f"--modes: unknown {', '.join(bad)} (known: {', '.join(MODES)})")
    best: dict[str, dict[str, float]] = {}
    for r in range(args.rounds):
        for mode in modes:
            got = pair(mode, args.trips)
            print(f"round {r + 1}, {mode}: round trip {got['rtt_us']:.0f} us (put "
                  f"{got['put_us']:.0f}), CPU per round "
                  f"trip {got['ping_cpu_us']:.0f} us (ping) and {got['echo_cpu_us']:.0f} us "
                  "(echo)", flush=True)
            old = best.get(mode)
            best[mode] = got if old is None or got["rtt_us"] < old["rtt_us"] else old
    ref = best[modes[0]]
    print(f"\nbest of {args.rounds} rounds, {args.trips} round trips each:\n")
    print(f"| hand-off | round trip us | in put us | CPU us per round trip (ping, echo) "
          f"| round trip / {modes[0]} | CPU / {modes[0]} |")
    print("|---|---|---|---|---|---|")
    for mode in modes:
        b = best[mode]
        cpu, ref_cpu = b["ping_cpu_us"] + b["echo_cpu_us"], ref["ping_cpu_us"] + ref["echo_cpu_us"]
        print(f"| {mode} | {b['rtt_us']:.0f} | {b['put_us']:.0f} | {b['ping_cpu_us']:.0f}, "
              f"{b['echo_cpu_us']:.0f} "
              f"| {b['rtt_us'] / ref['rtt_us']:.2f} | {cpu / ref_cpu:.2f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
