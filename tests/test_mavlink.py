"""MAVLink layer: real pymavlink frames through the codecs, the autopilot and the assembler."""

from __future__ import annotations

import itertools
import math
import struct

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from scc.sil import mavlink_map as mm
from uav_sim.autopilot import Autopilot, AutopilotConfig, Command

UAV = 3
TRIPLE = (2, 5, 7)
SLOT_MS = 12_000
H_V = 50.0


def f32(value: float) -> float:
    """float32 rounding, as on the wire."""
    return float(np.float32(value))


def parse(blob: bytes) -> list[mm.Message]:
    """All good messages of ``blob``; fails the test if any frame is bad."""
    parser = mm.FrameParser()
    messages = parser.feed(blob)
    assert parser.counters == {"bad_crc": 0, "unknown_id": 0, "bad_frame": 0}
    return messages


def parse_one(blob: bytes) -> mm.Message:
    """The single message of ``blob``."""
    messages = parse(blob)
    assert len(messages) == 1
    return messages[0]


def craft_v2_frame(msgid: int, payload: bytes, crc_extra: int, sysid: int = 255) -> bytes:
    """A MAVLink 2 frame built by hand (header, payload, CRC with ``crc_extra``), component 190."""
    fields = (0xFD, len(payload), 0, 0, 0, sysid, 190, msgid & 0xFFFF, msgid >> 16)
    header = struct.pack("<BBBBBBBHB", *fields)
    crc = mavlink2.x25crc(header[1:] + payload)
    crc.accumulate(bytes([crc_extra]))
    return header + payload + struct.pack("<H", crc.crc)


@pytest.fixture
def cc() -> mm.Mav:
    return mm.make_mav(mm.CC_SYSTEM_ID, mm.CC_COMPONENT_ID)


@pytest.fixture
def payload() -> mm.Mav:
    return mm.make_mav(UAV, mm.SENSING_COMPONENT_ID)


RANGES = (1523.4567, 2210.25, 987.125)


def report_blobs(payload: mm.Mav, slot_ms: int = SLOT_MS, ranges=RANGES) -> list[bytes]:
    velocity, acceleration = (0.31, -1.7), (0.05, -0.02)
    return mm.encode_sensing_report(payload, slot_ms, TRIPLE, ranges, velocity, acceleration, H_V)


# --- framing -----------------------------------------------------------------------------------


def test_make_mav_packs_mavlink2_and_advances_seq(cc):
    first = mm.encode_arm(cc, 1, True)
    second = mm.encode_arm(cc, 1, True)
    assert first[0] == 0xFD and second[0] == 0xFD
    assert cc.robust_parsing is True
    assert [m.get_seq() for m in parse(first + second)] == [0, 1]


def test_make_mav_rejects_bad_ids():
    with pytest.raises(ValueError, match="system_id"):
        mm.make_mav(0, 1)
    with pytest.raises(ValueError, match="component_id"):
        mm.make_mav(1, 256)


def test_hand_crafted_frame_matches_pymavlink(cc):
    """The crafting helper is right: a hand-made HEARTBEAT parses as a good message."""
    body = struct.pack("<IBBBBB", 4, 2, 0, 1, 3, 3)
    msg = parse_one(craft_v2_frame(0, body, mavlink2.MAVLink_heartbeat_message.crc_extra))
    assert msg.get_type() == "HEARTBEAT" and msg.custom_mode == 4


# --- encoders round trip -----------------------------------------------------------------------


def test_accel_target_round_trip(cc):
    msg = parse_one(mm.encode_accel_target(cc, UAV, SLOT_MS, 1.2345678, -0.987654321))
    target = mm.decode_accel_target(msg)
    assert msg.get_type() == "SET_POSITION_TARGET_LOCAL_NED"
    assert (target.source_system, target.target_system, target.slot_ms) == (255, UAV, SLOT_MS)
    assert target.coordinate_frame == mavlink2.MAV_FRAME_LOCAL_NED
    assert target.type_mask == mm.ACCEL_ONLY_TYPE_MASK == 0x0C3F
    assert mm.is_accel_only(target.type_mask)
    assert (target.ax, target.ay) == (f32(1.2345678), f32(-0.987654321))
    assert msg.afz == 0.0


