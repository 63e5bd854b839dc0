"""MAVLink 2 signing as the MAVLink world does it, through real pymavlink frames: SETUP_SIGNING
on a vehicle (ArduPilot's rules), the accept rules every signed parser keeps (no replay, verify
before the clock moves, the one-minute window of a new stream), the autopilot's and the
payload's parsers, the ground-station link of ``scc sil --gcs`` (one key, passed on under each
vehicle's own), and a live signed vehicle process on UDP. Keys come from the key module."""
from __future__ import annotations

import time

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as M

from cc.gcs import GcsOutput
from scc.mavlink import commands
from scc.mavlink.ids import CC_COMPONENT_ID, CC_SYSTEM_ID, SENSING_COMPONENT_ID, Message
from scc.mavlink.node import Node
from scc.mavlink.receive import Receiver
from scc.mavlink.relay import relay
from scc.mavlink.signing import KeyRing, key_of, now_timestamp
from tests.interop import free_udp_port, standalone_vehicle
from uav_sim.payload import RangingPayload
from uav_sim.signing_setup import ARMED_TEXT, NEW_KEY_AHEAD
from uav_sim.vehicle import SimVehicle

UAV = 3
RING = KeyRing({UAV: "the vehicle's own passphrase"}, gcs="the ground station's passphrase")
KEY, GCS_KEY = RING.key(UAV), RING.gcs_key()
OTHER_KEY = key_of("a passphrase nobody was given")
MINUTE = 60 * 100_000                              # signing timestamps are in 10 us units
WALL = 1000.0
MAVPROXY = (CC_SYSTEM_ID, 230)                     # MAVProxy's default source system, component


def station(key: bytes | None = None, ids: tuple[int, int] = MAVPROXY, link_id: int = 0) -> Node:
    node = Node(*ids)
    if key is not None:
        node.sign(key, link_id)
    return node


def arm_frame(node: Node) -> bytes:
    commands.send_arm(node.mav, UAV, True)
    return node.take_bytes()


def request_frame(node: Node, message_id: int = M.MAVLINK_MSG_ID_AUTOPILOT_VERSION,
                  slot_ms: int = 0, component: int = 1, mavlink1: bool = False) -> bytes:
    """MAV_CMD_REQUEST_MESSAGE(``message_id``, ``slot_ms``): to the autopilot, or the CC's
    sensing request (251) to the payload; as MAVLink 1 (which cannot carry a signature)."""
    node.mav.send(node.mav.command_long_encode(UAV, component, M.MAV_CMD_REQUEST_MESSAGE, 0,
                                               message_id, slot_ms, 0, 0, 0, 0, 0),
                  force_mavlink1=mavlink1)
    frame = node.take_bytes()
    assert frame[0] == (0xFE if mavlink1 else 0xFD)
    return frame


def setup_frame(node: Node, key: bytes, timestamp: int) -> bytes:
    node.mav.setup_signing_send(UAV, 1, list(key), timestamp)
    return node.take_bytes()


def parsed(frames: list[bytes], key: bytes | None = None) -> list[Message]:
    rx = Receiver(Node(CC_SYSTEM_ID, 0).mav)
    if key is not None:
        rx.mav.signing.secret_key = key          # pymavlink's own check: validly signed only
    out = [m for f in frames for m in rx.feed(f)]
    assert not any(rx.counters.values()), rx.counters
    return out


def acks(frames: list[bytes], key: bytes | None = None) -> list[tuple[int, int]]:
    return [(m.command, m.result) for m in parsed(frames, key) if m.get_type() == "COMMAND_ACK"]


def refused(counters: dict[str, int]) -> dict[str, int]:
    names = ("unsigned", "bad_signature", "replayed", "signing_refused", "wrong_sysid")
    return {n: counters[n] for n in names if counters.get(n)}


@pytest.fixture
def standalone(paper_world):
    """UAV_A 3 as ``python -m uav_sim --mavlink ...`` builds it: unsigned, any GCS commands."""
    return lambda flavour="ardupilot": SimVehicle(paper_world, UAV, 2, flavour=flavour,
                                                  clocked=False, boot_wall_s=WALL)


# --- SETUP_SIGNING on a vehicle (ArduPilot's handle_setup_signing) -----------------------------

