"""The simulated autopilot, through real pymavlink frames: identity and modes per flavour,
housekeeping, parameters, setpoints, arming, take-off, failsafe, bad input."""
from __future__ import annotations

import math
import struct

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as M

from scc.config import load_scenario
from scc.flavours import flavour
from scc.mavlink.geodesy import Origin
from scc.mavlink.ids import ACCEL_ONLY_TYPE_MASK, CC_COMPONENT_ID, CC_SYSTEM_ID, Mav, Message
from scc.mavlink.node import Node, make_mav
from scc.mavlink.outbox import outbox_of
from scc.mavlink.receive import Receiver
from scc.mavlink.signing import key_of
from scc.mavlink.truth import ground_truth
from scc.world import World
from tests.conftest import CONFIGS
from uav_sim.telemetry import StreamSchedule
from uav_sim.vehicle import SimVehicle, stream_phase

UAV = 3
FLAVOURS = ("ardupilot", "px4")
BOOT = 1000.0


@pytest.fixture(scope="module")
def quiet_world() -> World:
    """The paper's scenario without process noise: the inner loops alone."""
    sc = load_scenario(CONFIGS / "paper.yaml", ["dynamics.process_noise_intensity_x_m2ps3=0",
                                                "dynamics.process_noise_intensity_y_m2ps3=0"])
    return World.build(sc)


@pytest.fixture
def gcs() -> Mav:
    """A GCS with MAVSDK's default system id (245), not the CC's 255."""
    return make_mav(245, 190)


def vehicle(world, name: str, clocked: bool = False) -> SimVehicle:
    return SimVehicle(world, UAV, 2, flavour=name, clocked=clocked, boot_wall_s=BOOT)


def msgs(frames: list[bytes]) -> list[Message]:
    parser = Receiver(make_mav(CC_SYSTEM_ID, 0))
    out = [m for f in frames for m in parser.feed(f)]
    assert sum(parser.counters.values()) == 0
    return out


def of_type(frames: list[bytes], kind: str) -> list[Message]:
    return [m for m in msgs(frames) if m.get_type() == kind]


def ack(frames: list[bytes], command: int) -> int:
    (a,) = [m for m in of_type(frames, "COMMAND_ACK") if m.command == command]
    return a.result


def packed(gcs: Mav, message: str, *fields) -> bytes:
    """The frame of ``gcs.<message>_send(*fields)``, taken from the GCS's outbox."""
    getattr(gcs, f"{message}_send")(*fields)
    return outbox_of(gcs).take_bytes()


def cmd(gcs: Mav, command: int, *params: float, component: int = 1) -> bytes:
    values = list(params) + [0.0] * (7 - len(params))
    return packed(gcs, "command_long", UAV, component, command, 0, *values)


def set_mode(v: SimVehicle, gcs: Mav, name: str, wall: float) -> int:
    """DO_SET_MODE as pymavlink/MAVSDK send it (MAVSDK also sets SAFETY_ARMED in param1)."""
    c = flavour(v.autopilot.flavour.name).command(name)
    base = c.base_mode | M.MAV_MODE_FLAG_SAFETY_ARMED
    return ack(v.handle(cmd(gcs, M.MAV_CMD_DO_SET_MODE, base, c.main, c.sub), wall), M.MAV_CMD_DO_SET_MODE)


def heartbeat(v: SimVehicle) -> Message:
    """A HEARTBEAT sent now (taken from the autopilot's outbox with anything queued there)."""
    v.autopilot.send_heartbeat()
    return of_type(v.autopilot.node.take(), "HEARTBEAT")[-1]


def mode_name(v: SimVehicle) -> str:
    return mavutil.mode_string_v10(heartbeat(v))


def arm(v: SimVehicle, gcs: Mav, wall: float, arm_: bool = True, force: bool = False) -> int:
    return ack(v.handle(cmd(gcs, M.MAV_CMD_COMPONENT_ARM_DISARM, float(arm_), 21196.0 if force else 0.0),
                        wall), M.MAV_CMD_COMPONENT_ARM_DISARM)


def target(gcs: Mav, mask: int, pos=(0, 0, 0), vel=(0, 0, 0), acc=(0, 0, 0),
           frame: int = M.MAV_FRAME_LOCAL_NED, time_ms: int = 0) -> bytes:
    gcs.set_position_target_local_ned_send(time_ms, UAV, 1, frame, mask, *pos, *vel, *acc, 0.3, 0.0)
    return outbox_of(gcs).take_bytes()


# MAVSDK's type masks (offboard_impl.cpp): yaw used for position/velocity, ignored for acceleration.
VEL_MASK = 0b0000_1001_1100_0111
POS_MASK = 0b0000_1001_1111_1000
ACC_MASK = ACCEL_ONLY_TYPE_MASK


def run(v: SimVehicle, start: float, seconds: float, step: float = 0.02, gcs_frames=None) -> list[bytes]:
    """Poll the free-running vehicle over ``seconds`` of wall time; all frames it sent."""
    out: list[bytes] = []
    n = int(round(seconds / step))
    for i in range(1, n + 1):
        wall = start + i * step
        if gcs_frames is not None:
            out += v.handle(gcs_frames(wall), wall)
        out += v.poll(wall)
    return out


def flying(world, gcs, name: str, height: float = 10.0) -> tuple[SimVehicle, float]:
    """A standalone vehicle taken off to ``height`` in its mission mode (wall clock returned)."""
    v = vehicle(world, name)
    wall = BOOT + 0.1
    if name == "ardupilot":
        assert set_mode(v, gcs, "GUIDED", wall) == 0
        assert arm(v, gcs, wall) == 0
        assert ack(v.handle(cmd(gcs, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, height), wall),
                   M.MAV_CMD_NAV_TAKEOFF) == 0
    else:
        v.autopilot.params.set(v.autopilot.params.index_of("MIS_TAKEOFF_ALT"), height)
        assert arm(v, gcs, wall) == 0
        assert ack(v.handle(cmd(gcs, M.MAV_CMD_NAV_TAKEOFF, *[math.nan] * 7), wall),
                   M.MAV_CMD_NAV_TAKEOFF) == 0
    run(v, wall, height / 1.0 + 8)
    assert abs(v.altitude_m - height) < 0.02
    return v, wall + height + 8


# --- identity and modes -----------------------------------------------------------------------------


