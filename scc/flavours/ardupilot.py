"""ArduCopter (MAV_AUTOPILOT_ARDUPILOTMEGA): everything the SIL's autopilot and CC do differently
for it, in one place.

Modes (https://ardupilot.org/copter/docs/flight-modes.html)
    ``custom_mode`` is the COPTER_MODE number (STABILIZE 0, ALT_HOLD 2, AUTO 3, GUIDED 4,
    LOITER 5, RTL 6, LAND 9, POSHOLD 16, BRAKE 17), pymavlink's ``mavutil.mode_mapping_acm``.
    HEARTBEAT ``base_mode`` is what ``GCS_MAVLINK_Copter::base_mode()`` sets:
    STABILIZE_ENABLED | MANUAL_INPUT_ENABLED | CUSTOM_MODE_ENABLED, plus GUIDED_ENABLED while
    the horizontal position controller runs (GUIDED, LOITER, BRAKE, LAND, RTL, POSHOLD) and
    SAFETY_ARMED when armed. DO_SET_MODE: param1 = MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
    param2 = the mode number. A refused change answers MAV_RESULT_FAILED; SET_MODE is acked with
    the message id (11) as ``command``. Boot mode: INITIAL_MODE's default, STABILIZE.

GUIDED (https://ardupilot.org/dev/docs/copter-commands-in-guided-mode.html)
    Setpoints are taken in GUIDED only. MAV_CMD_NAV_TAKEOFF runs in GUIDED, armed and on the
    ground (param7 height above home, else PILOT_TKOFF_ALT); it is a sub-state of GUIDED that a
    new target ends. The guided timeout (GUID_TIMEOUT) stops velocity and acceleration targets,
    not positions; SCC_FS_ACT chooses what follows: 0 stop in GUIDED (ArduCopter's own
    behaviour), 1 BRAKE, 2 LOITER, 3 LAND. Leaving a mode or disarming forgets the target.

Setpoint type masks (``GCS_MAVLINK_Copter::handle_message_set_position_target_local_ned``)
    A group (position, velocity, acceleration) is ignored when any of its three bits is set.
    FORCE_SET is refused only with the acceleration used (MAVProxy's ``velocity`` sends it with
    the acceleration ignored: 0x0FC7, flown as a velocity). Flown: position + velocity
    (+ acceleration), velocity (+ acceleration), acceleration, position; anything else
    (position + acceleration, nothing) is "input is not valid so stop": GUIDED re-initialises
    (``mode_guided.init(true)``) and the vehicle stops where it is, as it does for an
    unsupported frame.

Missions (``MissionItemProtocol``, ``MissionItemProtocol_Waypoints``)
    Item 0 is home: a mission's count includes it, it is always readable, an uploaded item 0
    reads back as home. Fence and rally are their own types; MAV_MISSION_TYPE_ALL has no
    protocol object (MAV_MISSION_UNSUPPORTED). The vehicle re-requests an item after 1 s and
    cancels an upload after 8 s of silence (``upload_timeout_ms``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from .base import (ACC_BITS, POS_BITS, VEL_BITS, Flavour, MissionRules, ModeCommand, TargetAxes,
                   TargetRefusal, axes_used, mask_refusal, mode_table)

M = mavlink2

#: The ArduCopter modes the SIL vehicle flies (the others are refused with MAV_RESULT_FAILED).
MODES = mode_table(
    ("STABILIZE", "drift", True, False),
    ("ALT_HOLD", "drift", True, False),
    ("GUIDED", "mission", True, True),
    ("LOITER", "hold", True, True),
    ("RTL", "rtl", False, True),
    ("LAND", "land", False, True),
    ("POSHOLD", "hold", True, True),
    ("BRAKE", "brake", False, True),
)
#: SCC_FS_ACT: 0 stop in GUIDED (ArduCopter's own guided timeout), 1 BRAKE, 2 LOITER, 3 LAND.
FAILSAFE_ACTIONS = {0: "GUIDED", 1: "BRAKE", 2: "LOITER", 3: "LAND"}
#: ArduCopter's parameter names (SCC_*: settings ArduCopter has no parameter for).
PARAM_NAMES = {
    "sysid": "SYSID_THISMAV", "gcs_sysid": "SYSID_MYGCS", "gcs_enforce": "SYSID_ENFORCE",
    "failsafe_timeout_s": "GUID_TIMEOUT", "failsafe_action": "SCC_FS_ACT",
    "accel_limit_mps2": "WPNAV_ACCEL", "speed_limit_mps": "WPNAV_SPEED",
    "climb_mps": "WPNAV_SPEED_UP", "descent_mps": "WPNAV_SPEED_DN", "land_mps": "LAND_SPEED",
    "takeoff_alt_m": "PILOT_TKOFF_ALT", "rtl_alt_m": "RTL_ALT", "arming_check": "ARMING_CHECK",
    "sr_ext_stat_hz": "SR0_EXT_STAT", "sr_position_hz": "SR0_POSITION",
    "sr_extra1_hz": "SR0_EXTRA1", "sr_extra3_hz": "SR0_EXTRA3",
}
_FLAGS = (M.MAV_MODE_FLAG_STABILIZE_ENABLED | M.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
          | M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED)
_NUMBER = {name: number for number, name in mavutil.mode_mapping_acm.items()}


@dataclass(frozen=True, eq=False)
class ArduCopter(Flavour):
    """ArduCopter's rules (see the module docstring)."""

    # --- names <-> numbers ---------------------------------------------------------------------
    def mode_names(self) -> tuple[str, ...]:
        return tuple(mavutil.mode_mapping_acm.values())

    def command(self, name: str) -> ModeCommand:
        number = _NUMBER.get(name)
        if number is None:
            raise ValueError(f"ardupilot (ArduCopter) has no flight mode {name!r}")
        return ModeCommand(M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, number)

    def custom_mode(self, name: str) -> int:
        return self.command(name).main

    def mode_flags(self, name: str) -> int:
        spec = self.modes.get(name)
        if spec is not None and spec.position_control:
            return _FLAGS | M.MAV_MODE_FLAG_GUIDED_ENABLED
        return _FLAGS

    def decode_command(self, base: int, main: int, sub: int) -> str | None:
        return mavutil.mode_mapping_acm.get(main)

    def name_of_custom_mode(self, custom_mode: int) -> str | None:
        return mavutil.mode_mapping_acm.get(custom_mode)

    # --- mode changes, arming, take-off ----------------------------------------------------------
    def mode_change_refusal(self, name: str, stream_alive: bool) -> str | None:
        return None

    def arming_refusal(self, mode: str, stream_alive: bool) -> str | None:
        return None if self.modes[mode].allows_arming else "Arm: Mode not armable"

    @property
    def disarm_refused_text(self) -> str:
        return "Disarm: not landed"

    def clears_on_mode_change(self, new_mode: str) -> tuple[bool, bool]:
        return True, True

    @property
    def disarm_clears_targets(self) -> bool:
        return True

    def takeoff_height(self, param7: float, origin_alt_m: float, default_m: float) -> float:
        return param7 if math.isfinite(param7) and param7 > 0 else default_m

    def takeoff_refusal(self, height: float, armed: bool, mode: str, on_ground: bool) -> int | None:
        if not armed or mode != self.takeoff_mode or height <= 0 or not on_ground:
            return M.MAV_RESULT_FAILED
        return None

    @property
    def takeoff_switches_mode(self) -> bool:
        return False

    def mode_after_takeoff(self, mode: str) -> str | None:
        return None                              # GUIDED holds where the take-off got to

    # --- setpoints and their loss ----------------------------------------------------------------
    def target_axes(self, type_mask: int) -> TargetAxes | TargetRefusal:
        pos, vel, acc = (all(axes_used(type_mask, bits)) for bits in (POS_BITS, VEL_BITS, ACC_BITS))
        if type_mask & M.POSITION_TARGET_TYPEMASK_FORCE_SET and acc:
            return mask_refusal(type_mask, "force not flown")
        if not (vel or pos != acc):
            return mask_refusal(type_mask, "no GUIDED mix")
        return TargetAxes(pos, pos, vel, vel, acc)

    @property
    def refused_target_stops(self) -> bool:
        return True

    def setpoint_refusal(self, mode: str) -> str | None:
        if mode == self.mission_mode:
            return None
        return f"Setpoint ignored: mode {mode}, needs {self.mission_mode}"

    @property
    def setpoints_are_a_stream(self) -> bool:
        return False

    def failsafe_since(self, has_setpoint: bool, setpoint_times_out: bool, stopped: bool,
                       setpoint_s: float, stream_s: float) -> float | None:
        """The guided timeout: from the last velocity / acceleration target, once."""
        if not has_setpoint or not setpoint_times_out or stopped:
            return None
        return setpoint_s

    @property
    def stop_in_mission_on_failsafe(self) -> str | None:
        return self.mission_mode

    @property
    def failsafe_keeps_setpoint(self) -> bool:
        return False

    # --- ground station ------------------------------------------------------------------------
    @property
    def arms_before_mission_mode(self) -> bool:
        return False                             # GUIDED first, then arm and take off in it

    def mission_mode_ready(self, streamed_s: float) -> bool:
        return True

    def takeoff_param7(self, height_m: float, origin_alt_m: float) -> float:
        return height_m                          # relative to home


ARDUPILOT = ArduCopter(
    name="ardupilot", autopilot=M.MAV_AUTOPILOT_ARDUPILOTMEGA, modes=MODES,
    mission_mode="GUIDED", hold_mode="LOITER", brake_mode="BRAKE", land_mode="LAND",
    rtl_mode="RTL", takeoff_mode="GUIDED", boot_mode="STABILIZE",
    mode_refused=M.MAV_RESULT_FAILED, set_mode_ack_command=M.MAVLINK_MSG_ID_SET_MODE,
    sw_version=(4, 5, 7), truth_msg_id=M.MAVLINK_MSG_ID_SIM_STATE,
    param_names=PARAM_NAMES, param_si_keys=frozenset(), param_bytewise=False,
    failsafe_actions=FAILSAFE_ACTIONS, failsafe_action_of={"brake": 1, "hold": 2},
    vehicle_defaults={"speed_limit_mps": 10.0, "climb_mps": 2.5, "descent_mps": 1.5,
                      "land_mps": 0.5, "takeoff_alt_m": 0.0, "rtl_alt_m": 15.0},
    mission=MissionRules(home_is_item_0=True, clears_all_types=False),
)
