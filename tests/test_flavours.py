"""Each autopilot flavour on its own, without processes: mode numbers, HEARTBEAT fields,
DO_SET_MODE decoding, what mode changes, arming and take-off need, the setpoint-loss failsafe
and the ground-station rules. Expected values are written out by hand from the ArduCopter
(flight-modes.html, GCS_MAVLINK_Copter::base_mode) and PX4 (px4_custom_mode.h, Commander.cpp)
documentation, not read back from the tables under test."""
from __future__ import annotations

import math

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as M

from scc import flavours
from scc.flavours import flavour
from scc.flavours.ardupilot import ARDUPILOT
from scc.flavours.base import ModeCommand, TargetAxes, TargetRefusal
from scc.flavours.px4 import PX4
from uav_sim.params import SPECS, ParamTable

CUSTOM = 1                                   # MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
ARDU_FLAGS = 16 | 64 | 1                     # STABILIZE_ENABLED | MANUAL_INPUT_ENABLED | CUSTOM
GUIDED_FLAG, ARMED_FLAG = 8, 128
PX4_AUTO_FLAGS = 16 | 8 | 4 | 1              # STABILIZE | GUIDED | AUTO | CUSTOM = 29
PX4_MANUAL_FLAGS = 64 | 16 | 1               # MANUAL_INPUT | STABILIZE | CUSTOM = 81


# --- registry ---------------------------------------------------------------------------------
def test_registry_by_name_and_by_heartbeat_autopilot_field():
    assert flavours.names() == ("ardupilot", "px4")
    assert flavour("ardupilot") is ARDUPILOT and flavour("px4") is PX4
    assert flavours.of_autopilot(3) is ARDUPILOT      # MAV_AUTOPILOT_ARDUPILOTMEGA
    assert flavours.of_autopilot(12) is PX4           # MAV_AUTOPILOT_PX4
    assert flavours.of_autopilot(0) is None and flavours.of_autopilot(None) is None


@pytest.mark.parametrize("bad", ["PX4", "betaflight", "", None])
def test_unknown_flavour_is_one_clear_error_naming_the_choices(bad):
    with pytest.raises(ValueError, match=r"unknown autopilot flavour .*'ardupilot', 'px4'"):
        flavour(bad)


# --- ArduCopter mode numbers and HEARTBEAT -------------------------------------------------------
ARDUCOPTER_NUMBERS = {"STABILIZE": 0, "ALT_HOLD": 2, "AUTO": 3, "GUIDED": 4, "LOITER": 5,
                      "RTL": 6, "LAND": 9, "POSHOLD": 16, "BRAKE": 17}


@pytest.mark.parametrize(("name", "number"), ARDUCOPTER_NUMBERS.items())
def test_arducopter_mode_numbers(name, number):
    assert ARDUPILOT.custom_mode(name) == number
    assert ARDUPILOT.command(name) == ModeCommand(CUSTOM, number, 0)
    assert ARDUPILOT.name_of_custom_mode(number) == name
    assert ARDUPILOT.name_of_command(CUSTOM, number, 0) == name


def test_arducopter_base_mode_flags():
    assert ARDUPILOT.base_mode("STABILIZE", armed=False) == ARDU_FLAGS            # 81
    assert ARDUPILOT.base_mode("ALT_HOLD", armed=True) == ARDU_FLAGS | ARMED_FLAG
    for name in ("GUIDED", "LOITER", "BRAKE", "LAND", "RTL", "POSHOLD"):        # position control
        assert ARDUPILOT.base_mode(name, armed=False) == ARDU_FLAGS | GUIDED_FLAG
    assert ARDUPILOT.base_mode("GUIDED", armed=True) == 217


