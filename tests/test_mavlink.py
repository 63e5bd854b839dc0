"""The MAVLink stack (scc.mavlink): real pymavlink frames through the senders, the receiver and
the assembler."""

from __future__ import annotations

import itertools
import math
import struct

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from scc.mavlink import commands, heartbeat, ids, ranging, setpoints, statustext
from scc.mavlink.node import Node, make_mav
from scc.mavlink.ranging import SensingAssembler, SensingReport
from scc.mavlink.receive import PARSE_ERRORS, Receiver

UAV = 3
TRIPLE = (2, 5, 7)
SLOT_MS = 12_000
H_V = 50.0


def f32(value: float) -> float:
    """float32 rounding, as on the wire."""
    return float(np.float32(value))


def receiver() -> Receiver:
    return Receiver(make_mav(ids.CC_SYSTEM_ID, 0))


def parse(blob: bytes) -> list[ids.Message]:
    """All good messages of ``blob``; fails the test if any frame is bad."""
    rx = receiver()
    messages = rx.feed(blob)
    assert rx.counters == {name: 0 for name in PARSE_ERRORS}
    return messages


def parse_one(blob: bytes) -> ids.Message:
    """The single message of ``blob``."""
    messages = parse(blob)
    assert len(messages) == 1
    return messages[0]


def sent(node: Node, send, *args, **kwargs) -> bytes:
    """What ``send(node.mav, ...)`` sent, as one datagram."""
    send(node.mav, *args, **kwargs)
    return node.take_bytes()


def craft_v2_frame(msgid: int, payload: bytes, crc_extra: int, sysid: int = 255) -> bytes:
    """A MAVLink 2 frame built by hand (header, payload, CRC with ``crc_extra``), component 190."""
    fields = (0xFD, len(payload), 0, 0, 0, sysid, 190, msgid & 0xFFFF, msgid >> 16)
    header = struct.pack("<BBBBBBBHB", *fields)
    crc = mavlink2.x25crc(header[1:] + payload)
    crc.accumulate(bytes([crc_extra]))
    return header + payload + struct.pack("<H", crc.crc)


@pytest.fixture
def cc() -> Node:
    return Node(ids.CC_SYSTEM_ID, ids.CC_COMPONENT_ID)


@pytest.fixture
def payload() -> Node:
    return Node(UAV, ids.SENSING_COMPONENT_ID)


RANGES = (1523.4567, 2210.25, 987.125)


def report_blobs(payload: Node, slot_ms: int = SLOT_MS, ranges=RANGES) -> list[bytes]:
    velocity, acceleration = (0.31, -1.7), (0.05, -0.02)
    return ranging.report_parts(payload.mav, slot_ms, TRIPLE, ranges, velocity, acceleration, H_V)


# --- framing -----------------------------------------------------------------------------------


def test_make_mav_packs_mavlink2_and_advances_seq(cc):
    first = sent(cc, commands.send_arm, 1, True)
    second = sent(cc, commands.send_arm, 1, True)
    assert first[0] == 0xFD and second[0] == 0xFD
    assert cc.mav.robust_parsing is True
    assert [m.get_seq() for m in parse(first + second)] == [0, 1]


def test_make_mav_rejects_bad_ids():
    with pytest.raises(ValueError, match="system_id"):
        make_mav(0, 1)
    with pytest.raises(ValueError, match="component_id"):
        make_mav(1, 256)


def test_hand_crafted_frame_matches_pymavlink(cc):
    """The crafting helper is right: a hand-made HEARTBEAT parses as a good message."""
    body = struct.pack("<IBBBBB", 4, 2, 0, 1, 3, 3)
    msg = parse_one(craft_v2_frame(0, body, mavlink2.MAVLink_heartbeat_message.crc_extra))
    assert msg.get_type() == "HEARTBEAT" and msg.custom_mode == 4


# --- encoders round trip -----------------------------------------------------------------------


def test_accel_target_round_trip(cc):
    msg = parse_one(sent(cc, setpoints.send_accel_target, UAV, SLOT_MS, 1.2345678, -0.987654321))
    target = setpoints.decode_accel_target(msg)
    assert msg.get_type() == "SET_POSITION_TARGET_LOCAL_NED"
    assert (target.source_system, target.target_system, target.slot_ms) == (255, UAV, SLOT_MS)
    assert target.coordinate_frame == mavlink2.MAV_FRAME_LOCAL_NED
    assert target.type_mask == ids.ACCEL_ONLY_TYPE_MASK == 0x0C3F
    assert setpoints.is_accel_only(target.type_mask)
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
    parts = [ranging.decode_sensing_part(m) for blob in report_blobs(payload) for m in parse(blob)]
    assert [(p.kind, p.beacon_id) for p in parts] == [
        ("range", 2), ("velocity", None), ("acceleration", None), ("range", 5), ("range", 7)
    ]
    assert all(p.uav == UAV and p.slot_ms == SLOT_MS for p in parts)


def test_sensing_report_must_come_from_payload_component():
    with pytest.raises(ValueError, match="ranging payload component 158"):
        report_blobs(Node(UAV, ids.AUTOPILOT_COMPONENT_ID))