def test_sensing_report_layout_and_values(payload):
    blobs = report_blobs(payload)
    assert len(blobs) == 3
    per_link = [parse(blob) for blob in blobs]
    assert [[m.get_type() for m in msgs] for msgs in per_link] == [
        ["NAMED_VALUE_FLOAT", "LOCAL_POSITION_NED", "HIGHRES_IMU"],
        ["NAMED_VALUE_FLOAT"],
        ["NAMED_VALUE_FLOAT"],
    ]
    names = [msgs[0].name for msgs in per_link]
    assert names == ["RNG_B2", "RNG_B5", "RNG_B7"]
    assert all(msgs[0].time_boot_ms == SLOT_MS for msgs in per_link)
    assert [msgs[0].value for msgs in per_link] == [f32(1523.4567), f32(2210.25), f32(987.125)]
    position, imu = per_link[0][1], per_link[0][2]
    assert math.isnan(position.x) and math.isnan(position.y)
    assert position.z == f32(-H_V) and position.vz == 0.0
    assert (position.vx, position.vy) == (f32(0.31), f32(-1.7))
    assert imu.time_usec == SLOT_MS * 1000 and imu.fields_updated == 0b111
    assert (imu.xacc, imu.yacc, imu.zacc) == (f32(0.05), f32(-0.02), 0.0)
    assert imu.xgyro == imu.temperature == 0.0


def test_sensing_parts_decode(payload):
    parts = [mm.decode_sensing_part(m) for blob in report_blobs(payload) for m in parse(blob)]
    assert [(p.kind, p.beacon_id) for p in parts] == [
        ("range", 2), ("velocity", None), ("acceleration", None), ("range", 5), ("range", 7)
    ]
    assert all(p.uav == UAV and p.slot_ms == SLOT_MS for p in parts)


def test_sensing_report_must_come_from_payload_component():
    autopilot_mav = mm.make_mav(UAV, mm.AUTOPILOT_COMPONENT_ID)
    with pytest.raises(ValueError, match="ranging payload component 158"):
        report_blobs(autopilot_mav)


def test_sensing_report_shape_checked(payload):
    with pytest.raises(ValueError, match="3 beacons"):
        mm.encode_sensing_report(payload, 0, (1, 2), (1.0, 2.0), (0, 0), (0, 0), H_V)
    with pytest.raises(ValueError, match="distinct"):
        mm.encode_sensing_report(payload, 0, (1, 1, 2), (1.0, 2.0, 3.0), (0, 0), (0, 0), H_V)


def test_local_position_round_trip():
    autopilot_mav = mm.make_mav(UAV, mm.AUTOPILOT_COMPONENT_ID)
    msg = parse_one(mm.encode_local_position(autopilot_mav, SLOT_MS, (2.5, -0.1), H_V))
    assert msg.time_boot_ms == SLOT_MS and math.isnan(msg.x) and math.isnan(msg.y)
    assert (msg.z, msg.vx, msg.vy, msg.vz) == (f32(-H_V), 2.5, f32(-0.1), 0.0)
    assert mm.decode_sensing_part(msg) is None  # telemetry, not a sensing part


def test_heartbeat_round_trip():
    mav = mm.make_mav(UAV, mm.AUTOPILOT_COMPONENT_ID)
    msg = parse_one(mm.encode_heartbeat(mav, 129, mm.MODE_OFFBOARD, mavlink2.MAV_STATE_ACTIVE))
    assert msg.type == mavlink2.MAV_TYPE_QUADROTOR
    assert msg.autopilot == mavlink2.MAV_AUTOPILOT_GENERIC
    assert (msg.base_mode, msg.custom_mode) == (129, 4)
    assert msg.system_status == mavlink2.MAV_STATE_ACTIVE


def test_command_ack_round_trip():
    mav = mm.make_mav(UAV, mm.AUTOPILOT_COMPONENT_ID)
    msg = parse_one(mm.encode_command_ack(mav, 400, mavlink2.MAV_RESULT_DENIED, 255, 190))
    assert (msg.command, msg.result, msg.target_system, msg.target_component) == (400, 2, 255, 190)