# --- PX4 mode numbers and HEARTBEAT -------------------------------------------------------------
#: name -> (main, sub) of px4_custom_mode.h: MANUAL 1, ALTCTL 2, POSCTL 3, AUTO 4, ACRO 5,
#: OFFBOARD 6; AUTO sub modes TAKEOFF 2, LOITER 3, MISSION 4, RTL 5, LAND 6.
PX4_NUMBERS = {"MANUAL": (1, 0), "ALTCTL": (2, 0), "POSCTL": (3, 0), "ACRO": (5, 0),
               "OFFBOARD": (6, 0), "TAKEOFF": (4, 2), "LOITER": (4, 3), "MISSION": (4, 4),
               "RTL": (4, 5), "LAND": (4, 6)}


@pytest.mark.parametrize(("name", "main_sub"), PX4_NUMBERS.items())
def test_px4_custom_mode_packs_main_at_16_and_sub_at_24(name, main_sub):
    main, sub = main_sub
    packed = main * 65536 + sub * 16777216            # main << 16 | sub << 24, by hand
    assert PX4.custom_mode(name) == packed
    assert PX4.name_of_custom_mode(packed) == name
    assert PX4.command(name).main == main and PX4.command(name).sub == sub
    assert PX4.name_of_command(PX4.command(name).base_mode, main, sub) == name


def test_px4_hand_packed_values_and_the_shift_by_16_bug():
    assert PX4.custom_mode("LOITER") == 50593792     # 4 << 16 | 3 << 24
    assert PX4.custom_mode("OFFBOARD") == 393216      # 6 << 16
    assert PX4.custom_mode("TAKEOFF") == 33816576     # 4 << 16 | 2 << 24
    # LOITER with its sub mode shifted by 16 (ORed into the main mode) is main 7, STABILIZED
    assert PX4.name_of_custom_mode((4 << 16) | (3 << 16)) == "STABILIZED"
    # and a PX4 sub mode is never packed as an ArduCopter number
    assert PX4.custom_mode("LAND") != ARDUPILOT.custom_mode("LAND") == 9


def test_px4_base_mode_flags():
    for name in ("LOITER", "TAKEOFF", "OFFBOARD", "RTL", "LAND"):
        assert PX4.base_mode(name, armed=False) == PX4_AUTO_FLAGS              # 29
    assert PX4.base_mode("OFFBOARD", armed=True) == PX4_AUTO_FLAGS | ARMED_FLAG  # 157
    assert PX4.base_mode("MANUAL", armed=False) == PX4_MANUAL_FLAGS            # 81


@pytest.mark.parametrize("fl", [ARDUPILOT, PX4], ids=["ardupilot", "px4"])
def test_every_flown_mode_round_trips_through_pymavlink(fl):
    """What the vehicle sends in HEARTBEAT is what pymavlink (MAVProxy, the CC) decodes."""
    for name in fl.modes:
        hb = M.MAVLink_heartbeat_message(M.MAV_TYPE_QUADROTOR, fl.autopilot,
                                         fl.base_mode(name, True), fl.custom_mode(name), 0, 3)
        assert mavutil.mode_string_v10(hb) == name == fl.name_of(fl.custom_mode(name), hb.base_mode)


# --- DO_SET_MODE decoding: each flavour its own table ------------------------------------------------
def test_the_same_params_select_each_flavours_own_mode():
    assert ARDUPILOT.name_of_command(CUSTOM, 6, 0) == "RTL"          # COPTER_MODE 6
    assert PX4.name_of_command(CUSTOM, 6, 0) == "OFFBOARD"          # main mode 6
    assert ARDUPILOT.name_of_command(CUSTOM, 4, 3) == "GUIDED"       # param3 unused
    assert PX4.name_of_command(CUSTOM, 4, 3) == "LOITER"
    assert ARDUPILOT.name_of_command(CUSTOM, 17, 0) == "BRAKE"
    assert PX4.name_of_command(CUSTOM, 17, 0) is None               # no main mode 17
    assert PX4.name_of_command(CUSTOM, 4, 0) is None                # AUTO needs a sub mode
    assert PX4.name_of_command(CUSTOM, 2, 0) == "ALTCTL"
    assert PX4.name_of_command(CUSTOM, 2, 7) is None                # no sub mode 7 of ALTCTL
    assert PX4.name_of_command(CUSTOM, 4, 256) is None              # uint8 range