@pytest.mark.parametrize("name", FLAVOURS)
def test_heartbeat_identity_and_boot_mode(paper_world, name):
    v = vehicle(paper_world, name)
    hb = heartbeat(v)
    assert hb.type == M.MAV_TYPE_QUADROTOR
    assert hb.autopilot == (M.MAV_AUTOPILOT_ARDUPILOTMEGA if name == "ardupilot" else M.MAV_AUTOPILOT_PX4)
    assert mode_name(v) == ("STABILIZE" if name == "ardupilot" else "LOITER")
    assert hb.system_status == M.MAV_STATE_STANDBY and not hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED


def test_ardupilot_base_mode_as_arducopter_sets_it(paper_world, gcs):
    v = vehicle(paper_world, "ardupilot")
    common = (M.MAV_MODE_FLAG_STABILIZE_ENABLED | M.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
              | M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED)
    assert heartbeat(v).base_mode == common
    set_mode(v, gcs, "GUIDED", BOOT)
    arm(v, gcs, BOOT)
    assert heartbeat(v).base_mode == common | M.MAV_MODE_FLAG_GUIDED_ENABLED | M.MAV_MODE_FLAG_SAFETY_ARMED


@pytest.mark.parametrize("name", FLAVOURS)
def test_every_flown_mode_set_and_decoded_by_pymavlink(paper_world, gcs, name):
    v = vehicle(paper_world, name)
    v, wall = flying(paper_world, gcs, name)
    for mode in flavour(name).modes:
        if name == "px4" and mode == "OFFBOARD":
            v.handle(target(gcs, VEL_MASK), wall)
        assert set_mode(v, gcs, mode, wall) == M.MAV_RESULT_ACCEPTED, mode
        assert mode_name(v) == mode
        assert v.autopilot.mode == mode


@pytest.mark.parametrize(("name", "mode", "result"), [
    ("ardupilot", "ACRO", M.MAV_RESULT_FAILED), ("ardupilot", "AUTO", M.MAV_RESULT_FAILED),
    ("px4", "MISSION", M.MAV_RESULT_TEMPORARILY_REJECTED), ("px4", "ACRO", M.MAV_RESULT_TEMPORARILY_REJECTED)])
def test_modes_not_flown_are_refused_as_the_autopilot_refuses(paper_world, gcs, name, mode, result):
    v = vehicle(paper_world, name)
    before = v.autopilot.mode
    assert set_mode(v, gcs, mode, BOOT) == result
    assert v.autopilot.mode == before


@pytest.mark.parametrize(("name", "ack_command"), [("ardupilot", 11), ("px4", 176)])
def test_set_mode_message_is_acked_like_the_autopilot(paper_world, gcs, name, ack_command):
    v = vehicle(paper_world, name)
    fl = flavour(name)
    mode = "LAND" if name == "px4" else "GUIDED"
    frame = packed(gcs, "set_mode", UAV, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, fl.custom_mode(mode))
    assert ack(v.handle(frame, BOOT), ack_command) == M.MAV_RESULT_ACCEPTED
    assert mode_name(v) == mode


def test_px4_refuses_offboard_until_setpoints_stream(paper_world, gcs):
    v = vehicle(paper_world, "px4")
    assert set_mode(v, gcs, "OFFBOARD", BOOT) == M.MAV_RESULT_TEMPORARILY_REJECTED
    v.handle(target(gcs, VEL_MASK), BOOT + 1.0)
    timeout = v.autopilot.params["failsafe_timeout_s"]
    assert set_mode(v, gcs, "OFFBOARD", BOOT + 1.0 + timeout + 0.5) == M.MAV_RESULT_TEMPORARILY_REJECTED
    v.handle(target(gcs, VEL_MASK), BOOT + 10.0)
    assert set_mode(v, gcs, "OFFBOARD", BOOT + 10.2) == M.MAV_RESULT_ACCEPTED


# --- housekeeping --------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", FLAVOURS)
def test_heartbeat_1hz_and_light_default_streams_without_any_tick(paper_world, name):
    v = SimVehicle(paper_world, UAV, 2, flavour=name, clocked=True, boot_wall_s=BOOT)
    sent = [(BOOT + i * 0.05, m.get_type()) for i in range(201) for m in msgs(v.poll(BOOT + i * 0.05))]
    kinds = [kind for _, kind in sent]
    phase = stream_phase(UAV)                  # 0.854 s after boot, then every second
    assert 0.8 < phase < 0.9
    for kind in ("HEARTBEAT", "SYS_STATUS", "EXTENDED_SYS_STATE", "GLOBAL_POSITION_INT", "LOCAL_POSITION_NED"):
        late = [wall - (BOOT + phase + n) for n, wall in enumerate(w for w, k in sent if k == kind)]
        assert len(late) == 10 and all(0 <= x < 0.05 for x in late), (kind, late)
    assert "ATTITUDE" not in kinds and "SIM_STATE" not in kinds and "HIL_STATE_QUATERNION" not in kinds
    assert v.poll(BOOT + 10.01) == []        # nothing due: nothing sent


def test_a_changed_interval_keeps_the_vehicles_phase_and_a_fleet_spreads_its_sends():
    s = StreamSchedule(origin_s=100.0, phase=0.25)
    s.set({1: 1.0, 2: 5.0}, 100.0)
    assert s.earliest == 100.25                           # 1 s grid: 100.25, 101.25, ...
    assert s.due(100.25) == [1] and s.due(101.0) == [] and s.due(101.3) == [1, 2]   # 5 s: 101.25
    s.set({1: 1.0, 2: 5.0}, 101.4)                        # unchanged: nothing moves
    assert s.due(102.0) == [] and s.earliest == 102.25
    s.set({1: 5.0, 2: 5.0}, 102.0)                        # 1 -> 5 s: the next point of its 5 s grid
    assert s.due(106.0) == [] and s.due(106.25) == [1, 2]
    assert s.due(120.0) == [1, 2] and s.earliest == 121.25   # late: no catching up, phase kept
    with pytest.raises(ValueError):
        StreamSchedule(phase=1.0)
    # 500 vehicles told at once to send every 5 s: at most 3 of them in any 20 ms (not 500)
    schedules = [StreamSchedule(0.0, stream_phase(j)) for j in range(1, 501)]
    for sch in schedules:
        sch.set({1: 5.0}, 3.0)
    firsts = sorted(sch.earliest for sch in schedules)
    assert 3.0 <= firsts[0] and firsts[-1] < 8.0
    assert max(np.searchsorted(firsts, t + 0.02) - np.searchsorted(firsts, t) for t in firsts) <= 3


