"""The world watch without a network: a node's view of whether the world is
still there, fed samples and times as its bus would (no Zenoh session)."""

from __future__ import annotations

import msgpack
import pytest

from auvhunt.fleet.log import NodeError
from auvhunt.fleet.watch import WORLD_GONE_GRACE_S, WorldWatch

BASE = "auvhunt/r1"


def _end_sample(kind: str = "end", tag: str = "ctl") -> tuple[str, str, bytes, bool]:
    return (tag, f"{BASE}/ctl", msgpack.packb({"type": kind}), False)


def _watch() -> tuple[WorldWatch, list[int]]:
    foreign: list[int] = []
    return WorldWatch(False, lambda: foreign.append(1)), foreign


def test_a_world_that_never_comes_is_named_at_the_start_timeout() -> None:
    w, _ = _watch()
    w.expect(20.0)
    assert w.wait_until(0.0, 60.0, None) == 20.0
    with pytest.raises(NodeError, match="nobody there"):
        w.on_silence(20.0, None, lambda: "nobody there", "stalled")
    assert w.on_sample(("world_here", f"{BASE}/alive/world/0", b"", False), 1.0) is None
    assert w.wait_until(1.0, 60.0, 5.0) == 5.0 and w.on_silence(5.0, 5.0, str, "stalled")
    with pytest.raises(NodeError, match="stalled"):
        w.on_silence(60.0, None, str, "stalled")


def test_an_unsigned_end_counts_once_the_worlds_token_goes() -> None:
    w, foreign = _watch()
    w.on_sample(("world_here", "", b"", False), 0.0)
    assert w.on_sample(_end_sample(), 1.0) is None  # held: is it the world's?
    assert w.wait_until(1.5, 60.0, None) == 1.0 + WORLD_GONE_GRACE_S
    got = w.on_sample(("world_gone", "", b"", True), 1.6)
    assert got is not None and got[0] == "ctl" and w.ended and foreign == []
    # after the end the world's going is the normal end: no error
    assert w.wait_until(10.0, 60.0, None) == 60.0


def test_an_end_the_world_did_not_send_is_foreign() -> None:
    w, foreign = _watch()
    w.on_sample(("world_here", "", b"", False), 0.0)
    w.on_sample(_end_sample(), 1.0)
    w.on_sample(_end_sample("abort"), 1.5)  # the latest is held, the first is foreign
    assert foreign == [1]
    w.wait_until(1.5 + WORLD_GONE_GRACE_S, 60.0, None)  # the world stayed: foreign too
    assert foreign == [1, 1] and w.ending is None and not w.ended
    assert w.on_sample(("rec", "", b"x", False), 4.0) == ("rec", "", b"x", False)


def test_a_world_that_vanishes_before_its_end_ends_the_node() -> None:
    w, _ = _watch()
    w.on_sample(("world_here", "", b"", False), 0.0)
    assert w.on_sample(("world_gone", "", b"", True), 5.0) is None
    assert w.wait_until(6.0, 60.0, None) == 5.0 + WORLD_GONE_GRACE_S
    assert not w.on_silence(6.0, None, str, "stalled")  # within the grace: wait on
    with pytest.raises(NodeError, match="vanished before the end"):
        w.wait_until(5.0 + WORLD_GONE_GRACE_S, 60.0, None)
    # its 'end' within the grace (it overtook the token): the normal end
    w2, _ = _watch()
    w2.on_sample(("world_gone", "", b"", True), 5.0)
    got = w2.on_sample(_end_sample(), 6.0)
    assert got is not None and w2.ended


def test_an_agent_waits_for_a_world_it_cannot_reach_and_goes_on_when_it_returns() -> None:
    """A link cut: the world's host is unreachable once the grace is over, so
    the agent waits up to ``away_s``; the world's token back, it goes on;
    a world whose port is refused (its process gone) ends it at the grace."""
    asked: list[int] = []

    def unreachable() -> bool:
        asked.append(1)
        return True
    w = WorldWatch(False, lambda: None, away_s=30.0, may_return=unreachable)
    w.on_sample(("world_here", "", b"", False), 0.0)
    w.on_sample(("world_gone", "", b"", True), 5.0)
    assert w.wait_until(6.0, 100.0, None) == 5.0 + WORLD_GONE_GRACE_S and not asked
    assert w.wait_until(5.0 + WORLD_GONE_GRACE_S, 100.0, None) == 35.0 and asked == [1]
    assert not w.on_silence(20.0, None, str, "stalled")  # waiting on
    w.on_sample(("world_here", "", b"", False), 21.0)  # the link is back
    assert w.wait_until(22.0, 100.0, None) == 100.0 and w.gone_at is None
    w.on_sample(("world_gone", "", b"", True), 50.0)
    with pytest.raises(NodeError, match=r"waited 30 s for it to come back; if this node's "
                       r"link was cut, the world may have lost it and ended the run without "
                       r"it: see the world's log\)"):
        w.wait_until(80.0, 200.0, None)
    gone = WorldWatch(False, lambda: None, away_s=30.0, may_return=lambda: False)
    gone.on_sample(("world_gone", "", b"", True), 5.0)
    with pytest.raises(NodeError, match=r"vanished before the end of the run$"):
        gone.on_silence(5.0 + WORLD_GONE_GRACE_S, None, str, "stalled")


def test_a_signed_end_is_the_worlds_at_once() -> None:
    w, foreign = _watch()
    got = w.on_sample(_end_sample(tag="ctl_signed"), 1.0)
    assert got is not None and got[0] == "ctl" and w.ended and foreign == []
    start = w.on_sample(("ctl", "", msgpack.packb({"type": "start"}), False), 1.0)
    assert start is not None  # not an end: passed on
