"""The pieces of the MAVLink stack (scc.mavlink): outbox, receiver and its counters, node,
signing refusals, the Zenoh link's datagrams, and the order of the CC's builders."""
from __future__ import annotations

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from cc.links import together
from scc.mavlink import commands, ids, ranging, setpoints
from scc.mavlink.node import Node, make_mav
from scc.mavlink.outbox import Outbox, OutboxError, outbox_of
from scc.mavlink.receive import PARSE_ERRORS, Receiver
from scc.mavlink.signing import key_of
from scc.mavlink.zenoh import MavZenoh
from tests.test_mavlink import craft_v2_frame, sent

KEY, OTHER_KEY = key_of("the vehicle's passphrase"), key_of("someone else's passphrase")


def arm_frame(node: Node, target: int = 3) -> bytes:
    return sent(node, commands.send_arm, target, True)


def refused(rx: Receiver) -> dict[str, int]:
    """The receiver's non-zero counters."""
    return {name: n for name, n in rx.counters.items() if n}


# --- outbox ------------------------------------------------------------------------------------

def test_outbox_gives_each_frame_once_in_packing_order():
    node = Node(255, 190)
    commands.send_arm(node.mav, 3, True)
    setpoints.send_accel_target(node.mav, 3, 100, 0.5, 0.0)
    first = node.take()
    assert [m.get_type() for f in first for m in Receiver(make_mav(1, 1)).feed(f)] == [
        "COMMAND_LONG", "SET_POSITION_TARGET_LOCAL_NED"]
    assert [m.get_seq() for f in first for m in Receiver(make_mav(1, 1)).feed(f)] == [0, 1]
    assert node.take() == [] and node.take_bytes() == b""        # nothing is sent twice
    commands.send_arm(node.mav, 3, False)
    (again,) = node.take()
    assert Receiver(make_mav(1, 1)).feed(again)[0].get_seq() == 2


def test_outbox_of_names_a_mavlink_object_that_writes_elsewhere():
    mav = mavlink2.MAVLink(None, srcSystem=7, srcComponent=1)
    with pytest.raises(OutboxError, match=r"\(7, 1\) writes to NoneType, not an Outbox"):
        outbox_of(mav)
    assert isinstance(outbox_of(make_mav(7, 1)), Outbox)


# --- receiver: what is refused, and why --------------------------------------------------------

def test_a_bad_frame_does_not_take_the_good_one_after_it():
    good = arm_frame(Node(255, 190))
    bad_crc = bytearray(arm_frame(Node(255, 190)))
    bad_crc[-1] ^= 0xFF
    rx = Receiver(make_mav(3, 1))
    msgs = rx.feed(bytes(bad_crc) + good)
    assert [m.get_type() for m in msgs] == ["COMMAND_LONG"]
    assert refused(rx) == {"bad_crc": 1}
    assert [m.get_type() for m in rx.feed(b"\x00junk" + good)] == ["COMMAND_LONG"]
    assert refused(rx) == {"bad_crc": 1, "bad_frame": 1}


def test_a_truncated_frame_is_never_accepted_and_counted_once():
    frame = arm_frame(Node(255, 190))
    rx = Receiver(make_mav(3, 1))
    assert rx.feed(frame[:-1]) == []
    assert refused(rx) == {"bad_frame": 1} and rx.received == 0
    assert len(rx.feed(frame)) == 1                             # the next datagram is whole


def test_a_stream_keeps_a_partial_frame_for_the_next_read():
    first = arm_frame(Node(255, 190))
    frames, cut = first + arm_frame(Node(255, 190)), len(first) + 10
    rx = Receiver(make_mav(3, 1), datagram=False)
    assert len(rx.feed(frames[:cut])) == 1 and len(rx.feed(frames[cut:])) == 1
    assert refused(rx) == {}


def test_unknown_ids_are_counted_or_kept_for_forwarding():
    unknown = craft_v2_frame(60000, b"\x01\x02\x03\x04", crc_extra=0)
    counting, keeping = Receiver(make_mav(3, 1)), Receiver(make_mav(3, 1), keep_unknown=True)
    assert counting.feed(unknown) == [] and refused(counting) == {"unknown_id": 1}
    (kept,) = keeping.feed(unknown)
    assert bytes(kept.get_msgbuf()) == unknown and refused(keeping) == {}


def test_a_mavlink_object_of_another_dialect_module_is_classified_alike():
    """mavutil's default dialect (v1.0 'all') has classes of its own for bad data."""
    mav = mavutil.mavlink.MAVLink(None)
    mav.robust_parsing = True                                           # as mavutil connections
    rx = Receiver(mav)
    bad = bytearray(arm_frame(Node(255, 190)))
    bad[-1] ^= 0xFF
    assert rx.feed(bytes(bad)) == [] and refused(rx) == {"bad_crc": 1}