def test_sensing_report_shape_checked(payload):
    with pytest.raises(ValueError, match="3 beacons"):
        ranging.report_parts(payload.mav, 0, (1, 2), (1.0, 2.0), (0, 0), (0, 0), H_V)
    with pytest.raises(ValueError, match="distinct"):
        ranging.report_parts(payload.mav, 0, (1, 1, 2), (1.0, 2.0, 3.0), (0, 0), (0, 0), H_V)


def test_local_position_round_trip():
    autopilot = Node(UAV, ids.AUTOPILOT_COMPONENT_ID)
    msg = parse_one(sent(autopilot, ranging.send_local_position, SLOT_MS, (2.5, -0.1), H_V))
    assert msg.time_boot_ms == SLOT_MS and math.isnan(msg.x) and math.isnan(msg.y)
    assert (msg.z, msg.vx, msg.vy, msg.vz) == (f32(-H_V), 2.5, f32(-0.1), 0.0)
    assert ranging.decode_sensing_part(msg) is None  # telemetry, not a sensing part


def test_heartbeat_round_trip():
    autopilot = Node(UAV, ids.AUTOPILOT_COMPONENT_ID)
    msg = parse_one(sent(autopilot, heartbeat.send_heartbeat, 129, ids.MODE_OFFBOARD, mavlink2.MAV_STATE_ACTIVE))
    assert msg.type == mavlink2.MAV_TYPE_QUADROTOR
    assert msg.autopilot == mavlink2.MAV_AUTOPILOT_GENERIC
    assert (msg.base_mode, msg.custom_mode) == (129, 4)
    assert msg.system_status == mavlink2.MAV_STATE_ACTIVE


def test_command_ack_round_trip():
    autopilot = Node(UAV, ids.AUTOPILOT_COMPONENT_ID)
    msg = parse_one(sent(autopilot, commands.send_command_ack, 400, mavlink2.MAV_RESULT_DENIED, 255, 190))
    assert (msg.command, msg.result, msg.target_system, msg.target_component) == (400, 2, 255, 190)


def test_statustext_short_and_chunked():
    autopilot = Node(UAV, ids.AUTOPILOT_COMPONENT_ID)
    joiner = statustext.StatusTextAssembler()
    short = parse_one(sent(autopilot, statustext.send_statustext, mavlink2.MAV_SEVERITY_WARNING, "hello"))
    assert (short.severity, short.text, short.id) == (4, "hello", 0)
    assert joiner.accept(short) == statustext.StatusText(UAV, 4, "hello")
    for text in ("x" * 50, "y" * 51, "z" * 100, "w" * 137):
        chunks = parse(sent(autopilot, statustext.send_statustext, mavlink2.MAV_SEVERITY_INFO, text))
        results = [joiner.accept(c) for c in chunks]
        assert results[:-1] == [None] * (len(chunks) - 1)
        assert results[-1] == statustext.StatusText(UAV, mavlink2.MAV_SEVERITY_INFO, text)
    with pytest.raises(ValueError, match="ASCII"):
        statustext.send_statustext(autopilot.mav, 4, "m/s\u00b2")
    assert autopilot.take() == []                       # refused before anything is sent


def test_command_encoders_round_trip(cc):
    arm, disarm, mode, sensing, request = (
        parse_one(sent(cc, commands.send_arm, UAV, True)),
        parse_one(sent(cc, commands.send_arm, UAV, False)),
        parse_one(sent(cc, commands.send_set_mode, UAV, ids.MODE_OFFBOARD)),
        parse_one(sent(cc, commands.send_request_sensing, UAV, SLOT_MS)),
        parse_one(sent(cc, commands.send_request_message, UAV, ids.HEARTBEAT_MSG_ID)),
    )
    assert arm.command == disarm.command == mavlink2.MAV_CMD_COMPONENT_ARM_DISARM
    assert (arm.param1, disarm.param1) == (1.0, 0.0)
    assert (mode.command, mode.param1, mode.param2) == (mavlink2.MAV_CMD_DO_SET_MODE, 1.0, 4.0)
    assert sensing.command == mavlink2.MAV_CMD_REQUEST_MESSAGE
    assert (sensing.param1, sensing.param2) == (251.0, SLOT_MS)
    assert commands.decode_sensing_request(sensing) == SLOT_MS
    assert (request.command, request.param1) == (mavlink2.MAV_CMD_REQUEST_MESSAGE, 0.0)
    assert commands.decode_sensing_request(request) is None
    for msg in (arm, mode, sensing, request):
        assert (msg.target_system, msg.target_component) == (UAV, 1)


def test_sensing_request_slot_must_fit_float32(cc):
    commands.send_request_sensing(cc.mav, UAV, 2**24)
    with pytest.raises(ValueError, match="slot_ms"):
        commands.send_request_sensing(cc.mav, UAV, 2**24 + 1)
    assert len(cc.take()) == 1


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


# --- parser ------------------------------------------------------------------------------------