@pytest.mark.parametrize("fl", [ARDUPILOT, PX4], ids=["ardupilot", "px4"])
@pytest.mark.parametrize("params", [(0, 4, 0), (CUSTOM, 4.5, 3), (CUSTOM, math.nan, 0),
                                    (CUSTOM, -4, 3), (math.inf, 4, 3)])
def test_set_mode_params_that_select_nothing(fl, params):
    assert fl.name_of_command(*params) is None


def test_unknown_mode_names_are_refused_per_flavour():
    with pytest.raises(ValueError, match="px4 has no flight mode 'GUIDED'"):
        PX4.command("GUIDED")
    with pytest.raises(ValueError, match="ArduCopter.*'OFFBOARD'"):
        ARDUPILOT.command("OFFBOARD")


# --- what a mode change and arming need -----------------------------------------------------------
def test_offboard_needs_a_live_setpoint_stream_guided_does_not():
    assert PX4.mode_change_refusal("OFFBOARD", stream_alive=False) == \
        "Switching to Offboard is currently not available"
    assert PX4.mode_change_refusal("OFFBOARD", stream_alive=True) is None
    assert PX4.mode_change_refusal("LOITER", stream_alive=False) is None
    assert ARDUPILOT.mode_change_refusal("GUIDED", stream_alive=False) is None


def test_arming_preconditions():
    for mode in ("BRAKE", "LAND", "RTL"):                 # ArduCopter Mode::allows_arming
        assert ARDUPILOT.arming_refusal(mode, True) == "Arm: Mode not armable"
    for mode in ("STABILIZE", "ALT_HOLD", "GUIDED", "LOITER", "POSHOLD"):
        assert ARDUPILOT.arming_refusal(mode, False) is None
    assert PX4.arming_refusal("LAND", True) == "Arming denied: LAND mode"
    assert PX4.arming_refusal("RTL", True) == "Arming denied: RTL mode"
    assert PX4.arming_refusal("OFFBOARD", False) == "Arming denied: no offboard signal"
    assert PX4.arming_refusal("OFFBOARD", True) is None
    assert PX4.arming_refusal("LOITER", False) is None
    assert ARDUPILOT.mode_refused == M.MAV_RESULT_FAILED == 4
    assert PX4.mode_refused == M.MAV_RESULT_TEMPORARILY_REJECTED == 1
    assert ARDUPILOT.set_mode_ack_command == 11 and PX4.set_mode_ack_command == 176


def test_what_a_mode_change_and_a_disarm_clear():
    assert ARDUPILOT.clears_on_mode_change("LOITER") == (True, True)
    assert PX4.clears_on_mode_change("LOITER") == (False, True)
    assert PX4.clears_on_mode_change("TAKEOFF") == (False, False)    # keeps its own target
    assert ARDUPILOT.disarm_clears_targets and not PX4.disarm_clears_targets


# --- take-off --------------------------------------------------------------------------------------
def test_arducopter_takeoff_in_guided_relative_to_home():
    assert ARDUPILOT.takeoff_height(10.0, 100.0, 0.0) == 10.0
    assert ARDUPILOT.takeoff_height(math.nan, 100.0, 3.0) == 3.0      # PILOT_TKOFF_ALT
    assert ARDUPILOT.takeoff_height(0.0, 100.0, 3.0) == 3.0
    assert ARDUPILOT.takeoff_refusal(10.0, True, "GUIDED", True) is None
    assert ARDUPILOT.takeoff_refusal(10.0, False, "GUIDED", True) == M.MAV_RESULT_FAILED
    assert ARDUPILOT.takeoff_refusal(10.0, True, "LOITER", True) == M.MAV_RESULT_FAILED
    assert ARDUPILOT.takeoff_refusal(10.0, True, "GUIDED", False) == M.MAV_RESULT_FAILED
    assert ARDUPILOT.takeoff_refusal(0.0, True, "GUIDED", True) == M.MAV_RESULT_FAILED
    assert not ARDUPILOT.takeoff_switches_mode and ARDUPILOT.mode_after_takeoff("GUIDED") is None
    assert ARDUPILOT.takeoff_param7(10.0, 100.0) == 10.0