def test_one_sequence_counter_for_the_autopilot(paper_world, gcs):
    v = vehicle(paper_world, "ardupilot")
    frames = run(v, BOOT, 3.0, gcs_frames=lambda w: cmd(gcs, M.MAV_CMD_REQUEST_MESSAGE, 0))
    seqs = [m.get_seq() for m in msgs(frames)]
    assert all((b - a) % 256 == 1 for a, b in zip(seqs, seqs[1:]))
    assert {m.get_srcComponent() for m in msgs(frames)} == {1}


def test_a_failsafe_noticed_by_handle_goes_out_before_the_replies(quiet_world, gcs):
    v, wall = flying(quiet_world, gcs, "ardupilot")
    v.handle(target(gcs, ACC_MASK, acc=(0.1, 0.0, 0.0)), wall)
    frames = v.handle(cmd(gcs, M.MAV_CMD_REQUEST_MESSAGE, 0), wall + 5.0)   # past the timeout
    kinds = [m.get_type() for m in msgs(frames)]
    # the failsafe's notice and its mode change (announced at once), then the request's replies
    assert kinds == ["STATUSTEXT", "HEARTBEAT", "COMMAND_ACK", "HEARTBEAT"]
    announced = msgs(frames)[1]
    assert mavutil.mode_mapping_acm[announced.custom_mode] == "BRAKE"   # pymavlink's table
    seqs = [m.get_seq() for m in msgs(frames)]
    assert seqs == sorted(seqs)


@pytest.mark.parametrize("name", FLAVOURS)
def test_set_message_interval_and_data_streams(paper_world, gcs, name):
    v = vehicle(paper_world, name)
    truth = M.MAVLINK_MSG_ID_SIM_STATE if name == "ardupilot" else M.MAVLINK_MSG_ID_HIL_STATE_QUATERNION
    assert ack(v.handle(cmd(gcs, M.MAV_CMD_SET_MESSAGE_INTERVAL, truth, 1e5), BOOT), 511) == 0
    frames = run(v, BOOT, 2.0)
    kind = "SIM_STATE" if name == "ardupilot" else "HIL_STATE_QUATERNION"
    assert 19 <= len(of_type(frames, kind)) <= 21
    (interval,) = of_type(v.handle(cmd(gcs, M.MAV_CMD_GET_MESSAGE_INTERVAL, truth), BOOT + 2), "MESSAGE_INTERVAL")
    assert interval.interval_us == 100000
    v.handle(cmd(gcs, M.MAV_CMD_SET_MESSAGE_INTERVAL, truth, -1), BOOT + 2.0)
    assert of_type(run(v, BOOT + 2, 2.0), kind) == []
    assert ack(v.handle(cmd(gcs, M.MAV_CMD_SET_MESSAGE_INTERVAL, 9999, 1e5), BOOT + 4), 511) == M.MAV_RESULT_UNSUPPORTED
    # REQUEST_DATA_STREAM as MAVProxy sends it: all streams at 4 Hz, then position off
    v.handle(packed(gcs, "request_data_stream", UAV, 1, M.MAV_DATA_STREAM_ALL, 4, 1), BOOT + 4)
    frames = run(v, BOOT + 4, 2.0)
    assert 7 <= len(of_type(frames, "ATTITUDE")) <= 9 and 7 <= len(of_type(frames, "GLOBAL_POSITION_INT")) <= 9
    name_sr = "SR0_POSITION" if name == "ardupilot" else "SCC_SR_POSITION"
    assert v.autopilot.params.value(v.autopilot.params.index_of(name_sr)) == 4
    v.handle(packed(gcs, "request_data_stream", UAV, 1, M.MAV_DATA_STREAM_POSITION, 0, 0), BOOT + 6)
    assert of_type(run(v, BOOT + 6, 2.0), "GLOBAL_POSITION_INT") == []


@pytest.mark.parametrize("name", FLAVOURS)
def test_autopilot_version_on_request(paper_world, gcs, name):
    v = vehicle(paper_world, name)
    for frame in (cmd(gcs, M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION),
                  cmd(gcs, M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, 1)):
        (version,) = of_type(v.handle(frame, BOOT), "AUTOPILOT_VERSION")
        bytewise = bool(version.capabilities & M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE)
        assert bytewise == (name == "px4")
        encoding = "PARAM_ENCODE_BYTEWISE" if name == "px4" else "PARAM_ENCODE_C_CAST"
        announced = {n for n, e in M.enums["MAV_PROTOCOL_CAPABILITY"].items()
                     if e.name != "MAV_PROTOCOL_CAPABILITY_ENUM_END" and version.capabilities & n}
        assert {M.enums["MAV_PROTOCOL_CAPABILITY"][n].name[len("MAV_PROTOCOL_CAPABILITY_"):]
                for n in announced} == {           # what the vehicle does, nothing it does not
            "MAVLINK2", "COMMAND_INT", "SET_POSITION_TARGET_LOCAL_NED",
            "SET_POSITION_TARGET_GLOBAL_INT", "MISSION_INT", "MISSION_FLOAT", "PARAM_FLOAT", encoding}
        assert version.flight_sw_version & 0xFF == M.FIRMWARE_VERSION_TYPE_OFFICIAL


@pytest.mark.parametrize("name", FLAVOURS)
def test_every_command_long_and_int_is_acked(paper_world, gcs, name):
    v = vehicle(paper_world, name)
    assert ack(v.handle(cmd(gcs, M.MAV_CMD_DO_SET_SERVO, 1, 1500), BOOT), M.MAV_CMD_DO_SET_SERVO) == M.MAV_RESULT_UNSUPPORTED
    frame = packed(gcs, "command_int", UAV, 1, 0, M.MAV_CMD_DO_REPOSITION, 0, 0, 0, 0, 0, 0, 1, 2, 3)
    assert ack(v.handle(frame, BOOT), M.MAV_CMD_DO_REPOSITION) == M.MAV_RESULT_UNSUPPORTED
    frame = packed(gcs, "command_int", UAV, 1, 0, M.MAV_CMD_REQUEST_MESSAGE, 0, 0, 242, 0, 0, 0, 0, 0, 0)
    assert ack(v.handle(frame, BOOT), M.MAV_CMD_REQUEST_MESSAGE) == 0
    assert v.autopilot.counters["unsupported_command"] == 2


# --- parameters -------------------------------------------------------------------------------------------