def signed_pair() -> tuple[Node, Node]:
    cc, vehicle = Node(255, 190), Node(3, 1)
    cc.sign(KEY)
    vehicle.sign(KEY)
    return cc, vehicle


def test_signing_refusals_are_counted_by_their_reason_never_as_crc_or_framing():
    cc, vehicle = signed_pair()
    unsigned_cc, stranger = Node(255, 190), Node(255, 190)
    stranger.sign(OTHER_KEY)
    first = arm_frame(cc)
    assert len(vehicle.parse(first)) == 1
    assert vehicle.parse(first) == []                               # replayed
    assert vehicle.parse(arm_frame(unsigned_cc)) == []              # unsigned
    assert vehicle.parse(arm_frame(stranger)) == []                 # wrong key
    assert {n: c for n, c in vehicle.counters.items() if c} == {
        "replayed": 1, "unsigned": 1, "bad_signature": 1}
    assert len(vehicle.parse(arm_frame(cc))) == 1                   # the genuine sender goes on
    assert set(vehicle.counters) == set(PARSE_ERRORS)


def _parsed_state(rx: Receiver, msgs: list) -> tuple:
    """What a feed gave and every counter it moved (the receiver's and pymavlink's)."""
    mav, signing = rx.mav, rx.mav.signing
    return ([(m.get_type(), bytes(m.get_msgbuf()), m.get_seq(), m.get_srcSystem()) for m in msgs],
            rx.counters, rx.received, mav.total_packets_received, mav.total_bytes_received,
            mav.total_receive_errors, mav.buf_len(), dict(signing.stream_timestamps),
            signing.timestamp, signing.goodsig_count, signing.badsig_count, signing.sig_count)


@pytest.mark.parametrize("signed", [True, False])
def test_whole_frames_decoded_at_once_give_what_the_byte_parser_gives(signed, monkeypatch):
    """Receiver.feed cuts a datagram of whole MAVLink 2 frames at their lengths and decodes
    each; it must give the messages, refusals and counters pymavlink's parse_buffer gives, on
    good datagrams and on every kind of damage (random byte flips, cuts, junk, MAVLink 1,
    unknown ids, replays, other keys)."""
    import random

    from scc.mavlink import receive
    rng = random.Random(7)
    sender, stranger = Node(255, 190), Node(255, 190)
    fast, slow = Receiver(make_mav(3, 1)), Receiver(make_mav(3, 1))
    if signed:
        for node in (sender, stranger):
            node.sign(KEY if node is sender else OTHER_KEY)
        from scc.mavlink.signing import now_timestamp, secure
        start = now_timestamp()                      # one signing clock for both receivers
        for rx in (fast, slow):
            secure(rx.mav, KEY, timestamp=start)
    v1 = Node(255, 190)

    def datagram() -> bytes:
        for _ in range(rng.randint(1, 4)):
            pick = rng.random()
            if pick < 0.5:
                setpoints.send_accel_target(sender.mav, 3, rng.randint(0, 10**6), 0.5, -0.25)
            elif pick < 0.8:
                commands.send_arm(sender.mav, 3, True)
            else:
                commands.send_arm(stranger.mav, 3, True)
                sender.mav.file.frames.extend(stranger.take())
        data = bytearray(sender.take_bytes())
        kind = rng.random()
        if kind < 0.15:
            data[rng.randrange(len(data))] ^= 1 << rng.randrange(8)
        elif kind < 0.25:
            data = data[:rng.randrange(len(data))]
        elif kind < 0.3:
            data = bytearray(b"\x00junk") + data
        elif kind < 0.35:
            v1.mav.send(v1.mav.command_long_encode(3, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0),
                        force_mavlink1=True)
            data += v1.take_bytes()
        elif kind < 0.4:
            data += craft_v2_frame(60000, b"\x01\x02\x03\x04", crc_extra=0)
        elif kind < 0.45:
            data[2] |= 0x02                                   # an incompat flag nobody knows
        return bytes(data)

    sent_before: list[bytes] = []
    for _ in range(400):
        data = datagram() if not sent_before or rng.random() > 0.1 else rng.choice(sent_before)
        sent_before.append(data)
        got_fast = fast.feed(data)
        with monkeypatch.context() as m:
            m.setattr(receive, "whole_frames", lambda data: None)
            got_slow = slow.feed(data)
        assert _parsed_state(fast, got_fast) == _parsed_state(slow, got_slow)
    assert fast.received > 100 and sum(fast.counters.values()) > 50


def test_mavlink1_is_refused_on_a_signed_link():
    cc, vehicle = signed_pair()
    v1 = Node(255, 190)
    v1.mav.send(v1.mav.command_long_encode(3, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0), force_mavlink1=True)
    (frame,) = v1.take()
    assert frame[0] == 0xFE
    assert vehicle.parse(frame) == [] and vehicle.counters["unsigned"] == 1


