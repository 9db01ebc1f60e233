"""Messages: msgpack round trips, sizes, and rejection of malformed payloads."""

from __future__ import annotations

import msgpack
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from auvhunt.messages import Command, MessageError, Observation, Packet, TargetFix, make_packet

i16 = st.integers(-30000, 30000)


@given(sender=st.integers(0, 255), seq=st.integers(0, 2**20), t=st.integers(0, 10**7),
       p=st.tuples(i16, i16), v=st.tuples(i16, i16), tp=st.tuples(i16, i16),
       tv=st.tuples(i16, i16), tms=st.integers(-1, 10**7), sigma=st.integers(0, 100000))
def test_packet_round_trip(sender, seq, t, p, v, tp, tv, tms, sigma) -> None:
    pk = Packet(sender, seq, t, p, v, tp, tv, tms, sigma)
    assert Packet.from_wire(pk.to_wire()) == pk


def test_default_state_packet_fits_64_bytes() -> None:
    fix = TargetFix(np.array([112.34, 98.76]), np.array([1.2, -0.9]), 63.0, 0.35)
    pk = make_packet(7, 99, 64.0, np.array([103.21, 91.05]), np.array([2.91, -0.44]), fix)
    # 13 msgpack integers: a 100-step mission over a 300 m field
    assert pk.size_bytes <= 40
    worst = make_packet(255, 65535, 3600.0, np.array([-3000.0, 3000.0]),
                        np.array([-3.0, 3.0]), TargetFix(np.array([-3000.0, 3000.0]),
                                                         np.array([-3.0, 3.0]), 3600.0, 500.0))
    assert worst.size_bytes <= 64


@pytest.mark.parametrize("payload", [b"", b"\xc1", msgpack.packb([1, 2, 3]),
                                     msgpack.packb([1.5] * 13), msgpack.packb({"a": 1}),
                                     msgpack.packb([-1] + [0] * 12),
                                     msgpack.packb([True] + [0] * 12),
                                     msgpack.packb([0] * 12 + [None]),
                                     msgpack.packb([0] * 14)])
def test_packet_rejects_malformed(payload: bytes) -> None:
    with pytest.raises(MessageError):
        Packet.from_wire(payload)


def test_observation_and_command_round_trip() -> None:
    obs = Observation(3, 12, 12.0, np.array([1.5, 2.5]), np.array([0.1, -0.2]),
                      np.array([[80.0, 70.0], [80.0, 90.0]]), np.zeros((2, 2)),
                      TargetFix(np.array([100.0, 110.0]), np.array([-0.3, -0.5]), 12.0))
    back = Observation.from_wire(obs.to_wire())
    assert back.agent == 3 and back.tick == 12
    assert np.array_equal(back.obstacles_m, obs.obstacles_m)
    assert back.target is not None and np.array_equal(back.target.pos_m, obs.target.pos_m)
    cmd = Command(3, 12, (0.25, -1.5))
    assert Command.from_wire(cmd.to_wire()) == cmd
    with pytest.raises(MessageError):
        Command.from_wire(msgpack.packb([3, 12, float("nan"), 0.0]))
    with pytest.raises(MessageError):
        Observation.from_wire(msgpack.packb([3, 12, 1.0, [1.0], [0.0, 0.0], [], [], None,
                                             None]))


def test_observation_with_contacts_round_trips_and_rejects_bad_ones() -> None:
    from auvhunt.messages import Contacts

    con = Contacts([(3.0, 4.0, 1.0, 0.0, 0.5), (80.0, 70.0, 0.0, 0.0, 2.0)])
    obs = Observation(1, 5, 5.0, np.zeros(2), np.zeros(2), np.zeros((0, 2)), np.zeros((0, 2)),
                      None, con)
    back = Observation.from_wire(obs.to_wire())
    assert back.contacts is not None and len(back.contacts) == 2
    for a, b in ((back.contacts.pos_m, con.pos_m), (back.contacts.vel_mps, con.vel_mps),
                 (back.contacts.radius_m, con.radius_m)):
        assert np.array_equal(a, b)
    good = msgpack.unpackb(obs.to_wire())
    assert back.contacts.rows == con.rows
    for bad in ([3.0, 4.0, 1.0, 0.0],                           # four numbers, not five
                [3.0, 4.0, 1.0, 0.0, -0.5],                     # a negative radius
                [3.0, float("nan"), 1.0, 0.0, 0.5],             # not finite
                "contacts"):
        with pytest.raises(MessageError):
            Observation.from_wire(msgpack.packb([*good[:8], bad]))