def test_statustext_short_and_chunked():
    mav = mm.make_mav(UAV, mm.AUTOPILOT_COMPONENT_ID)
    joiner = mm.StatusTextAssembler()
    short = parse_one(mm.encode_statustext(mav, mavlink2.MAV_SEVERITY_WARNING, "hello"))
    assert (short.severity, short.text, short.id) == (4, "hello", 0)
    assert joiner.accept(short) == mm.StatusText(UAV, 4, "hello")
    for text in ("x" * 50, "y" * 51, "z" * 100, "w" * 137):
        chunks = parse(mm.encode_statustext(mav, mavlink2.MAV_SEVERITY_INFO, text))
        results = [joiner.accept(c) for c in chunks]
        assert results[:-1] == [None] * (len(chunks) - 1)
        assert results[-1] == mm.StatusText(UAV, mavlink2.MAV_SEVERITY_INFO, text)
    with pytest.raises(ValueError, match="ASCII"):
        mm.encode_statustext(mav, 4, "m/s\u00b2")


def test_command_encoders_round_trip(cc):
    arm, disarm, mode, sensing, request = (
        parse_one(mm.encode_arm(cc, UAV, True)),
        parse_one(mm.encode_arm(cc, UAV, False)),
        parse_one(mm.encode_set_mode(cc, UAV, mm.MODE_OFFBOARD)),
        parse_one(mm.encode_request_sensing(cc, UAV, SLOT_MS)),
        parse_one(mm.encode_request_message(cc, UAV, mm.HEARTBEAT_MSG_ID)),
    )
    assert arm.command == disarm.command == mavlink2.MAV_CMD_COMPONENT_ARM_DISARM
    assert (arm.param1, disarm.param1) == (1.0, 0.0)
    assert (mode.command, mode.param1, mode.param2) == (mavlink2.MAV_CMD_DO_SET_MODE, 1.0, 4.0)
    assert sensing.command == mavlink2.MAV_CMD_REQUEST_MESSAGE
    assert (sensing.param1, sensing.param2) == (251.0, SLOT_MS)
    assert mm.decode_sensing_request(sensing) == SLOT_MS
    assert (request.command, request.param1) == (mavlink2.MAV_CMD_REQUEST_MESSAGE, 0.0)
    assert mm.decode_sensing_request(request) is None
    for msg in (arm, mode, sensing, request):
        assert (msg.target_system, msg.target_component) == (UAV, 1)


def test_sensing_request_slot_must_fit_float32(cc):
    mm.encode_request_sensing(cc, UAV, 2**24)
    with pytest.raises(ValueError, match="slot_ms"):
        mm.encode_request_sensing(cc, UAV, 2**24 + 1)


# --- range precision ---------------------------------------------------------------------------


def test_long_range_survives_in_float32(payload):
    msg = parse(report_blobs(payload, ranges=(1523.4567, 3000.0, 1000.0))[0])[0]
    assert msg.value == f32(1523.4567)
    assert abs(msg.value - 1523.4567) <= np.spacing(np.float32(1523.4567))
    assert abs(msg.value - 1523.4567) < 1e-3


def test_distance_sensor_cannot_hold_km_ranges():
    cls = mavlink2.MAVLink_distance_sensor_message
    index = cls.fieldnames.index("current_distance")
    assert cls.fieldtypes[index] == "uint16_t"
    assert cls.fieldunits_by_name["current_distance"] == "cm"
    assert round(1523.4567 * 100) > np.iinfo(np.uint16).max  # 655.35 m is the ceiling


# --- autopilot -----------------------------------------------------------------------------------


def ack_of(replies: list[bytes]) -> mm.Message:
    (msg,) = [m for r in replies for m in parse(r)]
    assert msg.get_type() == "COMMAND_ACK"
    return msg


def texts_of(frames: list[bytes]) -> list[mm.StatusText]:
    joiner = mm.StatusTextAssembler()
    results = [joiner.accept(m) for f in frames for m in parse(f)]
    return [r for r in results if r is not None]


def ready_autopilot(
    cc: mm.Mav, config: AutopilotConfig | None = None, now_s: float = 0.0
) -> Autopilot:
    """Armed and in the offboard mode at ``now_s``."""
    ap = Autopilot(UAV, config)
    assert ack_of(ap.handle(mm.encode_arm(cc, UAV, True), now_s)).result == 0
    assert ack_of(ap.handle(mm.encode_set_mode(cc, UAV, mm.MODE_OFFBOARD), now_s)).result == 0
    return ap