@pytest.mark.parametrize("flavour", ["ardupilot", "px4"])
def test_setup_signing_over_an_unsigned_link_installs_the_key_at_once(standalone, flavour):
    v, gcs = standalone(flavour), station()
    start = now_timestamp()
    assert v.handle(setup_frame(gcs, KEY, start), WALL) == []       # a message: no reply
    assert v.autopilot.node.mav.signing.timestamp == start + NEW_KEY_AHEAD == start + MINUTE
    assert acks(v.handle(arm_frame(gcs), WALL)) == []               # unsigned: refused
    gcs.sign(KEY)
    reply = v.handle(arm_frame(gcs), WALL)
    assert acks(reply, KEY) == [(M.MAV_CMD_COMPONENT_ARM_DISARM, M.MAV_RESULT_ACCEPTED)]
    assert all(m._signed for m in parsed(reply, KEY))                # it signs what it sends
    assert acks(v.handle(arm_frame(station(OTHER_KEY)), WALL)) == []
    assert refused(v.counters) == {"unsigned": 1, "bad_signature": 1}


def test_setup_signing_is_refused_while_armed_and_changed_only_by_who_holds_the_key(standalone):
    v, gcs = standalone(), station()
    v.handle(setup_frame(gcs, KEY, now_timestamp()), WALL)
    gcs.sign(KEY)
    v.handle(arm_frame(gcs), WALL)
    assert v.autopilot.armed
    texts = parsed(v.handle(setup_frame(gcs, OTHER_KEY, now_timestamp()), WALL), KEY)
    assert [(m.severity, m.text) for m in texts] == [(M.MAV_SEVERITY_ERROR, ARMED_TEXT)]
    assert v.autopilot.node.mav.signing.secret_key == KEY          # the old key holds
    commands.send_arm(gcs.mav, UAV, False)
    v.handle(gcs.take_bytes(), WALL)
    assert not v.autopilot.armed
    # disarmed, but an unsigned (or wrongly signed) SETUP_SIGNING never reaches the autopilot
    v.handle(setup_frame(station(), OTHER_KEY, now_timestamp()), WALL)
    v.handle(setup_frame(station(OTHER_KEY), OTHER_KEY, now_timestamp()), WALL)
    assert v.autopilot.node.mav.signing.secret_key == KEY
    assert refused(v.counters) == {"unsigned": 1, "bad_signature": 1, "signing_refused": 1}
    # the key's holder removes it: an all-zero key with timestamp 0, and the link is open again
    v.handle(setup_frame(gcs, bytes(32), 0), WALL)
    assert acks(v.handle(arm_frame(station()), WALL)) == [
        (M.MAV_CMD_COMPONENT_ARM_DISARM, M.MAV_RESULT_ACCEPTED)]


def test_a_rebooted_autopilot_keeps_the_key_a_ground_station_installed(standalone):
    v, gcs = standalone(), station()
    v.handle(setup_frame(gcs, KEY, now_timestamp()), WALL)
    fresh = v.autopilot.rebooted(WALL + 5, WALL + 5)
    assert fresh.node.mav.signing.secret_key == KEY
    assert fresh.handle(arm_frame(station()), WALL + 5, WALL + 5) == []
    assert fresh.counters["unsigned"] == 1


# --- the accept rules of every signed parser --------------------------------------------------

@pytest.fixture
def signed_vehicle(paper_world):
    v = SimVehicle(paper_world, UAV, 2, clocked=False, boot_wall_s=WALL)
    v.sign_with(KEY)
    return v


def test_an_exact_replay_of_the_last_signed_frame_is_refused(signed_vehicle):
    gcs = station(KEY)
    frame = request_frame(gcs)
    assert len(acks(signed_vehicle.handle(frame, WALL), KEY)) == 1
    assert acks(signed_vehicle.handle(frame, WALL), KEY) == []
    assert acks(signed_vehicle.handle(frame + frame, WALL), KEY) == []
    assert refused(signed_vehicle.counters) == {"replayed": 3}
    assert len(acks(signed_vehicle.handle(request_frame(gcs), WALL), KEY)) == 1