def decode_param(name: str, m: Message) -> float:
    """As MAVProxy's handle_px4_param_value decodes PX4 (bytewise) integers."""
    if name == "px4" and m.param_type != M.MAV_PARAM_TYPE_REAL32:
        return struct.unpack("<i", struct.pack("<f", m.param_value))[0]
    return m.param_value


@pytest.mark.parametrize("name", FLAVOURS)
def test_param_protocol(paper_world, gcs, name):
    v = vehicle(paper_world, name)
    values = of_type(v.handle(packed(gcs, "param_request_list", UAV, 1), BOOT), "PARAM_VALUE")
    assert sorted(m.param_index for m in values) == list(range(len(values)))
    assert {m.param_count for m in values} == {len(values)}
    by_name = {m.param_id: decode_param(name, m) for m in values}
    sysid, timeout = ("SYSID_THISMAV", "GUID_TIMEOUT") if name == "ardupilot" else ("MAV_SYS_ID", "COM_OF_LOSS_T")
    assert by_name[sysid] == UAV and by_name[timeout] == pytest.approx(3.0)
    (one,) = of_type(v.handle(packed(gcs, "param_request_read", UAV, 1, timeout.encode(), -1), BOOT), "PARAM_VALUE")
    assert one.param_id == timeout
    (same,) = of_type(v.handle(packed(gcs, "param_request_read", UAV, 1, b"", one.param_index), BOOT), "PARAM_VALUE")
    assert same.param_id == timeout
    (new,) = of_type(v.handle(packed(gcs, "param_set", UAV, 1, timeout.encode(), 1.5, M.MAV_PARAM_TYPE_REAL32), BOOT), "PARAM_VALUE")
    assert new.param_value == 1.5 and v.autopilot.params["failsafe_timeout_s"] == 1.5
    refused = v.handle(packed(gcs, "param_set", UAV, 1, timeout.encode(), -4.0, M.MAV_PARAM_TYPE_REAL32), BOOT)
    assert of_type(refused, "PARAM_VALUE")[0].param_value == 1.5
    assert "outside" in of_type(refused, "STATUSTEXT")[0].text
    assert v.handle(packed(gcs, "param_set", UAV, 1, b"NO_SUCH_PARAM", 1, M.MAV_PARAM_TYPE_REAL32), BOOT) == []
    assert v.autopilot.counters["param_unknown"] == 1 and v.autopilot.counters["param_refused"] == 1


def test_a_refused_param_set_is_answered_in_sequence_order_on_a_signed_link(paper_world):
    """PARAM_VALUE, then the chunked STATUSTEXT saying why, packed in the order they go out: a
    signed ground station accepts all of them (the STATUSTEXT was once packed before the
    PARAM_VALUE but sent after it, and a signed receiver dropped it as replayed)."""
    key = key_of("param protocol test")
    v = vehicle(paper_world, "ardupilot")
    v.sign_with(key)
    station = Node(245, 190)
    station.sign(key)
    station.mav.param_set_send(UAV, 1, b"GUID_TIMEOUT", -4.0, M.MAV_PARAM_TYPE_REAL32)
    replies = [m for f in v.handle(station.take_bytes(), BOOT) for m in station.parse(f)]
    assert sum(station.counters.values()) == 0
    assert [m.get_type() for m in replies] == ["PARAM_VALUE", "STATUSTEXT", "STATUSTEXT"]
    seqs = [m.get_seq() for m in replies]
    assert seqs == list(range(seqs[0], seqs[0] + 3))
    assert replies[0].param_value == pytest.approx(3.0) and replies[1].id == seqs[1] + 1
    assert "outside" in "".join(m.text for m in replies[1:])


def test_px4_integer_params_bytewise_and_settable(paper_world, gcs):
    v = vehicle(paper_world, "px4")
    value = struct.unpack("<f", struct.pack("<i", 4))[0]
    (new,) = of_type(v.handle(packed(gcs, "param_set", UAV, 1, b"COM_OBL_RC_ACT", value, M.MAV_PARAM_TYPE_INT32), BOOT), "PARAM_VALUE")
    assert decode_param("px4", new) == 4 and v.autopilot.params["failsafe_action"] == 4


# --- position telemetry ----------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", FLAVOURS)
def test_position_telemetry_and_ground_truth(quiet_world, gcs, name):
    v, wall = flying(quiet_world, gcs, name)
    truth_id = 108 if name == "ardupilot" else 115
    v.handle(target(gcs, VEL_MASK, vel=(1.0, -0.5, 0.0)), wall)
    run(v, wall, 1.0)
    frames = [f for i in (32, 33, truth_id) for f in v.handle(cmd(gcs, M.MAV_CMD_REQUEST_MESSAGE, i), wall + 1.0)]
    lpn, = of_type(frames, "LOCAL_POSITION_NED")
    gpi, = of_type(frames, "GLOBAL_POSITION_INT")
    origin = Origin.of(quiet_world.scenario)
    hp = quiet_world.hps[UAV - 1]
    assert math.isfinite(lpn.x) and math.isfinite(lpn.y)
    assert (lpn.x, lpn.y) == pytest.approx(tuple(v.x[:2]), abs=0.05)
    assert lpn.z == pytest.approx(-v.altitude_m, abs=0.05)
    north, east = origin.to_local_e7(gpi.lat, gpi.lon)
    assert (north - hp[0], east - hp[1]) == pytest.approx(tuple(v.x[:2]), abs=0.05)
    (home,) = of_type(v.handle(cmd(gcs, M.MAV_CMD_REQUEST_MESSAGE, 242), wall + 1), "HOME_POSITION")
    assert origin.to_local_e7(home.latitude, home.longitude) == pytest.approx(tuple(hp), abs=0.02)
    assert (lpn.vx, lpn.vy) == pytest.approx(tuple(v.x[2:4]), abs=1e-5)
    truth = ground_truth(of_type(frames, "SIM_STATE" if name == "ardupilot" else "HIL_STATE_QUATERNION")[0], origin)
    assert (truth.north_m - hp[0], truth.east_m - hp[1]) == pytest.approx(tuple(v.x[:2]), abs=0.02)
    assert truth.up_m == pytest.approx(v.altitude_m, abs=0.01)
    assert (truth.vn, truth.ve) == pytest.approx(tuple(v.x[2:4]), abs=0.01)
    assert (truth.an, truth.ae) == pytest.approx(tuple(v.x[4:6]), abs=0.01)


# --- setpoints and inner loops ----------------------------------------------------------------------------------