def test_arm_via_command_long(cc):
    ap = Autopilot(UAV)
    assert not ap.armed
    ack = ack_of(ap.handle(mm.encode_arm(cc, UAV, True), 0.0))
    assert ack.command == mavlink2.MAV_CMD_COMPONENT_ARM_DISARM
    assert ack.result == mavlink2.MAV_RESULT_ACCEPTED
    assert (ack.target_system, ack.target_component) == (255, 190)
    assert ap.armed
    heartbeat = parse_one(ap.heartbeat())
    assert heartbeat.base_mode & mavlink2.MAV_MODE_FLAG_SAFETY_ARMED
    assert heartbeat.base_mode & mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert heartbeat.get_srcSystem() == UAV and heartbeat.get_srcComponent() == 1
    ack_of(ap.handle(mm.encode_arm(cc, UAV, False), 1.0))
    assert not ap.armed
    assert not parse_one(ap.heartbeat()).base_mode & mavlink2.MAV_MODE_FLAG_SAFETY_ARMED


def test_set_mode_acked(cc):
    ap = Autopilot(UAV)
    assert ap.mode == mm.MODE_HOLD
    ack = ack_of(ap.handle(mm.encode_set_mode(cc, UAV, mm.MODE_OFFBOARD), 0.0))
    assert (ack.command, ack.result) == (mavlink2.MAV_CMD_DO_SET_MODE, mavlink2.MAV_RESULT_ACCEPTED)
    assert ap.mode == mm.MODE_OFFBOARD
    assert parse_one(ap.heartbeat()).custom_mode == mm.MODE_OFFBOARD
    unknown_mode = mm.encode_set_mode(cc, UAV, 99)
    assert ack_of(ap.handle(unknown_mode, 0.0)).result == mavlink2.MAV_RESULT_DENIED
    assert ap.mode == mm.MODE_OFFBOARD and ap.counters["unknown_mode"] == 1


def test_accel_target_applied_when_armed_and_offboard(cc):
    ap = ready_autopilot(cc)
    assert ap.commanded_accel(0.0) == Command("hold")  # offboard, no setpoint yet
    assert ap.handle(mm.encode_accel_target(cc, UAV, 1000, 1.5, -0.3), 0.5) == []
    assert ap.commanded_accel(1.0) == Command("accel", f32(1.5), f32(-0.3))
    assert ap.commanded_accel(3.4) == Command("accel", f32(1.5), f32(-0.3))  # zero-order hold
    assert ap.last_setpoint_slot_ms == 1000


def test_accel_target_denied_when_disarmed(cc):
    ap = Autopilot(UAV)
    ap.handle(mm.encode_set_mode(cc, UAV, mm.MODE_OFFBOARD), 0.0)
    (text,) = texts_of(ap.handle(mm.encode_accel_target(cc, UAV, 0, 1.0, 0.0), 0.1))
    assert text.severity == mavlink2.MAV_SEVERITY_WARNING and "disarmed" in text.text
    assert ap.counters["denied_disarmed"] == 1
    assert ap.commanded_accel(0.2) == Command("hold")


def test_accel_target_denied_outside_offboard(cc):
    ap = Autopilot(UAV)
    ap.handle(mm.encode_arm(cc, UAV, True), 0.0)
    (text,) = texts_of(ap.handle(mm.encode_accel_target(cc, UAV, 0, 1.0, 0.0), 0.1))
    assert text.text == "denied: mode ALT_HOLD (2), needs GUIDED (4)"
    assert ap.counters["denied_mode"] == 1


def test_position_type_mask_denied_naming_the_mask(cc):
    ap = ready_autopilot(cc)
    position_mask = 0x0DF8  # use x, y, z only
    msg = cc.set_position_target_local_ned_encode(
        0, UAV, 1, mavlink2.MAV_FRAME_LOCAL_NED, position_mask, 10, 20, -50, 0, 0, 0, 0, 0, 0, 0, 0
    )
    (text,) = texts_of(ap.handle(mm.pack(cc, msg), 0.1))
    assert text.text == "unsupported type_mask 0x0DF8: only acceleration targets are supported"
    assert ap.counters["unsupported_type_mask"] == 1
    assert ap.commanded_accel(0.2) == Command("hold")


