"""Autopilot flavours: how ArduCopter and PX4 name, number and switch their flight modes.

Both the simulated vehicles (``uav_sim``) and the control centre (``cc``) use this module, so
the vehicle encodes a mode exactly as the CC (and MAVSDK, MAVProxy, QGroundControl) decode it.
The tables are pymavlink's own (``mavutil.mode_mapping_acm`` for ArduCopter,
``mavutil.px4_map`` for PX4), not a copy: if pymavlink decodes a HEARTBEAT differently from
what we send, we are wrong.

ArduCopter (MAV_AUTOPILOT_ARDUPILOTMEGA)
    ``custom_mode`` is the COPTER_MODE number (GUIDED 4, LOITER 5, LAND 9, BRAKE 17, ...);
    HEARTBEAT ``base_mode`` is what ArduCopter's ``GCS_MAVLINK_Copter::base_mode()`` sets:
    STABILIZE_ENABLED | MANUAL_INPUT_ENABLED | CUSTOM_MODE_ENABLED, plus GUIDED_ENABLED while
    the horizontal position controller runs (GUIDED, LOITER, BRAKE, LAND, RTL, POSHOLD) and
    SAFETY_ARMED when armed.
    DO_SET_MODE: param1 = MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, param2 = the mode number
    (https://ardupilot.org/copter/docs/flight-modes.html).

PX4 (MAV_AUTOPILOT_PX4)
    ``custom_mode`` packs ``main_mode << 16 | sub_mode << 24`` (px4_custom_mode.h): OFFBOARD is
    main 6, AUTO.LOITER main 4 sub 3, POSCTL main 3, ...; HEARTBEAT ``base_mode`` is the flag set
    of pymavlink's ``px4_map`` for the mode (PX4's ``get_mavlink_navigation_mode``: AUTO,
    GUIDED and STABILIZE for the auto modes and OFFBOARD, MANUAL_INPUT for the manual ones)
    plus SAFETY_ARMED. DO_SET_MODE: param1 = base mode flags,
    param2 = main mode, param3 = sub mode
    (https://docs.px4.io/main/en/flight_modes/ and mavutil.set_mode_px4).
"""
from __future__ import annotations

import math

from dataclasses import dataclass
from typing import Literal, Mapping

from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

FlavourName = Literal["ardupilot", "px4"]
FLAVOURS: tuple[FlavourName, ...] = ("ardupilot", "px4")

_PX4_MAIN_SHIFT, _PX4_SUB_SHIFT = 16, 24


Behaviour = Literal["drift", "hold", "mission", "takeoff", "land", "rtl", "brake"]


@dataclass(frozen=True)
class ModeCommand:
    """The three DO_SET_MODE params (and SET_MODE fields) that select one flight mode."""

    base_mode: int
    main: int
    sub: int = 0


@dataclass(frozen=True)
class ModeSpec:
    """How the simulated vehicle flies one flight mode of a flavour.

    ``behaviour``: ``drift`` (no pilot input: level attitude, height held, no position hold;
    STABILIZE, ALT_HOLD, MANUAL, ALTCTL), ``hold`` (stop, then hold position: LOITER, POSHOLD,
    POSCTL, AUTO.LOITER), ``brake`` (stop as fast as possible, then hold: BRAKE), ``mission``
    (external setpoints: GUIDED / OFFBOARD), ``takeoff``, ``land``, ``rtl``.
    ``allows_arming``: the autopilot arms in this mode (ArduCopter ``Mode::allows_arming``:
    not in BRAKE, LAND, RTL; PX4: not in LAND, RTL). ``position_control``: the horizontal
    position controller runs (ArduCopter's GUIDED_ENABLED base-mode flag).
    """

    name: str
    behaviour: Behaviour
    allows_arming: bool
    position_control: bool


def _specs(*rows: tuple[str, Behaviour, bool, bool]) -> Mapping[str, ModeSpec]:
    return {row[0]: ModeSpec(*row) for row in rows}