def test_px4_takeoff_is_auto_takeoff_at_an_amsl_altitude_then_hold():
    assert PX4.takeoff_height(112.5, 100.0, 2.5) == 12.5
    assert PX4.takeoff_height(math.nan, 100.0, 2.5) == 2.5            # MIS_TAKEOFF_ALT
    assert PX4.takeoff_refusal(12.5, False, "LOITER", True) is None   # arms later
    assert PX4.takeoff_refusal(PX4.takeoff_height(90.0, 100.0, 2.5), True, "LOITER", True) \
        == M.MAV_RESULT_DENIED
    assert PX4.takeoff_switches_mode and PX4.takeoff_mode == "TAKEOFF"
    assert PX4.mode_after_takeoff("TAKEOFF") == "LOITER"
    assert PX4.mode_after_takeoff("OFFBOARD") is None
    assert PX4.takeoff_param7(10.0, 100.0) == 110.0


# --- setpoints and the setpoint-loss failsafe ----------------------------------------------------------
def test_setpoint_acceptance():
    assert ARDUPILOT.setpoint_refusal("GUIDED") is None
    assert ARDUPILOT.setpoint_refusal("LOITER") == "Setpoint ignored: mode LOITER, needs GUIDED"
    assert PX4.setpoint_refusal("LOITER") is None and PX4.setpoints_are_a_stream
    assert not ARDUPILOT.setpoints_are_a_stream


def test_failsafe_clock():
    # ArduCopter's guided timeout: from the last velocity/acceleration target, once
    assert ARDUPILOT.failsafe_since(True, True, False, 5.0, 7.0) == 5.0
    assert ARDUPILOT.failsafe_since(True, False, False, 5.0, 7.0) is None   # position target
    assert ARDUPILOT.failsafe_since(False, False, False, 5.0, 7.0) is None
    assert ARDUPILOT.failsafe_since(True, True, True, 5.0, 7.0) is None     # already stopped
    # PX4's offboard loss: from the last setpoint of any kind
    assert PX4.failsafe_since(False, False, False, 5.0, 7.0) == 7.0
    assert PX4.failsafe_since(True, False, True, 5.0, 7.0) == 7.0
    assert PX4.failsafe_keeps_setpoint and not ARDUPILOT.failsafe_keeps_setpoint


@pytest.mark.parametrize(("fl", "rows"), [
    (ARDUPILOT, {0: "GUIDED", 1: "BRAKE", 2: "LOITER", 3: "LAND", 4: "LOITER", 5: "LOITER"}),
    (PX4, {0: "POSCTL", 1: "ALTCTL", 2: "LOITER", 3: "RTL", 4: "LAND", 5: "LOITER"}),
], ids=["SCC_FS_ACT", "COM_OBL_RC_ACT"])
def test_failsafe_action_rows(fl, rows):
    """Every value of the action parameter (unknown ones hold)."""
    assert {action: fl.failsafe_mode(action) for action in range(6)} == rows


def test_failsafe_configuration_per_flavour():
    assert ARDUPILOT.stop_in_mission_on_failsafe == "GUIDED" and PX4.stop_in_mission_on_failsafe is None
    # sil.failsafe_action brake / hold
    assert ARDUPILOT.failsafe_mode(ARDUPILOT.failsafe_action_of["brake"]) == "BRAKE"
    assert ARDUPILOT.failsafe_mode(ARDUPILOT.failsafe_action_of["hold"]) == "LOITER"
    assert PX4.failsafe_action_of == {"brake": 5, "hold": 0}
    assert ARDUPILOT.param_names["failsafe_timeout_s"] == "GUID_TIMEOUT"
    assert PX4.param_names["failsafe_timeout_s"] == "COM_OF_LOSS_T"
    assert PX4.param_names["failsafe_action"] == "COM_OBL_RC_ACT"