@pytest.mark.parametrize(
    ("ax", "ay", "reason", "text"),
    [
        (math.nan, 0.0, "non_finite", "rejected: non-finite acceleration"),
        (0.0, math.inf, "non_finite", "rejected: non-finite acceleration"),
        (-math.inf, 1.0, "non_finite", "rejected: non-finite acceleration"),
        (1e39, 0.0, "non_finite", "rejected: non-finite acceleration"),  # inf in float32
        (8.0, 8.0, "over_limit", "rejected: acceleration 11.31 m/s^2 exceeds limit 10 m/s^2"),
    ],
)
def test_bad_accelerations_rejected_previous_kept(cc, ax, ay, reason, text):
    ap = ready_autopilot(cc)
    ap.handle(mm.encode_accel_target(cc, UAV, 0, 0.5, 0.25), 0.0)
    (status,) = texts_of(ap.handle(mm.encode_accel_target(cc, UAV, 1000, ax, ay), 1.0))
    assert status.text == text
    assert ap.counters[reason] == 1
    assert ap.commanded_accel(1.5) == Command("accel", 0.5, 0.25)


def test_bad_crc_counted_not_raised(cc):
    ap = Autopilot(UAV)
    frame = bytearray(mm.encode_arm(cc, UAV, True))
    frame[12] ^= 0xFF  # a payload byte
    assert ap.handle(bytes(frame), 0.0) == []
    assert ap.counters["bad_crc"] == 1 and not ap.armed


def test_unknown_message_id_counted(cc):
    ap = Autopilot(UAV)
    frame = craft_v2_frame(60000, b"\x01\x02\x03\x04", crc_extra=0)
    assert ap.handle(frame + mm.encode_arm(cc, UAV, True), 0.0) != []
    assert ap.counters["unknown_id"] == 1 and ap.armed  # the frame after it still parses


def test_wrong_target_system_dropped(cc):
    ap = Autopilot(UAV)
    assert ap.handle(mm.encode_arm(cc, UAV + 1, True), 0.0) == []
    assert not ap.armed and ap.counters["wrong_sysid"] == 1
    assert ap.handle(mm.encode_arm(cc, UAV, True, target_component=42), 0.0) == []
    assert ap.counters["wrong_compid"] == 1
    ack_of(ap.handle(mm.encode_arm(cc, mm.BROADCAST_ID, True), 0.0))
    assert ap.armed


def test_wrong_source_system_dropped():
    ap = Autopilot(UAV)
    intruder = mm.make_mav(42, 190)
    assert ap.handle(mm.encode_arm(intruder, UAV, True), 0.0) == []
    assert not ap.armed and ap.counters["wrong_sysid"] == 1


def test_random_garbage_never_raises(cc):
    rng = np.random.default_rng(1234)
    ap = ready_autopilot(cc)
    valid = [
        mm.encode_accel_target(cc, UAV, 0, 0.1, 0.1),
        mm.encode_arm(cc, UAV, True),
        mm.encode_request_sensing(cc, UAV, 5),
    ]
    for _ in range(400):
        garbage = rng.integers(0, 256, size=int(rng.integers(0, 300)), dtype=np.uint8).tobytes()
        frame = bytearray(valid[int(rng.integers(len(valid)))])
        frame[int(rng.integers(len(frame)))] ^= int(rng.integers(1, 256))
        for blob in (garbage, bytes(frame), garbage[:7] + bytes(frame), b"\xfd" + garbage):
            ap.handle(blob, 0.0)
            ap.commanded_accel(0.0)
    counters = ap.counters
    assert counters["bad_frame"] > 0 and counters["bad_crc"] > 0
    ack_of(ap.handle(mm.encode_arm(cc, UAV, True), 0.0))  # still healthy


def test_stream_mode_joins_split_frames(cc):
    parser = mm.FrameParser(datagram=False)
    frame = mm.encode_arm(cc, UAV, True)
    assert parser.feed(frame[:7]) == []
    assert [m.get_type() for m in parser.feed(frame[7:])] == ["COMMAND_LONG"]
    assert parser.counters["bad_frame"] == 0


def test_truncated_datagram_does_not_swallow_the_next(cc):
    parser = mm.FrameParser()
    assert parser.feed(b"\xfd\xff\x00") == []
    assert parser.counters["bad_frame"] == 1
    assert [m.get_type() for m in parser.feed(mm.encode_arm(cc, UAV, True))] == ["COMMAND_LONG"]