def test_an_observation_with_a_value_that_is_not_a_finite_number_is_refused() -> None:
    """The position, velocity, obstacles and target fix are each checked:
    NaN, either infinity, a string, a nested list or nil are refused by
    field name; ints are taken as floats."""
    obs = Observation(1, 5, 5.0, np.zeros(2), np.zeros(2), np.array([[80.0, 70.0]]),
                      np.zeros((1, 2)), TargetFix(np.array([1.0, 2.0]), np.zeros(2), 4.0, 0.1))
    good = msgpack.unpackb(obs.to_wire())
    for field, name in ((3, "pos"), (4, "vel"), (5, "obstacles"), (7, "target")):
        for bad in (float("nan"), float("inf"), -float("inf"), "x", [1.0], None):
            wire = list(good)
            wire[field] = [bad, *good[field][1:]]
            with pytest.raises(MessageError, match=f"observation.{name}"):
                Observation.from_wire(msgpack.packb(wire))
    ints = list(good)
    ints[3] = [1, 2]
    assert Observation.from_wire(msgpack.packb(ints)).pos_m.tolist() == [1.0, 2.0]


def test_inbox_outbox_and_command_with_belief_round_trip() -> None:
    from auvhunt.messages import Inbox, Outbox
    p = make_packet(1, 2, 3.0, np.array([1.0, 2.0]), np.zeros(2), None)
    for cls in (Inbox, Outbox):
        box = cls(1, 7, [p, p])
        back = cls.from_wire(box.to_wire())
        assert back == box and type(back) is cls
    cmd = Command(2, 9, (0.5, -0.25), 1.5e-5, [[[1, 3.0, 4.0]], [100.0, 110.0]])
    assert Command.from_wire(cmd.to_wire()) == cmd
    for bad in (msgpack.packb([1, 7, [b"junk"]]), msgpack.packb([1, -1, []]),
                msgpack.packb([1, 7, "x"])):
        with pytest.raises(MessageError):
            Inbox.from_wire(bad)
    with pytest.raises(MessageError):
        Command.from_wire(msgpack.packb([2, 9, 0.5, 0.5, 0.0, [[[1, "x", 4.0]], []]]))


@pytest.mark.parametrize("fields", [
    [3, 12, 0.1, 0.2, 0.0, None],                         # no belief at all (crashed metrics)
    [3, 12, 0.1, 0.2, 0.0, [[[8, 1.0, 2.0]], []]],        # a neighbour the fleet lacks
    [3, 12, 0.1, 0.2, 0.0, [[[-1, 1.0, 2.0]], []]],       # negative id: numpy would wrap it
    [3, 12, 0.1, 0.2, -1.0, [[], []]],                    # negative compute time
    [8, 12, 0.1, 0.2, 0.0, [[], []]],                     # an agent the fleet lacks
    [3, -1, 0.1, 0.2, 0.0, [[], []]],                     # negative tick
    [3, 12, 0.1, 0.2, 0.0, [[], [1.0]]],                  # half a target
])
def test_command_fields_are_checked_against_the_fleet(fields: list) -> None:
    with pytest.raises(MessageError):
        Command.from_wire(msgpack.packb(fields), n_agents=8)


def test_a_command_without_belief_says_it_believes_nothing() -> None:
    cmd = Command(3, 12, (0.25, -1.5))
    assert cmd.belief == [[], []]
    assert Command.from_wire(cmd.to_wire(), n_agents=8) == cmd


def test_a_packet_is_packed_and_decoded_once_for_all_its_inboxes() -> None:
    from auvhunt.messages import Inbox, inbox_wire

    senders = [Packet(i, 7, 10 * i, (i, -i), (1, 2), (3, 4), (5, 6), -1, 0) for i in range(6)]
    boxes = {a: [p for p in senders if p.sender != a] for a in range(6)}
    packed: dict[int, bytes] = {}
    wires = {a: inbox_wire(a, 7, ps, packed) for a, ps in boxes.items()}
    # the same bytes as each inbox packed on its own, each packet packed once
    assert wires == {a: inbox_wire(a, 7, ps) for a, ps in boxes.items()}
    assert packed == {id(p): p.to_wire() for p in senders}
    known: dict[bytes, Packet] = {}
    got = {a: Inbox.from_wire(w, known) for a, w in wires.items()}
    assert all(got[a].packets == boxes[a] for a in got)
    assert len(known) == len(senders)  # one packet per sender, shared by its receivers
    first = {p.sender: p for p in got[0].packets}
    assert all(p is first[p.sender] for p in got[5].packets if p.sender in first)
    # bytes refused are not kept: refused again
    bad = msgpack.packb([1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, True])
    for _ in range(2):
        with pytest.raises(MessageError):
            Packet.from_wire(bad, known)
    assert bad not in known