def test_a_node_signs_what_it_sends_and_its_replies_parse_at_the_sender():
    cc, vehicle = signed_pair()
    (request,) = vehicle.parse(sent(cc, commands.send_request_sensing, 3, 1200))
    commands.send_command_ack(vehicle.mav, request.command, 0, 255, 190)
    (ack,) = cc.parse(vehicle.take_bytes())
    assert ack.get_type() == "COMMAND_ACK" and ack._signed
    assert {n: c for n, c in cc.counters.items() if c} == {}


# --- the sensing report's parts --------------------------------------------------------------------

def test_report_parts_leave_earlier_frames_and_sign_each_beacon_link_apart():
    payload = Node(3, ids.SENSING_COMPONENT_ID)
    payload.sign(KEY)
    commands.send_command_ack(payload.mav, 512, 0, 255, 190)          # sent, not yet taken
    parts = ranging.report_parts(payload.mav, 1200, [2, 5, 7], [1500.0, 1600.0, 1700.0],
                                 (0.1, 0.2), (0.3, 0.4), 50.0)
    (ack,) = payload.take()
    assert Receiver(make_mav(1, 1)).feed(ack)[0].get_type() == "COMMAND_ACK"
    assert payload.mav.signing.link_id == 0                           # the payload's own again
    cc = Receiver(make_mav(255, 190))
    cc.mav.signing.secret_key = KEY
    links = [[(m.get_type(), m._link_id) for m in cc.feed(part)] for part in parts]
    assert links == [[("NAMED_VALUE_FLOAT", 1), ("LOCAL_POSITION_NED", 1), ("HIGHRES_IMU", 1)],
                     [("NAMED_VALUE_FLOAT", 2)], [("NAMED_VALUE_FLOAT", 3)]]


# --- the CC's Zenoh link ----------------------------------------------------------------------------

def test_a_zenoh_link_sends_what_was_packed_as_one_datagram_once():
    out: list[tuple[bytes, bytes | None]] = []
    link = MavZenoh(lambda data, att: out.append((data, att)), "zenoh:t#3",
                    source_system=255, source_component=190)
    assert link.flush() == [] and out == []                          # nothing packed: nothing sent
    commands.send_arm(link.mav, 3, True)
    setpoints.send_accel_target(link.mav, 3, 0, 0.1, 0.0)
    frames = link.flush(b"slot")
    assert len(frames) == 2 and out == [(b"".join(frames), b"slot")]
    assert link.flush() == [] and len(out) == 1


# --- the CC's builders --------------------------------------------------------------------------

def test_builders_keep_their_order_and_the_shared_sequence_in_one_datagram():
    mav = make_mav(255, 190)
    arm = lambda m: commands.send_arm(m, 3, True)                        # noqa: E731
    target = lambda m: setpoints.send_accel_target(m, 3, 0, 0.1, 0.0)    # noqa: E731
    together(target, arm, target)(mav)
    frames = outbox_of(mav).take()
    msgs = [m for f in frames for m in Receiver(make_mav(1, 1)).feed(f)]
    assert [(m.get_type(), m.get_seq()) for m in msgs] == [
        ("SET_POSITION_TARGET_LOCAL_NED", 0), ("COMMAND_LONG", 1), ("SET_POSITION_TARGET_LOCAL_NED", 2)]


def test_float32_rounding_is_numpys_including_overflow_and_subnormals():
    import math

    import numpy as np

    from scc.mavlink.fields import to_float32
    values = [0.1, -2.5e-3, 1523.4567, 1e-45, -7e-46, 3.4028235e38, 3.4028236e38, -1e39, 1e308,
              math.inf, -math.inf, 2**24 + 1, np.float64(1 / 3)]
    with np.errstate(over="ignore"):
        expected = [float(np.float32(v)) for v in values]
    assert [to_float32(v) for v in values] == expected
    assert to_float32(3.4028235e38) == 3.4028234663852886e38      # rounds down to FLT_MAX
    assert to_float32(3.4028236e38) == math.inf                   # past the halfway point
    assert to_float32(-1e39) == -math.inf and math.isnan(to_float32(math.nan))


def test_the_stack_makes_mavutil_speak_mavlink_2_whatever_was_imported_first():
    """A node that imports pymavlink's mavutil before scc.mavlink (as the bridge and the vehicle
    host do) and runs without MAVLINK20 in its environment (a docker-compose service, a shell)
    still opens MAVLink 2 connections: mavutil picks its dialect when it is imported."""
    import os
    import subprocess
    import sys
    env = {k: v for k, v in os.environ.items() if k != "MAVLINK20"}
    code = ("from pymavlink import mavutil; import scc.mavlink; "
            "c = mavutil.mavlink_connection('udpout:127.0.0.1:9', source_system=3); "
            "print(mavutil.mavlink.WIRE_PROTOCOL_VERSION, type(c.mav).__module__)")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                         timeout=60, check=True).stdout.split()
    assert out[0] == "2.0" and out[1].startswith("pymavlink.dialects.v20."), out