@pytest.mark.parametrize(
    ("action", "mode", "kind"), [("brake", mm.MODE_BRAKE, "brake"), ("hold", mm.MODE_HOLD, "hold")]
)
def test_failsafe_after_timeout(cc, action, mode, kind):
    ap = ready_autopilot(cc, AutopilotConfig(failsafe_timeout_s=3.0, failsafe_action=action))
    ap.handle(mm.encode_accel_target(cc, UAV, 0, 1.0, 1.0), 0.0)
    assert ap.commanded_accel(2.9).kind == "accel" and ap.outgoing() == []
    assert ap.commanded_accel(3.5) == Command(kind)
    assert ap.mode == mode and ap.in_failsafe
    (text,) = texts_of(ap.outgoing())
    assert text.severity == mavlink2.MAV_SEVERITY_CRITICAL
    assert text.text == f"failsafe: no setpoint for 3.5 s, action {action}"
    assert ap.commanded_accel(10.0) == Command(kind) and ap.outgoing() == []  # only once
    assert ap.counters["failsafe"] == 1
    assert parse_one(ap.heartbeat()).system_status == mavlink2.MAV_STATE_CRITICAL
    (denied,) = texts_of(ap.handle(mm.encode_accel_target(cc, UAV, 11000, 1.0, 0.0), 11.0))
    assert denied.text.startswith("denied: mode")
    ap.handle(mm.encode_set_mode(cc, UAV, mm.MODE_OFFBOARD), 12.0)
    ap.handle(mm.encode_accel_target(cc, UAV, 12000, 0.5, 0.0), 12.0)
    assert ap.commanded_accel(12.5) == Command("accel", 0.5, 0.0) and not ap.in_failsafe


def test_failsafe_when_no_setpoint_ever_arrives(cc):
    ap = ready_autopilot(cc, now_s=10.0)
    assert ap.commanded_accel(12.0) == Command("hold") and ap.outgoing() == []
    assert ap.commanded_accel(13.5) == Command("brake")
    assert len(texts_of(ap.outgoing())) == 1


def test_request_message_sensing_records_slot(cc):
    ap = Autopilot(UAV)
    ack = ack_of(ap.handle(mm.encode_request_sensing(cc, UAV, 7000), 0.0))
    assert ack.command == mavlink2.MAV_CMD_REQUEST_MESSAGE
    assert ack.result == mavlink2.MAV_RESULT_ACCEPTED
    ack_of(ap.handle(mm.encode_request_sensing(cc, UAV, 8000), 0.0))
    assert ap.pending_sensing() == [7000, 8000]
    assert ap.pending_sensing() == []


@pytest.mark.parametrize("slot_param", [-1.0, 1.5, math.nan])
def test_request_sensing_with_bad_slot_denied(cc, slot_param):
    ap = Autopilot(UAV)
    request = cc.command_long_encode(
        UAV, 1, mavlink2.MAV_CMD_REQUEST_MESSAGE, 0, 251.0, slot_param, 0, 0, 0, 0, 0
    )
    assert ack_of(ap.handle(mm.pack(cc, request), 0.0)).result == mavlink2.MAV_RESULT_DENIED
    assert ap.pending_sensing() == [] and ap.counters["bad_param"] == 1


def test_request_message_other_ids(cc):
    ap = Autopilot(UAV)
    heartbeat = mm.encode_request_message(cc, UAV, mm.HEARTBEAT_MSG_ID)
    assert ack_of(ap.handle(heartbeat, 0.0)).result == mavlink2.MAV_RESULT_ACCEPTED
    assert [parse_one(f).get_type() for f in ap.outgoing()] == ["HEARTBEAT"]
    lpn = mm.encode_request_message(cc, UAV, mm.LOCAL_POSITION_NED_MSG_ID)
    assert ack_of(ap.handle(lpn, 0.0)).result == mavlink2.MAV_RESULT_TEMPORARILY_REJECTED
    ap.update_telemetry(3000, (0.5, 0.25), H_V)
    assert ack_of(ap.handle(lpn, 0.0)).result == mavlink2.MAV_RESULT_ACCEPTED
    (position,) = [parse_one(f) for f in ap.outgoing()]
    assert (position.time_boot_ms, position.vx, position.vy) == (3000, 0.5, 0.25)
    assert math.isnan(position.x)
    unsupported = mm.encode_request_message(cc, UAV, mavlink2.MAVLINK_MSG_ID_GLOBAL_POSITION_INT)
    assert ack_of(ap.handle(unsupported, 0.0)).result == mavlink2.MAV_RESULT_UNSUPPORTED
    assert ap.counters["unsupported_request"] == 1


