"""Digests of run records, to show that a change leaves them byte-identical.

For paper_static, paper_dynamic and acoustic_static, seeds 0-2, it writes
one in-process record (`auvhunt run`) and one launched record (`auvhunt
launch`, 11 processes over Zenoh) and prints a sha256 prefix of each: of the
whole file in-process, of the header and the ticks when launched (its footer
holds wall-clock stamps), and of what a reader sees (``view``: the header
and every tick as this tree's ``Record.read`` gives them, each fate a row of
its own), which compares records across a change of the file's form. It
drives the command line, so the same script measures any commit:
``--auvhunt OTHER_TREE/.venv/bin/auvhunt``.

Usage: python benchmarks/records.py [--auvhunt PATH] [--out DIR]
"""

from __future__ import annotations

import argparse
import hashlib
import io
import subprocess
import sys
import tempfile
from pathlib import Path

import msgpack

from auvhunt.engine.record import Record

ROOT = Path(__file__).resolve().parents[1]
CASES = ("paper_static", "paper_dynamic", "acoustic_static")


def digests(path: Path) -> tuple[str, str]:
    """(whole file, header and ticks without the footer), 16 hex digits each."""
    data = path.read_bytes()
    body = b"".join(msgpack.packb(o) for o in msgpack.Unpacker(io.BytesIO(data), raw=False)
                    if not (isinstance(o, dict) and "footer" in o))
    return hashlib.sha256(data).hexdigest()[:16], hashlib.sha256(body).hexdigest()[:16]


def view_digest(path: Path) -> str:
    """What a reader sees: header and ticks as read, each fate expanded."""
    rec = Record.read(path)
    objs = [rec.header, *({**t.record(), "fates": [list(f) for f in t.fates]}
                          for t in rec.ticks)]
    return hashlib.sha256(b"".join(msgpack.packb(o) for o in objs)).hexdigest()[:16]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--auvhunt", default=str(Path(sys.executable).with_name("auvhunt")),
                    help="the auvhunt command of the tree to measure")
    ap.add_argument("--out", help="keep the records here (default: a temporary folder)")
    args = ap.parse_args()
    tree = Path(args.auvhunt).resolve().parents[2]  # TREE/.venv/bin/auvhunt
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(args.out or tmp)
        print("| scenario | seed | in-process (file) | launched (header + ticks) | equal "
              "| view |")
        print("|---|---|---|---|---|---|")
        for name in CASES:
            for seed in (0, 1, 2):
                rows = []
                for cmd in ("run", "launch"):
                    where = out / f"{cmd}-{name}-{seed}"
                    subprocess.run([args.auvhunt, cmd, f"scenarios/{name}.toml", "--seed",
                                    str(seed), "--out", str(where)], cwd=tree, check=True,
                                   capture_output=True, timeout=600)
                    rows.append((*digests(where / "record.msgpack"),
                                 view_digest(where / "record.msgpack")))
                (local, local_body, view), (_, fleet_body, fleet_view) = rows
                same = local_body == fleet_body and view == fleet_view
                print(f"| {name} | {seed} | {local} | {fleet_body} | "
                      f"{'yes' if same else 'NO'} | {view} |", flush=True)


if __name__ == "__main__":
    main()