def test_a_forged_future_dated_frame_does_not_lock_the_genuine_sender_out(signed_vehicle):
    """The forger sends as the genuine station (same link id, system, component) with a
    timestamp ten minutes ahead but without the key: verified first, it moves no clock."""
    forger = station(OTHER_KEY)
    forger.mav.signing.timestamp = now_timestamp() + 10 * MINUTE
    before = signed_vehicle.autopilot.node.mav.signing.timestamp
    assert signed_vehicle.handle(arm_frame(forger), WALL) == []
    assert signed_vehicle.autopilot.node.mav.signing.timestamp == before
    genuine = station(KEY)                          # its first frame: a new stream, dated now
    assert len(acks(signed_vehicle.handle(request_frame(genuine), WALL), KEY)) == 1
    assert len(acks(signed_vehicle.handle(request_frame(genuine), WALL), KEY)) == 1
    assert refused(signed_vehicle.counters) == {"bad_signature": 1}


def test_a_new_stream_is_accepted_only_within_a_minute_of_the_receivers_clock(signed_vehicle):
    clock = signed_vehicle.autopilot.node.mav.signing.timestamp
    stale = station(KEY, (CC_SYSTEM_ID, 231))          # e.g. frames recorded 61 s ago
    stale.mav.signing.timestamp = clock - MINUTE - 100_000
    assert signed_vehicle.handle(request_frame(stale), WALL) == []
    assert refused(signed_vehicle.counters) == {"replayed": 1}
    late = station(KEY, (CC_SYSTEM_ID, 232))           # a station whose clock is 59 s behind
    late.mav.signing.timestamp = clock - MINUTE + 100_000
    assert len(acks(signed_vehicle.handle(request_frame(late), WALL), KEY)) == 1


def test_the_autopilots_parser_takes_only_signed_fresh_mavlink2(signed_vehicle):
    genuine = station(KEY)
    accepted = request_frame(genuine)
    for frame in (request_frame(station()), request_frame(station(), mavlink1=True),
                  request_frame(station(OTHER_KEY))):
        assert signed_vehicle.handle(frame, WALL) == []
    assert len(acks(signed_vehicle.handle(accepted, WALL), KEY)) == 1
    assert signed_vehicle.handle(accepted, WALL) == []
    assert refused(signed_vehicle.counters) == {"unsigned": 2, "bad_signature": 1, "replayed": 1}


def test_the_payloads_parser_takes_only_signed_fresh_mavlink2(paper_world):
    payload = RangingPayload(paper_world, UAV, 2, UAV)
    payload.sign_with(KEY)
    cc = station(KEY, (CC_SYSTEM_ID, CC_COMPONENT_ID), link_id=UAV)
    sensing = dict(message_id=M.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT, slot_ms=1200,
                   component=SENSING_COMPONENT_ID)
    accepted = request_frame(cc, **sensing)
    for frame in (request_frame(station(), **sensing), request_frame(station(), mavlink1=True, **sensing),
                  request_frame(station(OTHER_KEY), **sensing)):
        assert payload.handle(frame) == []
    assert acks(payload.handle(accepted), KEY) == [(M.MAV_CMD_REQUEST_MESSAGE, M.MAV_RESULT_ACCEPTED)]
    assert payload.handle(accepted) == []
    counted = {n: c for n, c in payload.counters.items() if c}
    assert counted == {"request_accepted": 1, "payload_unsigned": 2, "payload_bad_signature": 1,
                       "payload_replayed": 1}


# --- the ground-station link of scc sil --gcs -----------------------------------------------------

class RoutedTo:
    """The CC's side of GcsOutput: what it routed to system 3 (no other vehicle exists)."""

    def __init__(self) -> None:
        self.msgs: list[Message] = []

    def __call__(self, msg: Message, target_system: int) -> int:
        if target_system not in (0, UAV):
            return 0
        self.msgs.append(msg)
        return 1


def wait_for(predicate, timeout: float = 10.0) -> None:
    deadline = time.monotonic() + timeout
    while not predicate():
        assert time.monotonic() < deadline, "timed out"
        time.sleep(0.02)