@pytest.mark.parametrize("name", FLAVOURS)
def test_velocity_position_and_acceleration_targets_move_the_vehicle(quiet_world, gcs, name):
    v, wall = flying(quiet_world, gcs, name)
    v.autopilot.params.set_key("failsafe_timeout_s", 60.0)
    v.handle(target(gcs, VEL_MASK, vel=(2.0, -1.0, 0.0)), wall)
    if name == "px4":
        assert set_mode(v, gcs, "OFFBOARD", wall) == 0
    run(v, wall, 8.0)
    assert (v.x[2], v.x[3]) == pytest.approx((2.0, -1.0), abs=0.25)
    wall += 8
    v.handle(target(gcs, POS_MASK, pos=(30.0, 20.0, -15.0)), wall)
    run(v, wall, 40.0)
    assert (v.x[0], v.x[1]) == pytest.approx((30.0, 20.0), abs=1.5)
    assert v.altitude_m == pytest.approx(15.0, abs=0.2)
    wall += 40
    x0 = v.x[0]
    v.handle(target(gcs, ACC_MASK, acc=(1.0, 0.0, 0.0)), wall)
    run(v, wall, 2.0)
    assert v.x[2] > 1.5 and v.x[0] > x0 + 1.5


def test_inner_loops_are_stable_from_a_large_step(quiet_world, gcs):
    v, wall = flying(quiet_world, gcs, "ardupilot")
    v.handle(target(gcs, POS_MASK, pos=(500.0, -300.0, -10.0)), wall)
    run(v, wall, 150.0, step=0.1)
    err = math.hypot(v.x[0] - 500.0, v.x[1] + 300.0)
    assert err < 1.5 and math.hypot(v.x[2], v.x[3]) < 0.5


@pytest.mark.parametrize(("name", "mask", "frame", "reason"), [
    ("ardupilot", 0b0000_1111_1111_1111, M.MAV_FRAME_LOCAL_NED, "unsupported_type_mask"),
    ("ardupilot", 0b0000_1100_0011_1000, M.MAV_FRAME_LOCAL_NED, "unsupported_type_mask"),  # pos + acc
    ("ardupilot", ACC_MASK | M.POSITION_TARGET_TYPEMASK_FORCE_SET, M.MAV_FRAME_LOCAL_NED, "unsupported_type_mask"),
    ("ardupilot", ACC_MASK, M.MAV_FRAME_GLOBAL, "unsupported_frame"),
    ("px4", 0b0000_1111_1111_1111, M.MAV_FRAME_LOCAL_NED, "unsupported_type_mask"),
    ("px4", ACC_MASK | M.POSITION_TARGET_TYPEMASK_FORCE_SET, M.MAV_FRAME_LOCAL_NED, "unsupported_type_mask"),
    ("px4", 0b0000_1101_1111_1110, M.MAV_FRAME_LOCAL_NED, "unsupported_type_mask")])   # x without y
def test_unflyable_targets_refused_with_a_rate_limited_statustext(paper_world, gcs, name, mask, frame, reason):
    """ArduCopter stops in GUIDED ("input is not valid so stop"), PX4 keeps the held target."""
    v, wall = flying(paper_world, gcs, name)
    v.handle(target(gcs, POS_MASK, pos=(5.0, 0.0, -10.0)), wall)
    if name == "px4":
        assert set_mode(v, gcs, "OFFBOARD", wall) == 0
    held = v.autopilot.guidance
    assert held.law == "position"
    frames = []
    for i in range(40):
        frames += v.handle(target(gcs, mask, acc=(1.0, 0.0, 0.0), frame=frame), wall + 1 + i * 0.025)
    assert len(of_type(frames, "STATUSTEXT")) == 3                  # a burst of 3, then quiet
    assert v.autopilot.counters[reason] == 40 and v.autopilot.counters["statustext_suppressed"] == 37
    if name == "ardupilot":
        assert v.autopilot.guidance.law == "stop" and v.autopilot.setpoint is None
        assert v.autopilot.mode == "GUIDED"
    else:
        assert v.autopilot.guidance == held


# Every ignore bit as each autopilot reads it: (mask, ArduCopter flies it, PX4 flies it).
MASKS = [
    (0x0FC7, True, True),            # MAVProxy's `velocity`: FORCE_SET, acceleration ignored
    (0x0DC7, True, True),            # velocity (FORCE_SET clear)
    (0x0DF8, True, True),            # position
    (0x0C38, False, True),           # position + acceleration: PX4 feed-forward, ArduCopter invalid
    (0x0FC3, True, True),            # velocity, z bit clear: ArduCopter velocity, PX4 velocity at z
    (0x0C3F, True, True),            # acceleration (the CC's), yaw and yaw rate ignored
    (0x0E3F, False, False),          # acceleration + FORCE_SET: a force, refused by both
    (0x0FFF, False, False),          # nothing
    (0xFDC7, True, True),            # the unused high bits ignored
]


@pytest.mark.parametrize(("mask", "ardupilot", "px4"), MASKS)
@pytest.mark.parametrize("name", FLAVOURS)
def test_type_mask_bits_read_as_each_autopilot_reads_them(paper_world, gcs, name, mask, ardupilot, px4):
    v = vehicle(paper_world, name)
    v.handle(target(gcs, mask, pos=(1.0, 2.0, -3.0), vel=(1.0, 0.0, 0.0), acc=(0.5, 0.0, 0.0)), BOOT)
    flies = {"ardupilot": ardupilot, "px4": px4}[name]
    assert v.autopilot.counters["unsupported_type_mask"] == (0 if flies else 1)


