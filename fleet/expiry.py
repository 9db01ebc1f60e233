"""When a secure node's certificates stop being valid, by this machine's clock.

Zenoh closes a TLS link when the peer's certificate expires
(``close_link_on_expiration``), and a node without links is cut off from the
run. Two things follow here. ``expiry_note`` names, for an error that a
node vanished, the first certificate of the folder that has expired (the
likely cause). ``CertClock`` is a node's own deadline: once its certificate
or the fleet's CA has expired, its node ends with an error naming the file
and the clock, rather than going on with links that Zenoh may close at any
moment (a link whose closing was delayed was seen to keep part of a fleet
running past the expiry).
"""

from __future__ import annotations

import datetime as dt
import math
import time
from pathlib import Path

__all__ = ["CertClock", "expiry_note", "renew_advice"]


def renew_advice(folder: Path) -> str:
    """How to make new certificates for ``folder``: there, if it holds the
    fleet's CA key; else where that key is (run here, ``certs --force``
    would make another CA, which the other hosts do not trust)."""
    if (folder / "ca.key").is_file():
        return f"make new ones with auvhunt certs {folder} --force"
    return ("make new ones with auvhunt certs --force in the folder that holds the fleet's "
            f"ca.key (not here: {folder} has none, and a new CA would shut this host out) "
            "and copy each host its files")


def _expired(path: Path, folder: Path, when: dt.datetime, now: dt.datetime,
             so: str = "") -> str:
    return (f"{path.name} in {folder} expired at {when:%Y-%m-%d %H:%M:%S} UTC (this "
            f"machine's clock says {now:%Y-%m-%d %H:%M:%S} UTC), and an expired certificate "
            f"closes its links{so}: {renew_advice(folder)}, or check the clock")


def expiry_note(folder: Path) -> str:
    """'': no certificate of ``folder`` has expired; otherwise a clause naming
    the first that has and when, with this machine's clock (links drop when
    a certificate expires: the cause of a node that vanished mid-run)."""
    from cryptography import x509

    now = dt.datetime.now(dt.UTC)
    for path in sorted(folder.glob("*.pem")):
        try:
            cert = x509.load_pem_x509_certificate(path.read_bytes())
        except ValueError:
            continue
        if now > cert.not_valid_after_utc:
            return "; " + _expired(path, folder, cert.not_valid_after_utc, now)
    return ""


class CertClock:
    """The moment (``time.monotonic``) a node's own certificate or the fleet's
    CA expires, whichever comes first; never in plain mode (``folder`` None).
    Read once: the files were checked before the session opened."""

    def __init__(self, folder: str | None, cn: str) -> None:
        self.at = math.inf
        self.folder = None if folder is None else Path(folder)
        if self.folder is None:
            return
        from cryptography import x509

        ends = []
        for path in (self.folder / f"{cn}.pem", self.folder / "ca.pem"):
            try:
                cert = x509.load_pem_x509_certificate(path.read_bytes())
            except (OSError, ValueError):
                continue  # checked already by secure.check_identity where it matters
            ends.append((cert.not_valid_after_utc, path))
        if ends:
            self.when, self.path = min(ends, key=lambda e: e[0])  # on a tie its own
            left = (self.when - dt.datetime.now(dt.UTC)).total_seconds()
            self.at = time.monotonic() + left

    def error(self) -> str:
        """Why the node ends now that ``at`` has come."""
        assert self.folder is not None
        what = "the fleet's CA" if self.path.name == "ca.pem" else "this node's certificate"
        return f"{what} " + _expired(self.path, self.folder, self.when,
                                     dt.datetime.now(dt.UTC), ", so the node leaves the run")