def test_the_gcs_link_takes_only_the_ground_station_key_and_passes_commands_on_under_the_vehicles():
    port = free_udp_port()
    gs = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=MAVPROXY[0],
                                    source_component=MAVPROXY[1])
    routed = RoutedTo()
    out = GcsOutput(f"udpout:127.0.0.1:{port}", routed, GCS_KEY)
    try:
        # telemetry reaches the station signed with its key (MAVProxy: signing key PASSPHRASE)
        gs.setup_signing(GCS_KEY, sign_outgoing=True)
        vehicle = station(KEY, (UAV, 1))
        vehicle.mav.heartbeat_send(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 0, 0)
        (beat,) = Receiver(Node(CC_SYSTEM_ID, 0).mav).feed(vehicle.take_bytes())
        out.forward(beat)
        got = gs.recv_match(type="HEARTBEAT", blocking=True, timeout=10)
        assert got is not None and got.get_srcSystem() == UAV and got._signed
        assert gs.mav.signing.badsig_count == 0
        # what the station sends: signed with its key, refused otherwise, by reason
        gs.mav.command_long_send(UAV, 1, M.MAV_CMD_REQUEST_MESSAGE, 0, 148, 0, 0, 0, 0, 0, 0)
        gs.mav.setup_signing_send(UAV, 1, list(OTHER_KEY), now_timestamp())
        gs.mav.command_long_send(77, 1, M.MAV_CMD_REQUEST_MESSAGE, 0, 148, 0, 0, 0, 0, 0, 0)
        wait_for(lambda: out.counts["from_gcs_no_vehicle"] == 1)
        gs.write(request_frame(station()))
        gs.write(request_frame(station(OTHER_KEY)))
        replay = request_frame(station(GCS_KEY, (CC_SYSTEM_ID, 240)))
        gs.write(replay)
        gs.write(replay)
        wait_for(lambda: out.counts["from_gcs_replayed"] == 1)
    finally:
        gs.close()
        out.conn.close()
    assert {k: v for k, v in out.counts.items() if k.startswith("from_gcs")} == {
        "from_gcs": 3, "from_gcs_setup_signing": 1, "from_gcs_no_vehicle": 1,
        "from_gcs_unsigned": 1, "from_gcs_bad_signature": 1, "from_gcs_replayed": 1}
    # the CC passes each on under the vehicle's own key (its link's), as the station sent it
    cc_link = station(KEY, (CC_SYSTEM_ID, CC_COMPONENT_ID), link_id=UAV)
    for msg in routed.msgs:
        relay(cc_link.mav, msg)
    assert cc_link.mav.srcComponent == CC_COMPONENT_ID and cc_link.mav.seq == 0
    target = Node(UAV, 1)
    target.sign(KEY)
    passed = target.parse(cc_link.take_bytes())
    assert not any(target.counters.values())
    assert [(m.get_srcSystem(), m.get_srcComponent(), m.get_seq(), m._link_id) for m in passed] == [
        (m.get_srcSystem(), m.get_srcComponent(), m.get_seq(), UAV) for m in routed.msgs]
    assert [m.get_srcComponent() for m in passed] == [230, 240]


# --- a live signed vehicle process ----------------------------------------------------------------

def test_a_live_signed_vehicle_answers_only_signed_fresh_mavlink2(tmp_path):
    """``python -m uav_sim --key-file``: unsigned, MAVLink 1, wrongly signed and replayed
    commands get no answer; the signed ones after them do (the vehicle answers in order)."""
    keys = tmp_path / "keys.json"
    RING.write(keys)
    port = free_udp_port()
    gs = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=MAVPROXY[0],
                                    source_component=MAVPROXY[1])
    gs.setup_signing(KEY, sign_outgoing=False)          # read what it sends: validly signed only
    with standalone_vehicle("ardupilot", port, UAV, "--key-file", str(keys)):
        assert gs.recv_match(type="HEARTBEAT", blocking=True, timeout=60)._signed
        genuine = station(KEY)
        accepted = request_frame(genuine, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
        for frame in (accepted, request_frame(station(), M.MAVLINK_MSG_ID_HOME_POSITION),
                      request_frame(station(), M.MAVLINK_MSG_ID_SYSTEM_TIME, mavlink1=True),
                      request_frame(station(OTHER_KEY), M.MAVLINK_MSG_ID_ATTITUDE), accepted,
                      request_frame(genuine, M.MAVLINK_MSG_ID_SIM_STATE)):
            gs.write(frame)
        seen: list[str] = []
        while "SIM_STATE" not in seen:
            msg = gs.recv_match(type=["COMMAND_ACK", "AUTOPILOT_VERSION", "HOME_POSITION",
                                      "SYSTEM_TIME", "ATTITUDE", "SIM_STATE"],
                                blocking=True, timeout=20)
            assert msg is not None and msg._signed, f"the vehicle answered only {seen}"
            seen.append(msg.get_type())
    gs.close()
    assert seen == ["COMMAND_ACK", "AUTOPILOT_VERSION", "COMMAND_ACK", "SIM_STATE"]