@pytest.mark.parametrize("name", FLAVOURS)
def test_one_autopilot_reads_each_mask_of_a_changing_stream_as_its_own(paper_world, gcs, name):
    """The masks of MASKS in turn, twice, to one autopilot: each counted as that mask reads
    (a reading kept for the wrong mask, or the first mask's reading reused, miscounts), and a
    non-finite value only in a field the mask ignores does not refuse it."""
    v = vehicle(paper_world, name)
    refused, wall = 0, BOOT
    for mask, ardupilot, px4 in MASKS + MASKS:
        flies = {"ardupilot": ardupilot, "px4": px4}[name]
        wall += 0.05
        v.handle(target(gcs, mask, pos=(1.0, 2.0, -3.0), vel=(1.0, 0.0, 0.0), acc=(0.5, 0.0, 0.0)), wall)
        refused += not flies
        assert v.autopilot.counters["unsupported_type_mask"] == refused, hex(mask)
    nan = math.nan
    v.handle(target(gcs, ACC_MASK, pos=(nan, nan, nan), vel=(nan, nan, nan), acc=(0.5, 0.0, 0.0)), wall + 0.05)
    v.handle(target(gcs, 0x0DC7, pos=(nan, nan, nan), vel=(1.0, 0.0, 0.0), acc=(nan, nan, nan)), wall + 0.1)
    assert v.autopilot.counters["non_finite"] == 0
    v.handle(target(gcs, 0x0DC7, pos=(0.0, 0.0, 0.0), vel=(1.0, nan, 0.0), acc=(0.0, 0.0, 0.0)), wall + 0.15)
    v.handle(target(gcs, 0x0DF8, pos=(0.0, 0.0, nan), vel=(0.0, 0.0, 0.0), acc=(0.0, 0.0, 0.0)), wall + 0.2)
    assert v.autopilot.counters["non_finite"] == 2


def test_mavproxy_velocity_flies_north_and_px4_flies_a_velocity_at_a_held_height(quiet_world, gcs):
    v, wall = flying(quiet_world, gcs, "ardupilot", height=5.0)
    v.handle(target(gcs, 0x0FC7, vel=(1.0, 0.0, 0.0), frame=M.MAV_FRAME_BODY_NED), wall)
    run(v, wall, 2.5)
    assert v.x[2] == pytest.approx(1.0, abs=0.1) and v.altitude_m == pytest.approx(5.0, abs=0.05)
    p, wall = flying(quiet_world, gcs, "px4", height=5.0)
    p.autopilot.params.set_key("failsafe_timeout_s", 60.0)
    xy_velocity_z_position = 0x0DC3 | M.POSITION_TARGET_TYPEMASK_X_IGNORE | M.POSITION_TARGET_TYPEMASK_Y_IGNORE
    p.handle(target(gcs, xy_velocity_z_position, pos=(0.0, 0.0, -8.0), vel=(0.0, 1.5, 0.0)), wall)
    assert set_mode(p, gcs, "OFFBOARD", wall) == 0
    run(p, wall, 6.0)
    assert p.x[3] == pytest.approx(1.5, abs=0.1) and p.altitude_m == pytest.approx(8.0, abs=0.2)


def test_over_limit_and_non_finite_accelerations_refused(paper_world, gcs):
    v, wall = flying(paper_world, gcs, "ardupilot")
    v.handle(target(gcs, ACC_MASK, acc=(1e6, 0.0, 0.0)), wall)
    v.handle(target(gcs, ACC_MASK, acc=(math.nan, 0.0, 0.0)), wall + 10)
    assert v.autopilot.counters["over_limit"] == 1 and v.autopilot.counters["non_finite"] == 1
    assert v.autopilot.setpoint is None


def test_ardupilot_ignores_setpoints_outside_guided(quiet_world, gcs):
    v, wall = flying(quiet_world, gcs, "ardupilot")
    set_mode(v, gcs, "LOITER", wall)
    v.handle(target(gcs, VEL_MASK, vel=(3.0, 0.0, 0.0)), wall)
    run(v, wall, 3.0)
    assert abs(v.x[2]) < 0.3 and v.autopilot.counters["denied_mode"] == 1


@pytest.mark.parametrize(("name", "frame"), [("ardupilot", M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT),
                                             ("px4", M.MAV_FRAME_GLOBAL_INT)])
def test_global_position_targets_fly_to_that_place(quiet_world, gcs, name, frame):
    v, wall = flying(quiet_world, gcs, name)
    origin, hp = Origin.of(quiet_world.scenario), quiet_world.hps[UAV - 1]
    lat, lon = origin.to_global_e7(hp[0] + 20.0, hp[1] - 10.0)
    alt = 15.0 + (origin.alt_m if frame == M.MAV_FRAME_GLOBAL_INT else 0.0)
    v.autopilot.params.set_key("failsafe_timeout_s", 60.0)
    v.handle(packed(gcs, "set_position_target_global_int", 0, UAV, 1, frame, POS_MASK, lat, lon, alt,
                    0, 0, 0, 0, 0, 0, 0, 0), wall)
    if name == "px4":
        assert set_mode(v, gcs, "OFFBOARD", wall) == 0
    run(v, wall, 40.0)
    assert (v.x[0], v.x[1]) == pytest.approx((20.0, -10.0), abs=0.3)
    assert v.altitude_m == pytest.approx(15.0, abs=0.1)


def test_offset_frame_targets_are_relative_to_the_vehicle(paper_world, gcs):
    v, wall = flying(paper_world, gcs, "ardupilot")
    x0, y0 = float(v.x[0]), float(v.x[1])
    v.handle(target(gcs, POS_MASK, pos=(10.0, 0.0, 0.0), frame=M.MAV_FRAME_LOCAL_OFFSET_NED), wall)
    sp = v.autopilot.setpoint
    assert sp.pos[:2] == pytest.approx((x0 + 10.0, y0)) and -sp.pos[2] == pytest.approx(v.altitude_m)


# --- arming and take-off ------------------------------------------------------------------------------------------


@pytest.mark.parametrize(("name", "mode", "armable"), [
    ("ardupilot", "BRAKE", False), ("ardupilot", "LAND", False), ("ardupilot", "RTL", False),
    ("ardupilot", "GUIDED", True), ("ardupilot", "LOITER", True),
    ("px4", "LAND", False), ("px4", "RTL", False), ("px4", "POSCTL", True), ("px4", "LOITER", True)])
def test_arming_refused_in_modes_that_do_not_allow_it(paper_world, gcs, name, mode, armable):
    v = vehicle(paper_world, name)
    assert set_mode(v, gcs, mode, BOOT) == 0
    result = arm(v, gcs, BOOT)
    assert (result == 0) == armable and v.autopilot.armed == armable
    if not armable:
        assert result == flavour(name).mode_refused and v.autopilot.counters["arm_refused"] == 1


@pytest.mark.parametrize("name", FLAVOURS)
def test_disarm_in_flight_needs_force(paper_world, gcs, name):
    v, wall = flying(paper_world, gcs, name)
    assert arm(v, gcs, wall, arm_=False) == flavour(name).mode_refused
    assert v.autopilot.armed
    assert arm(v, gcs, wall, arm_=False, force=True) == 0
    assert not v.autopilot.armed
    run(v, wall, 3.0)
    assert v.altitude_m == 0.0                  # it fell