def test_stream_mode_joins_split_frames(cc):
    parser = Receiver(make_mav(ids.CC_SYSTEM_ID, 0), datagram=False)
    frame = sent(cc, commands.send_arm, UAV, True)
    assert parser.feed(frame[:7]) == []
    assert [m.get_type() for m in parser.feed(frame[7:])] == ["COMMAND_LONG"]
    assert parser.counters["bad_frame"] == 0


def test_truncated_datagram_does_not_swallow_the_next(cc):
    parser = receiver()
    assert parser.feed(b"\xfd\xff\x00") == []
    assert parser.counters["bad_frame"] == 1
    assert [m.get_type() for m in parser.feed(sent(cc, commands.send_arm, UAV, True))] == ["COMMAND_LONG"]


# --- sensing assembler ----------------------------------------------------------------------------


def cc_messages(blob: bytes) -> list[ids.Message]:
    return receiver().feed(blob)


def feed(assembler: SensingAssembler, blob: bytes) -> list[SensingReport]:
    reports = [assembler.accept(m) for m in cc_messages(blob)]
    return [r for r in reports if r is not None]


def expected_report(slot_ms: int = SLOT_MS) -> SensingReport:
    return SensingReport(
        UAV,
        slot_ms,
        {2: f32(1523.4567), 5: f32(2210.25), 7: f32(987.125)},
        (f32(0.31), f32(-1.7)),
        (f32(0.05), f32(-0.02)),
    )


@pytest.mark.parametrize("order", list(itertools.permutations(range(3))))
def test_report_assembled_in_any_order(payload, order):
    assembler = SensingAssembler({UAV: TRIPLE, 4: (1, 2, 3)})
    assembler.set_slot(SLOT_MS)
    blobs = report_blobs(payload)
    reports = [r for k in order for r in feed(assembler, blobs[k])]
    assert reports == [expected_report()]
    assert sum(assembler.rejected.values()) == 0


def test_duplicate_part_rejected(payload):
    assembler = SensingAssembler({UAV: TRIPLE})
    blobs = report_blobs(payload)
    feed(assembler, blobs[1])
    feed(assembler, blobs[1])
    assert assembler.rejected["duplicate"] == 1
    assert feed(assembler, blobs[0]) + feed(assembler, blobs[2]) == [expected_report()]
    assert feed(assembler, blobs[0]) == []  # after completion, too
    assert assembler.rejected["duplicate"] == 4


def test_late_part_rejected(payload):
    assembler = SensingAssembler({UAV: TRIPLE})
    blobs = report_blobs(payload, slot_ms=SLOT_MS)
    feed(assembler, blobs[0])
    assembler.set_slot(SLOT_MS + 1000)
    assert assembler.expired == 1
    assert feed(assembler, blobs[1]) == [] and assembler.rejected["late"] == 1
    with pytest.raises(ValueError, match="backwards"):
        assembler.set_slot(SLOT_MS)


def test_parts_after_the_deadline_are_late_and_counted_per_beacon_link(payload):
    """Real time: once the CC closed the slot at its report deadline, the rest of that slot's
    report is late (missed work), not a report completed after it was used."""
    assembler = SensingAssembler({UAV: TRIPLE})
    assembler.set_slot(SLOT_MS)
    blobs = report_blobs(payload, slot_ms=SLOT_MS)
    feed(assembler, blobs[1])                             # in time
    assembler.close()
    assert feed(assembler, blobs[0]) + feed(assembler, blobs[2]) == []
    assert assembler.late_parts == 2                      # two beacon links, not five frames
    assert assembler.rejected["late"] == 4                # blob 0 holds velocity and IMU too
    assembler.set_slot(SLOT_MS + 1000)                    # the next slot is open again
    assert feed(assembler, report_blobs(payload, slot_ms=SLOT_MS + 1000)[0]) == []
    assert assembler.late_parts == 2


def test_nan_range_rejected(payload):
    assembler = SensingAssembler({UAV: TRIPLE})
    blobs = report_blobs(payload, ranges=(1523.0, math.nan, 900.0))
    assert [r for b in blobs for r in feed(assembler, b)] == []
    assert assembler.rejected["non_finite"] == 1


def test_beacon_not_in_triple_rejected(payload):
    assembler = SensingAssembler({UAV: (2, 5, 8)})
    assert [r for b in report_blobs(payload) for r in feed(assembler, b)] == []
    assert assembler.rejected["beacon_not_in_triple"] == 1


def test_unknown_uav_rejected(payload):
    assembler = SensingAssembler({UAV + 1: TRIPLE})
    for blob in report_blobs(payload):
        feed(assembler, blob)
    assert assembler.rejected["unknown_uav"] == 5


def test_telemetry_is_not_a_sensing_part(payload):
    assembler = SensingAssembler({UAV: TRIPLE})
    autopilot = Node(UAV, ids.AUTOPILOT_COMPONENT_ID)
    blobs = report_blobs(payload)
    feed(assembler, sent(autopilot, ranging.send_local_position, SLOT_MS, (9.0, 9.0), H_V))
    assert [r for b in blobs for r in feed(assembler, b)] == [expected_report()]
    assert sum(assembler.rejected.values()) == 0