#: The ArduCopter modes the SIL vehicle flies (the others are refused with MAV_RESULT_FAILED).
ARDUCOPTER_MODES = _specs(
    ("STABILIZE", "drift", True, False),
    ("ALT_HOLD", "drift", True, False),
    ("GUIDED", "mission", True, True),
    ("LOITER", "hold", True, True),
    ("RTL", "rtl", False, True),
    ("LAND", "land", False, True),
    ("POSHOLD", "hold", True, True),
    ("BRAKE", "brake", False, True),
)
#: The PX4 modes the SIL vehicle flies (the others are refused with TEMPORARILY_REJECTED).
PX4_MODES = _specs(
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


@dataclass(frozen=True)
class Flavour:
    """One autopilot flavour: identity, mode tables and the modes the SIL uses.

    Attributes:
        name: ``"ardupilot"`` or ``"px4"``.
        autopilot: the HEARTBEAT ``autopilot`` field (MAV_AUTOPILOT).
        mission_mode: where external setpoints are followed (GUIDED / OFFBOARD).
        hold_mode: where MAVSDK's ``hold()`` / ``Offboard.stop()`` end (MAVSDK maps its
            FlightMode::Hold to ArduCopter LOITER and to PX4 AUTO.LOITER).
        brake_mode: where it stops (BRAKE; PX4 has none: AUTO.LOITER brakes to a hold).
        land_mode: LAND / AUTO.LAND.
        takeoff_mode: the mode MAV_CMD_NAV_TAKEOFF runs in (GUIDED / AUTO.TAKEOFF).
        boot_mode: the mode after boot (ArduCopter's default INITIAL_MODE STABILIZE; PX4
            without RC falls back to AUTO.LOITER, "Hold").
        modes: the modes the simulated vehicle flies, by name.
        mode_refused: the MAV_RESULT of a refused mode change (ArduPilot answers FAILED,
            PX4's commander TEMPORARILY_REJECTED).
        set_mode_ack_command: the ``command`` field of the COMMAND_ACK answering a SET_MODE
            message (ArduPilot acks with the message id 11, PX4 turns SET_MODE into
            MAV_CMD_DO_SET_MODE and acks that).
    """

    name: FlavourName
    autopilot: int
    mission_mode: str
    hold_mode: str
    brake_mode: str
    land_mode: str
    takeoff_mode: str
    boot_mode: str
    modes: Mapping[str, ModeSpec]
    mode_refused: int
    set_mode_ack_command: int

    # --- names <-> numbers -----------------------------------------------------------------
    def mode_names(self) -> tuple[str, ...]:
        """Every mode name this flavour knows (pymavlink's spelling)."""
        if self.name == "px4":
            return tuple(mavutil.px4_map)
        return tuple(mavutil.mode_mapping_acm.values())

    def command(self, name: str) -> ModeCommand:
        """The DO_SET_MODE params for mode ``name``; ValueError for an unknown name."""
        if self.name == "px4":
            if name not in mavutil.px4_map:
                raise ValueError(f"px4 has no flight mode {name!r}")
            base, main, sub = mavutil.px4_map[name]
            return ModeCommand(base, main, sub)
        number = {v: k for k, v in mavutil.mode_mapping_acm.items()}.get(name)
        if number is None:
            raise ValueError(f"ardupilot (ArduCopter) has no flight mode {name!r}")
        return ModeCommand(mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, number)

    def custom_mode(self, name: str) -> int:
        """The HEARTBEAT ``custom_mode`` of mode ``name``."""
        cmd = self.command(name)
        if self.name == "px4":
            return (cmd.main << _PX4_MAIN_SHIFT) | (cmd.sub << _PX4_SUB_SHIFT)
        return cmd.main

    def base_mode(self, name: str, armed: bool) -> int:
        """The HEARTBEAT ``base_mode`` of mode ``name`` as the autopilot sets it."""
        if self.name == "ardupilot":
            flags = (mavlink2.MAV_MODE_FLAG_STABILIZE_ENABLED
                     | mavlink2.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
                     | mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED)
            spec = self.modes.get(name)
            if spec is not None and spec.position_control:
                flags |= mavlink2.MAV_MODE_FLAG_GUIDED_ENABLED
        else:
            flags = self.command(name).base_mode
        if armed:
            flags |= mavlink2.MAV_MODE_FLAG_SAFETY_ARMED
        return flags

    def name_of(self, custom_mode: int, base_mode: int = mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED) -> str:
        """Mode name of a HEARTBEAT's fields, decoded by pymavlink (``Mode(n)`` if unknown)."""
        hb = mavlink2.MAVLink_heartbeat_message(
            mavlink2.MAV_TYPE_QUADROTOR, self.autopilot, base_mode, custom_mode, 0, 3)
        return mavutil.mode_string_v10(hb)

    def name_of_command(self, param1: float, param2: float, param3: float) -> str | None:
        """The mode a DO_SET_MODE (or SET_MODE) selects, None if it selects no known mode.

        PX4 casts the three params to uint8 (Commander.cpp); ArduPilot takes param2 as the
        mode number. Both need CUSTOM_MODE_ENABLED in param1 (other flags, e.g. SAFETY_ARMED
        as MAVSDK sets it, are ignored).
        """
        if not all(math.isfinite(p) and float(p).is_integer() and p >= 0
                   for p in (param1, param2, param3)):
            return None
        base, main, sub = int(param1), int(param2), int(param3)
        if not base & mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return None
        if self.name == "px4":
            if main > 255 or sub > 255:
                return None
            for name, (_, m, s) in mavutil.px4_map.items():
                if m == main and (s == sub or (main != mavutil.PX4_CUSTOM_MAIN_MODE_AUTO and sub == 0)):
                    return name
            return None
        return mavutil.mode_mapping_acm.get(main)

    def name_of_custom_mode(self, custom_mode: int) -> str | None:
        """The mode of a SET_MODE ``custom_mode`` (PX4: main/sub packed as in HEARTBEAT)."""
        if self.name == "px4":
            main = (custom_mode >> _PX4_MAIN_SHIFT) & 0xFF
            sub = (custom_mode >> _PX4_SUB_SHIFT) & 0xFF
            return self.name_of_command(mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, main, sub)
        return mavutil.mode_mapping_acm.get(custom_mode)


ARDUPILOT = Flavour("ardupilot", mavlink2.MAV_AUTOPILOT_ARDUPILOTMEGA, mission_mode="GUIDED",
                    hold_mode="LOITER", brake_mode="BRAKE", land_mode="LAND", takeoff_mode="GUIDED",
                    boot_mode="STABILIZE", modes=ARDUCOPTER_MODES,
                    mode_refused=mavlink2.MAV_RESULT_FAILED,
                    set_mode_ack_command=mavlink2.MAVLINK_MSG_ID_SET_MODE)
PX4 = Flavour("px4", mavlink2.MAV_AUTOPILOT_PX4, mission_mode="OFFBOARD", hold_mode="LOITER",
              brake_mode="LOITER", land_mode="LAND", takeoff_mode="TAKEOFF", boot_mode="LOITER",
              modes=PX4_MODES, mode_refused=mavlink2.MAV_RESULT_TEMPORARILY_REJECTED,
              set_mode_ack_command=mavlink2.MAV_CMD_DO_SET_MODE)
_BY_NAME = {f.name: f for f in (ARDUPILOT, PX4)}
_BY_AUTOPILOT = {f.autopilot: f for f in (ARDUPILOT, PX4)}


def flavour(name: str) -> Flavour:
    """The flavour called ``name`` (``ardupilot`` or ``px4``)."""
    try:
        return _BY_NAME[name]
    except KeyError:
        raise ValueError(f"unknown autopilot flavour {name!r}; choose one of {list(FLAVOURS)}") from None


def of_heartbeat(msg: mavlink2.MAVLink_message) -> Flavour | None:
    """The flavour a vehicle's HEARTBEAT announces (its ``autopilot`` field), None otherwise."""
    return _BY_AUTOPILOT.get(getattr(msg, "autopilot", None))