def test_unknown_command_unsupported(cc):
    ap = Autopilot(UAV)
    takeoff = cc.command_long_encode(UAV, 1, mavlink2.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 0, 10)
    ack = ack_of(ap.handle(mm.pack(cc, takeoff), 0.0))
    assert ack.command == mavlink2.MAV_CMD_NAV_TAKEOFF
    assert ack.result == mavlink2.MAV_RESULT_UNSUPPORTED
    assert ap.counters["unsupported_command"] == 1


def test_autopilot_config_validated():
    with pytest.raises(ValueError, match="failsafe_action"):
        AutopilotConfig(failsafe_action="land")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="accel_limit"):
        AutopilotConfig(accel_limit_mps2=math.nan)
    assert AutopilotConfig(accept_sysids={255, 254}).accept_sysids == frozenset({254, 255})


# --- sensing assembler ----------------------------------------------------------------------------


def cc_messages(blob: bytes) -> list[mm.Message]:
    return mm.FrameParser().feed(blob)


def feed(assembler: mm.SensingAssembler, blob: bytes) -> list[mm.SensingReport]:
    reports = [assembler.accept(m) for m in cc_messages(blob)]
    return [r for r in reports if r is not None]


def expected_report(slot_ms: int = SLOT_MS) -> mm.SensingReport:
    return mm.SensingReport(
        UAV,
        slot_ms,
        {2: f32(1523.4567), 5: f32(2210.25), 7: f32(987.125)},
        (f32(0.31), f32(-1.7)),
        (f32(0.05), f32(-0.02)),
    )


@pytest.mark.parametrize("order", list(itertools.permutations(range(3))))
def test_report_assembled_in_any_order(payload, order):
    assembler = mm.SensingAssembler({UAV: TRIPLE, 4: (1, 2, 3)})
    assembler.set_slot(SLOT_MS)
    blobs = report_blobs(payload)
    reports = [r for k in order for r in feed(assembler, blobs[k])]
    assert reports == [expected_report()]
    assert sum(assembler.rejected.values()) == 0


def test_duplicate_part_rejected(payload):
    assembler = mm.SensingAssembler({UAV: TRIPLE})
    blobs = report_blobs(payload)
    feed(assembler, blobs[1])
    feed(assembler, blobs[1])
    assert assembler.rejected["duplicate"] == 1
    assert feed(assembler, blobs[0]) + feed(assembler, blobs[2]) == [expected_report()]
    assert feed(assembler, blobs[0]) == []  # after completion, too
    assert assembler.rejected["duplicate"] == 4


def test_late_part_rejected(payload):
    assembler = mm.SensingAssembler({UAV: TRIPLE})
    blobs = report_blobs(payload, slot_ms=SLOT_MS)
    feed(assembler, blobs[0])
    assembler.set_slot(SLOT_MS + 1000)
    assert assembler.expired == 1
    assert feed(assembler, blobs[1]) == [] and assembler.rejected["late"] == 1
    with pytest.raises(ValueError, match="backwards"):
        assembler.set_slot(SLOT_MS)


def test_nan_range_rejected(payload):
    assembler = mm.SensingAssembler({UAV: TRIPLE})
    blobs = report_blobs(payload, ranges=(1523.0, math.nan, 900.0))
    assert [r for b in blobs for r in feed(assembler, b)] == []
    assert assembler.rejected["non_finite"] == 1


def test_beacon_not_in_triple_rejected(payload):
    assembler = mm.SensingAssembler({UAV: (2, 5, 8)})
    assert [r for b in report_blobs(payload) for r in feed(assembler, b)] == []
    assert assembler.rejected["beacon_not_in_triple"] == 1


def test_unknown_uav_rejected(payload):
    assembler = mm.SensingAssembler({UAV + 1: TRIPLE})
    for blob in report_blobs(payload):
        feed(assembler, blob)
    assert assembler.rejected["unknown_uav"] == 5


def test_telemetry_is_not_a_sensing_part(payload):
    assembler = mm.SensingAssembler({UAV: TRIPLE})
    autopilot_mav = mm.make_mav(UAV, mm.AUTOPILOT_COMPONENT_ID)
    blobs = report_blobs(payload)
    feed(assembler, mm.encode_local_position(autopilot_mav, SLOT_MS, (9.0, 9.0), H_V))
    assert [r for b in blobs for r in feed(assembler, b)] == [expected_report()]
    assert sum(assembler.rejected.values()) == 0