# --- the ground station's procedure ---------------------------------------------------------------
def test_how_a_ground_station_brings_each_into_the_mission():
    assert PX4.arms_before_mission_mode and not ARDUPILOT.arms_before_mission_mode
    assert not PX4.mission_mode_ready(0.5) and PX4.mission_mode_ready(1.0)
    assert ARDUPILOT.mission_mode_ready(0.0)
    assert (ARDUPILOT.mission_mode, PX4.mission_mode) == ("GUIDED", "OFFBOARD")
    assert (ARDUPILOT.boot_mode, PX4.boot_mode) == ("STABILIZE", "LOITER")


# --- identity and parameters ------------------------------------------------------------------------
def test_identity():
    assert ARDUPILOT.truth_msg_id == 108 and PX4.truth_msg_id == 115   # SIM_STATE / HIL_STATE_Q.
    assert ARDUPILOT.sw_version == (4, 5, 7) and PX4.sw_version == (1, 15, 4)


def test_parameter_names_units_and_encoding():
    values = {s.key: 1.0 for s in SPECS} | {"speed_limit_mps": 12.0, "sysid": 7.0}
    ardu, px4 = ParamTable(ARDUPILOT, values), ParamTable(PX4, values)
    assert "ARMING_CHECK" in ardu.names() and "ARMING_CHECK" not in px4.names()
    assert len(ardu) == len(px4) + 1
    assert ardu.value(ardu.index_of("WPNAV_SPEED")) == 1200.0          # cm/s
    assert px4.value(px4.index_of("MPC_XY_VEL_MAX")) == 12.0           # m/s
    assert ardu.encode(ardu.index_of("SYSID_THISMAV"))[1] == 7.0       # C cast
    assert px4.encode(px4.index_of("MAV_SYS_ID"))[1] == pytest.approx(9.8e-45)  # int bytes
    assert ParamTable("px4", values).names() == px4.names()
    i = px4.index_of("COM_OBL_RC_ACT")
    assert px4.set(i, 2) is not None and px4.set(i, 3) is None          # 2 is no PX4 action
    j = ardu.index_of("SCC_FS_ACT")
    assert ardu.set(j, 4) is not None and ardu.set(j, 3) is None


def test_type_masks_read_bit_by_bit_as_each_autopilot_documents():
    """ArduCopter: a group is ignored if any of its bits is set; FORCE_SET refused only with the
    acceleration used; position + acceleration is no GUIDED mix. PX4: per axis, x/y in pairs,
    every axis needs something (PositionControl::_inputValid)."""
    velocity = TargetAxes(False, False, True, True, False)
    assert ARDUPILOT.target_axes(0x0FC7) == PX4.target_axes(0x0FC7) == velocity   # MAVProxy
    assert isinstance(ARDUPILOT.target_axes(0x0C38), TargetRefusal)
    assert PX4.target_axes(0x0C38) == TargetAxes(True, True, False, False, True)
    assert ARDUPILOT.target_axes(0x0FC3) == velocity                  # z bit alone: no position
    assert PX4.target_axes(0x0FC3) == TargetAxes(False, True, True, True, False)
    for mask in (0x0E3F, 0x0FFF):                                     # a force; nothing
        assert isinstance(ARDUPILOT.target_axes(mask), TargetRefusal)
        assert isinstance(PX4.target_axes(mask), TargetRefusal)
    assert isinstance(PX4.target_axes(0x0DFE), TargetRefusal)         # x without y
    assert isinstance(PX4.target_axes(0x0DC7 | 0x0004 | 0x0020 | 0x0100), TargetRefusal)  # no z
    assert ARDUPILOT.refused_target_stops and not PX4.refused_target_stops


def test_mission_rules():
    assert ARDUPILOT.mission.home_is_item_0 and not PX4.mission.home_is_item_0
    assert PX4.mission.clears_all_types and not ARDUPILOT.mission.clears_all_types
    assert (ARDUPILOT.mission.retry_s, ARDUPILOT.mission.timeout_s) == (1.0, 8.0)   # upload_timeout_ms