def test_ardupilot_takeoff_needs_guided_and_armed(paper_world, gcs):
    v = vehicle(paper_world, "ardupilot")
    takeoff = cmd(gcs, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 10.0)
    assert ack(v.handle(takeoff, BOOT), 22) == M.MAV_RESULT_FAILED        # disarmed, STABILIZE
    arm(v, gcs, BOOT)
    assert ack(v.handle(takeoff, BOOT), 22) == M.MAV_RESULT_FAILED        # not GUIDED
    set_mode(v, gcs, "GUIDED", BOOT)
    assert ack(v.handle(takeoff, BOOT), 22) == 0
    states = [m.landed_state for m in of_type(run(v, BOOT, 12.0), "EXTENDED_SYS_STATE")]
    assert states[0] == M.MAV_LANDED_STATE_TAKEOFF and states[-1] == M.MAV_LANDED_STATE_IN_AIR, states
    assert v.altitude_m == pytest.approx(10.0, abs=0.02) and mode_name(v) == "GUIDED"
    assert np.array_equal(v.x[:2], [0.0, 0.0]) or not v.clocked   # noise only while airborne


def test_a_target_ends_an_ardupilot_guided_takeoff(paper_world, gcs):
    """ArduCopter's GUIDED take-off is a sub-mode that a new target replaces: an acceleration
    target sent while still climbing is flown at once (it was once ignored until the climb
    ended, so the CC's first command of the mission was lost)."""
    v = vehicle(paper_world, "ardupilot")
    assert set_mode(v, gcs, "GUIDED", BOOT) == 0 and arm(v, gcs, BOOT) == 0
    assert ack(v.handle(cmd(gcs, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 10.0), BOOT), 22) == 0
    run(v, BOOT, 2.0)                                         # climbing, not there yet
    assert 0.5 < v.altitude_m < 9.0
    v.handle(target(gcs, ACC_MASK, acc=(0.5, 0.0, 0.0)), BOOT + 2.0)
    g = v.autopilot.guidance
    assert g.law == "accel" and g.xy == pytest.approx((0.5, 0.0))


def test_px4_takeoff_ends_in_hold(paper_world, gcs):
    v, _ = flying(paper_world, gcs, "px4", height=6.0)
    assert mode_name(v) == "LOITER"


@pytest.mark.parametrize("name", FLAVOURS)
def test_land_descends_and_disarms(paper_world, gcs, name):
    v, wall = flying(paper_world, gcs, name, height=4.0)
    assert ack(v.handle(cmd(gcs, M.MAV_CMD_NAV_LAND), wall), M.MAV_CMD_NAV_LAND) == 0
    run(v, wall, 15.0)
    assert v.altitude_m == 0.0 and not v.autopilot.armed


def test_clocked_vehicle_takes_off_at_its_hp_before_the_first_tick_without_noise(paper_world):
    gcs = make_mav(CC_SYSTEM_ID, CC_COMPONENT_ID)     # a SIL vehicle obeys the CC only
    v = SimVehicle(paper_world, UAV, 2, flavour="ardupilot", clocked=True, boot_wall_s=BOOT)
    set_mode(v, gcs, "GUIDED", BOOT)
    arm(v, gcs, BOOT)
    v.handle(cmd(gcs, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 50.0), BOOT)
    run(v, BOOT, 30.0, step=0.05)
    assert v.altitude_m == pytest.approx(50.0, abs=0.15)
    assert np.array_equal(v.x, np.zeros(6)) and v.slot == -1


# --- failsafe ---------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize(("name", "action", "mode"), [
    ("ardupilot", 1, "BRAKE"), ("ardupilot", 2, "LOITER"), ("ardupilot", 3, "LAND"),
    ("px4", 5, "LOITER"), ("px4", 0, "POSCTL"), ("px4", 4, "LAND")])
def test_setpoint_loss_failsafe_after_the_param_timeout(paper_world, gcs, name, action, mode):
    v, wall = flying(paper_world, gcs, name)
    v.autopilot.params.set_key("failsafe_timeout_s", 1.5)
    v.autopilot.params.set_key("failsafe_action", action)
    v.handle(target(gcs, ACC_MASK, acc=(0.5, 0.0, 0.0)), wall)
    if name == "px4":
        assert set_mode(v, gcs, "OFFBOARD", wall) == 0
    quiet = run(v, wall, 1.4)
    assert mode_name(v) == flavour(name).mission_mode and of_type(quiet, "STATUSTEXT") == []
    frames = run(v, wall + 1.4, 0.2)            # no frame comes in: poll alone raises it
    assert mode_name(v) == mode and v.autopilot.in_failsafe
    (notice,) = of_type(frames, "STATUSTEXT")
    assert notice.severity == M.MAV_SEVERITY_CRITICAL and mode in notice.text
    assert heartbeat(v).system_status == M.MAV_STATE_CRITICAL
    assert of_type(run(v, wall + 1.6, 5.0), "STATUSTEXT") == [] and v.autopilot.counters["failsafe"] == 1
    v.handle(target(gcs, ACC_MASK, acc=(0.5, 0.0, 0.0)), wall + 6.6)
    assert set_mode(v, gcs, flavour(name).mission_mode, wall + 6.6) == 0     # leave it
    assert not v.autopilot.in_failsafe and v.autopilot.mode == flavour(name).mission_mode


def test_ardupilot_stop_in_guided_action_and_position_targets_never_time_out(quiet_world, gcs):
    v, wall = flying(quiet_world, gcs, "ardupilot")
    v.autopilot.params.set_key("failsafe_action", 0)
    v.handle(target(gcs, VEL_MASK, vel=(2.0, 0.0, 0.0)), wall)
    run(v, wall, 12.0)
    assert mode_name(v) == "GUIDED" and abs(v.x[2]) < 0.1 and v.autopilot.counters["failsafe"] == 1
    v.handle(target(gcs, POS_MASK, pos=(0.0, 0.0, -10.0)), wall + 12)
    run(v, wall + 12, 20.0)
    assert v.autopilot.counters["failsafe"] == 1 and v.autopilot.guidance.law == "position"


# --- addressing and bad input ------------------------------------------------------------------------------------------


def test_any_gcs_by_default_only_one_when_enforced(paper_world):
    v = vehicle(paper_world, "ardupilot")
    mavsdk = make_mav(245, 190)
    assert arm(v, mavsdk, BOOT) == 0
    v.autopilot.params.set_key("gcs_enforce", 1)
    assert v.handle(cmd(mavsdk, M.MAV_CMD_COMPONENT_ARM_DISARM, 0), BOOT) == []
    assert v.autopilot.counters["wrong_sysid"] == 1 and v.autopilot.armed
    assert arm(v, make_mav(255, 190), BOOT, arm_=False) == 0


