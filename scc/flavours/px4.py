"""PX4 (MAV_AUTOPILOT_PX4): everything the SIL's autopilot and CC do differently for it, in one
place.

Modes (https://docs.px4.io/main/en/flight_modes/, ``px4_custom_mode.h``)
    ``custom_mode`` packs ``main_mode << 16 | sub_mode << 24``: main MANUAL 1, ALTCTL 2,
    POSCTL 3, AUTO 4, ACRO 5, OFFBOARD 6, STABILIZED 7; AUTO's sub modes READY 1, TAKEOFF 2,
    LOITER 3, MISSION 4, RTL 5, LAND 6 (pymavlink's ``mavutil.px4_map``). HEARTBEAT
    ``base_mode`` is the flag set of ``px4_map`` for the mode (PX4's
    ``get_mavlink_navigation_mode``: AUTO, GUIDED and STABILIZE for the auto modes and OFFBOARD,
    MANUAL_INPUT for the manual ones) plus SAFETY_ARMED. DO_SET_MODE: param1 = base mode flags,
    param2 = main mode, param3 = sub mode, each cast to uint8 (``Commander.cpp``). A refused
    change answers TEMPORARILY_REJECTED; SET_MODE is turned into MAV_CMD_DO_SET_MODE and acked
    as that. Boot mode: without RC PX4 falls back to AUTO.LOITER ("Hold").

Offboard (https://docs.px4.io/main/en/flight_modes/offboard.html)
    Every setpoint, in any mode, is proof of life of the offboard stream; OFFBOARD is entered
    (and armed in) only while the stream is alive (setpoints within COM_OF_LOSS_T). Losing the
    stream in OFFBOARD is the failsafe: COM_OBL_RC_ACT 0 Position, 1 Altitude, 3 Return, 4 Land,
    5 Hold; the last setpoint is kept.

Setpoint type masks (``MavlinkReceiver::handle_message_set_position_target_local_ned``,
``PositionControl::_inputValid``)
    Every ignore bit drops its own axis. An acceleration axis used with FORCE_SET is refused
    ("force not supported"), so is a mask that uses nothing ("invalid"); the position controller
    flies the rest when x and y come in pairs and every axis (x, y, z) has a position, velocity
    or acceleration: e.g. a horizontal velocity at a held position z, or position +
    acceleration (feed-forward). A refused target leaves the held one flying.

Missions (``MavlinkMissionManager``)
    No home item: a mission's count is what was uploaded. Mission, fence and rally types;
    MISSION_CLEAR_ALL of MAV_MISSION_TYPE_ALL clears every type.

Take-off
    MAV_CMD_NAV_TAKEOFF switches to AUTO.TAKEOFF (param7 an AMSL altitude, NaN:
    MIS_TAKEOFF_ALT above home), which ends in AUTO.LOITER at the take-off height; the target
    survives mode changes into AUTO.TAKEOFF and disarming (it flies once armed).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from .base import (ACC_BITS, POS_BITS, VEL_BITS, Flavour, MissionRules, ModeCommand, TargetAxes,
                   TargetRefusal, axes_used, mask_refusal, mode_table)

M = mavlink2
MAIN_SHIFT, SUB_SHIFT = 16, 24
AUTO_PREFIX = "AUTO."                     # MAVROS's spelling of an AUTO sub mode
#: PX4 refuses OFFBOARD unless setpoints arrive at > 2 Hz; a ground station streams this long first.
STREAM_BEFORE_OFFBOARD_S = 1.0

#: The PX4 modes the SIL vehicle flies (the others are refused with TEMPORARILY_REJECTED).
MODES = mode_table(
    ("MANUAL", "drift", True, False),
    ("STABILIZED", "drift", True, False),
    ("ALTCTL", "drift", True, False),
    ("POSCTL", "hold", True, True),
    ("OFFBOARD", "mission", True, True),
    ("LOITER", "hold", True, True),
    ("TAKEOFF", "takeoff", True, True),
    ("LAND", "land", False, True),
    ("RTL", "rtl", False, True),
)
#: COM_OBL_RC_ACT: 0 Position, 1 Altitude, 3 Return, 4 Land, 5 Hold.
FAILSAFE_ACTIONS = {0: "POSCTL", 1: "ALTCTL", 3: "RTL", 4: "LAND", 5: "LOITER"}
#: PX4's parameter names (SCC_*: settings PX4 has no parameter for; no ARMING_CHECK).
PARAM_NAMES = {
    "sysid": "MAV_SYS_ID", "gcs_sysid": "SCC_GCS_SYSID", "gcs_enforce": "SCC_GCS_ENFORCE",
    "failsafe_timeout_s": "COM_OF_LOSS_T", "failsafe_action": "COM_OBL_RC_ACT",
    "accel_limit_mps2": "MPC_ACC_HOR_MAX", "speed_limit_mps": "MPC_XY_VEL_MAX",
    "climb_mps": "MPC_TKO_SPEED", "descent_mps": "MPC_Z_VEL_MAX_DN", "land_mps": "MPC_LAND_SPEED",
    "takeoff_alt_m": "MIS_TAKEOFF_ALT", "rtl_alt_m": "RTL_RETURN_ALT",
    "sr_ext_stat_hz": "SCC_SR_EXT_STAT", "sr_position_hz": "SCC_SR_POSITION",
    "sr_extra1_hz": "SCC_SR_EXTRA1", "sr_extra3_hz": "SCC_SR_EXTRA3",
}
#: Parameters PX4 keeps in SI units (ArduCopter in cm, cm/s, cm/s^2).
SI_KEYS = frozenset({"accel_limit_mps2", "speed_limit_mps", "climb_mps", "descent_mps",
                     "land_mps", "takeoff_alt_m", "rtl_alt_m"})


@dataclass(frozen=True, eq=False)
class PX4Flavour(Flavour):
    """PX4's rules (see the module docstring)."""

    # --- names <-> numbers ---------------------------------------------------------------------
    def mode_names(self) -> tuple[str, ...]:
        return tuple(mavutil.px4_map)

    def command(self, name: str) -> ModeCommand:
        if name not in mavutil.px4_map:
            raise ValueError(f"px4 has no flight mode {name!r}")
        return ModeCommand(*mavutil.px4_map[name])

    def custom_mode(self, name: str) -> int:
        cmd = self.command(name)
        return (cmd.main << MAIN_SHIFT) | (cmd.sub << SUB_SHIFT)

    def mode_flags(self, name: str) -> int:
        return self.command(name).base_mode

    def decode_command(self, base: int, main: int, sub: int) -> str | None:
        """Main and sub mode as uint8; a non-AUTO main mode matches with sub mode 0."""
        if main > 255 or sub > 255:
            return None
        for name, (_, m, s) in mavutil.px4_map.items():
            if m == main and (s == sub or (main != mavutil.PX4_CUSTOM_MAIN_MODE_AUTO and sub == 0)):
                return name
        return None

    def name_of_custom_mode(self, custom_mode: int) -> str | None:
        main = (custom_mode >> MAIN_SHIFT) & 0xFF
        sub = (custom_mode >> SUB_SHIFT) & 0xFF
        return self.decode_command(M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, main, sub)

    def mode_named(self, name: str) -> str | None:
        """Also the AUTO sub modes as MAVROS and PX4's documentation write them: AUTO.LOITER is
        LOITER ("Hold"), AUTO.TAKEOFF, AUTO.LAND, AUTO.RTL likewise."""
        if name.startswith(AUTO_PREFIX):
            entry = mavutil.px4_map.get(name[len(AUTO_PREFIX):])
            if entry is None or entry[1] != mavutil.PX4_CUSTOM_MAIN_MODE_AUTO:
                return None
            name = name[len(AUTO_PREFIX):]
        return super().mode_named(name)

    # --- mode changes, arming, take-off ----------------------------------------------------------
    def mode_change_refusal(self, name: str, stream_alive: bool) -> str | None:
        if name == self.mission_mode and not stream_alive:
            return "Switching to Offboard is currently not available"
        return None

    def arming_refusal(self, mode: str, stream_alive: bool) -> str | None:
        if not self.modes[mode].allows_arming:
            return f"Arming denied: {mode} mode"
        if mode == self.mission_mode and not stream_alive:
            return "Arming denied: no offboard signal"
        return None

    @property
    def disarm_refused_text(self) -> str:
        return "Disarming denied: not landed"

    def clears_on_mode_change(self, new_mode: str) -> tuple[bool, bool]:
        return False, new_mode != self.takeoff_mode

    @property
    def disarm_clears_targets(self) -> bool:
        return False                             # AUTO.TAKEOFF's target waits for arming

    def takeoff_height(self, param7: float, origin_alt_m: float, default_m: float) -> float:
        return param7 - origin_alt_m if math.isfinite(param7) else default_m

    def takeoff_refusal(self, height: float, armed: bool, mode: str, on_ground: bool) -> int | None:
        return M.MAV_RESULT_DENIED if height <= 0 else None

    @property
    def takeoff_switches_mode(self) -> bool:
        return True

    def mode_after_takeoff(self, mode: str) -> str | None:
        return self.hold_mode if mode == self.takeoff_mode else None

    # --- setpoints and their loss ----------------------------------------------------------------
    def target_axes(self, type_mask: int) -> TargetAxes | TargetRefusal:
        pos, vel, acc = (axes_used(type_mask, bits) for bits in (POS_BITS, VEL_BITS, ACC_BITS))
        if any(acc) and type_mask & M.POSITION_TARGET_TYPEMASK_FORCE_SET:
            return mask_refusal(type_mask, "force not flown")
        if not any(pos + vel + acc):
            return mask_refusal(type_mask, "uses no field")
        paired = all(g[0] == g[1] for g in (pos, vel, acc))
        if not paired or not (pos[0] or vel[0] or acc[0]) or not (pos[2] or vel[2] or acc[2]):
            return mask_refusal(type_mask, "axis left open")
        return TargetAxes(pos[0], pos[2], vel[0], vel[2], acc[0])

    @property
    def refused_target_stops(self) -> bool:
        return False

    def setpoint_refusal(self, mode: str) -> str | None:
        return None

    @property
    def setpoints_are_a_stream(self) -> bool:
        return True

    def failsafe_since(self, has_setpoint: bool, setpoint_times_out: bool, stopped: bool,
                       setpoint_s: float, stream_s: float) -> float | None:
        """Offboard loss: from the last setpoint of any kind (COM_OF_LOSS_T)."""
        return stream_s

    @property
    def failsafe_keeps_setpoint(self) -> bool:
        return True

    # --- ground station ------------------------------------------------------------------------
    @property
    def arms_before_mission_mode(self) -> bool:
        return True                              # arm, take off, stream, then OFFBOARD

    def mission_mode_ready(self, streamed_s: float) -> bool:
        return streamed_s >= STREAM_BEFORE_OFFBOARD_S

    def takeoff_param7(self, height_m: float, origin_alt_m: float) -> float:
        return height_m + origin_alt_m           # AMSL


PX4 = PX4Flavour(
    name="px4", autopilot=M.MAV_AUTOPILOT_PX4, modes=MODES,
    mission_mode="OFFBOARD", hold_mode="LOITER", brake_mode="LOITER", land_mode="LAND",
    rtl_mode="RTL", takeoff_mode="TAKEOFF", boot_mode="LOITER",
    mode_refused=M.MAV_RESULT_TEMPORARILY_REJECTED, set_mode_ack_command=M.MAV_CMD_DO_SET_MODE,
    sw_version=(1, 15, 4), truth_msg_id=M.MAVLINK_MSG_ID_HIL_STATE_QUATERNION,
    param_names=PARAM_NAMES, param_si_keys=SI_KEYS, param_bytewise=True,
    failsafe_actions=FAILSAFE_ACTIONS, failsafe_action_of={"brake": 5, "hold": 0},
    vehicle_defaults={"speed_limit_mps": 12.0, "climb_mps": 1.5, "descent_mps": 1.0,
                      "land_mps": 0.7, "takeoff_alt_m": 2.5, "rtl_alt_m": 30.0},
    mission=MissionRules(home_is_item_0=False, clears_all_types=True),
)