def test_sil_vehicle_obeys_the_cc_only(paper_world, gcs):
    v = SimVehicle(paper_world, UAV, 2, flavour="ardupilot", clocked=True, boot_wall_s=BOOT)
    assert v.handle(cmd(gcs, M.MAV_CMD_COMPONENT_ARM_DISARM, 1), BOOT) == []
    assert not v.autopilot.armed and v.autopilot.counters["wrong_sysid"] == 1
    assert arm(v, make_mav(CC_SYSTEM_ID, CC_COMPONENT_ID), BOOT) == 0


def test_frames_for_other_systems_and_the_payload_are_not_answered(paper_world, gcs):
    v = vehicle(paper_world, "ardupilot")
    other = packed(gcs, "command_long", UAV + 1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)
    payload = cmd(gcs, M.MAV_CMD_REQUEST_MESSAGE, 251, 1000, component=158)
    assert v.handle(other, BOOT) == [] and v.handle(payload, BOOT) == []
    assert v.autopilot.counters["wrong_sysid"] == 1 and v.autopilot.counters["other_component"] == 1


def test_system_time_from_anyone_changes_nothing(paper_world, gcs):
    v = SimVehicle(paper_world, UAV, 2, flavour="ardupilot", clocked=True, boot_wall_s=BOOT)
    for sysid in (255, 245, 1):
        sender = make_mav(sysid, 190)
        assert v.handle(packed(sender, "system_time", 1, 5000), BOOT) == []
    assert v.slot == -1 and sum(v.autopilot.counters.values()) == 0


def test_timesync_answered(paper_world, gcs):
    v = vehicle(paper_world, "px4")
    (reply,) = of_type(v.handle(packed(gcs, "timesync", 0, 123456), BOOT + 2), "TIMESYNC")
    assert reply.ts1 == 123456 and reply.tc1 == pytest.approx(2e9, rel=1e-6)


VALID = [
    lambda g: cmd(g, M.MAV_CMD_COMPONENT_ARM_DISARM, 1),
    lambda g: cmd(g, M.MAV_CMD_DO_SET_MODE, 1, 4),
    lambda g: target(g, VEL_MASK, vel=(1, 2, 0)),
    lambda g: packed(g, "param_set", UAV, 1, b"GUID_TIMEOUT", 2.0, 9),
    lambda g: packed(g, "param_request_list", UAV, 1),
    lambda g: packed(g, "request_data_stream", UAV, 1, 0, 10, 1),
    lambda g: packed(g, "set_mode", UAV, 1, 6),
]


@settings(max_examples=150, deadline=None)
@given(st.lists(st.tuples(st.integers(0, len(VALID) - 1), st.binary(max_size=40),
                          st.integers(0, 300), st.integers(1, 255)), min_size=1, max_size=6),
       st.sampled_from(FLAVOURS))
def test_no_input_crashes_the_vehicle(paper_world, blobs, name):
    v = vehicle(paper_world, name)
    g = make_mav(245, 190)
    wall = BOOT
    for which, garbage, where, xor in blobs:
        frame = bytearray(VALID[which](g))
        frame[where % len(frame)] ^= xor
        for blob in (bytes(frame), garbage, garbage + bytes(frame), bytes(frame[: where % len(frame)])):
            wall += 0.05
            v.handle(blob, wall)
            v.poll(wall)
    assert arm(v, g, wall + 1) in (0, flavour(name).mode_refused)     # still answering


@pytest.mark.parametrize("value", [math.nan, math.inf, -1e30, 1e30])
def test_hostile_field_values_never_raise(paper_world, gcs, value):
    v, wall = flying(paper_world, gcs, "ardupilot")
    for command in (400, 176, 22, 511, 512, 510, 21, 20):
        v.handle(cmd(gcs, command, value, value, value, value, value, value, value), wall)
    v.handle(target(gcs, POS_MASK, pos=(value, value, value)), wall)
    v.handle(packed(gcs, "param_set", UAV, 1, b"SR0_POSITION", value, 4), wall)
    run(v, wall, 2.0)
    assert all(math.isfinite(c) for c in v.x) and math.isfinite(v.altitude_m)


def test_standalone_noise_only_while_airborne(paper_world, gcs):
    v = vehicle(paper_world, "ardupilot")
    run(v, BOOT, 5.0)
    assert np.array_equal(v.x, np.zeros(6))
    v, wall = flying(paper_world, gcs, "ardupilot")
    assert not np.array_equal(v.x, np.zeros(6))


def test_a_stalled_caller_gets_one_heartbeat_not_a_burst(paper_world):
    v = vehicle(paper_world, "ardupilot")
    v.poll(BOOT)
    late = of_type(v.poll(BOOT + 5.0), "HEARTBEAT")
    assert len(late) == 1
    assert of_type(v.poll(BOOT + 5.5), "HEARTBEAT") == []
    assert len(of_type(v.poll(BOOT + 6.01), "HEARTBEAT")) == 1


@pytest.mark.parametrize("name", FLAVOURS)
@pytest.mark.parametrize("bad", [math.nan, math.inf, 1e6])
def test_refused_setpoints_do_not_feed_the_failsafe_timer(paper_world, gcs, name, bad):
    """A stream of refused targets (NaN, inf, over the limit) is no setpoint stream: the
    failsafe fires after the timeout from the last good one, as if nothing came."""
    v, wall = flying(paper_world, gcs, name)
    v.autopilot.params.set_key("failsafe_timeout_s", 1.5)
    v.handle(target(gcs, ACC_MASK, acc=(0.5, 0.0, 0.0)), wall)
    if name == "px4":
        assert set_mode(v, gcs, "OFFBOARD", wall) == 0
    for i in range(1, 15):                              # 10 Hz of garbage for 1.4 s
        v.handle(target(gcs, ACC_MASK, acc=(bad, 0.0, 0.0)), wall + 0.1 * i)
    assert mode_name(v) == flavour(name).mission_mode
    run(v, wall + 1.4, 0.3, gcs_frames=lambda _: target(gcs, ACC_MASK, acc=(bad, 0.0, 0.0)))
    assert v.autopilot.in_failsafe and v.autopilot.counters["failsafe"] == 1
