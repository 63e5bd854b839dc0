"""What an autopilot flavour is: the facts and behaviour hooks the simulated autopilot (``uav_sim``)
and the control centre (``cc``) consult instead of testing a flavour's name.

A flavour holds
    * its identity: the HEARTBEAT ``autopilot`` field, the release whose behaviour it follows
      (AUTOPILOT_VERSION), the ground-truth message of its SITL;
    * its mode table (:class:`ModeSpec` per mode it flies) and how a mode is numbered on the
      wire (``custom_mode``, ``base_mode``, the DO_SET_MODE params);
    * which modes play which role (mission, hold, brake, land, take-off, boot);
    * what a mode change, arming, a take-off need, and what they clear;
    * how it reads a SET_POSITION_TARGET_* ``type_mask`` (:class:`TargetAxes`, or why it
      refuses one) and what a refused target does;
    * the setpoint-loss failsafe (which timer it watches and the action table of its
      parameter);
    * how it keeps missions (:class:`MissionRules`: the MAVLink mission protocol);
    * its parameter names, value encoding and the defaults of the simulated vehicle;
    * how a ground station brings it into the mission (arm first or mode first; how long to
      stream setpoints before the mission mode).

The concrete flavours are :mod:`scc.flavours.ardupilot` and :mod:`scc.flavours.px4`; the
registry is :mod:`scc.flavours`.
"""
from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Literal, Mapping

from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

Behaviour = Literal["drift", "hold", "mission", "takeoff", "land", "rtl", "brake"]
M = mavlink2
#: The ignore bits of SET_POSITION_TARGET_* ``type_mask`` per axis (POSITION_TARGET_TYPEMASK).
POS_BITS = (M.POSITION_TARGET_TYPEMASK_X_IGNORE, M.POSITION_TARGET_TYPEMASK_Y_IGNORE,
            M.POSITION_TARGET_TYPEMASK_Z_IGNORE)
VEL_BITS = (M.POSITION_TARGET_TYPEMASK_VX_IGNORE, M.POSITION_TARGET_TYPEMASK_VY_IGNORE,
            M.POSITION_TARGET_TYPEMASK_VZ_IGNORE)
ACC_BITS = (M.POSITION_TARGET_TYPEMASK_AX_IGNORE, M.POSITION_TARGET_TYPEMASK_AY_IGNORE,
            M.POSITION_TARGET_TYPEMASK_AZ_IGNORE)


def axes_used(type_mask: int, bits: tuple[int, int, int]) -> tuple[bool, bool, bool]:
    """(x, y, z) of one group used: its ignore bit is clear."""
    return tuple(not type_mask & b for b in bits)


@dataclass(frozen=True)
class TargetAxes:
    """What a SET_POSITION_TARGET_* asks the vehicle to fly, as its autopilot reads the
    ``type_mask``: the horizontal (north, east) pair and the vertical axis of the position and
    the velocity, the horizontal acceleration (the vehicle holds its height: ``afz`` is never
    flown). Yaw and yaw rate are not flown (the vehicle keeps yaw 0)."""

    position_xy: bool
    position_z: bool
    velocity_xy: bool
    velocity_z: bool
    acceleration_xy: bool


@dataclass(frozen=True)
class TargetRefusal:
    """Why an autopilot does not fly a ``type_mask``: the reject counter and the STATUSTEXT."""

    reason: str
    text: str


def mask_refusal(type_mask: int, why: str) -> TargetRefusal:
    return TargetRefusal("unsupported_type_mask",
                         f"Setpoint ignored: type_mask 0x{type_mask:04X} {why}")


@dataclass(frozen=True)
class MissionRules:
    """How an autopilot keeps missions and answers the MAVLink mission protocol
    (https://mavlink.io/en/services/mission.html).

    ``home_is_item_0``: the mission's item 0 is home (ArduPilot: always readable, its count
    includes it; an uploaded item 0 is stored but reads back as home). ``clears_all_types``:
    MISSION_CLEAR_ALL with MAV_MISSION_TYPE_ALL clears every type (PX4) instead of being
    MAV_MISSION_UNSUPPORTED (ArduPilot has no protocol object for ALL). ``capacity``: items
    the store holds (more: MAV_MISSION_NO_SPACE). While the vehicle requests an upload's items
    it asks again after ``retry_s`` without an answer and gives up (MISSION_ACK
    MAV_MISSION_OPERATION_CANCELLED) after ``timeout_s`` of silence.
    """

    home_is_item_0: bool
    clears_all_types: bool
    capacity: int = 100
    retry_s: float = 1.0
    timeout_s: float = 8.0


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


def mode_table(*rows: tuple[str, Behaviour, bool, bool]) -> Mapping[str, ModeSpec]:
    """{name: ModeSpec} of rows (name, behaviour, allows_arming, position_control)."""
    return {row[0]: ModeSpec(*row) for row in rows}


def integral_params(*params: float) -> tuple[int, ...] | None:
    """The params as non-negative integers, None if one is not (NaN, negative, fractional)."""
    if not all(math.isfinite(p) and float(p).is_integer() and p >= 0 for p in params):
        return None
    return tuple(int(p) for p in params)


@dataclass(frozen=True, eq=False)
class Flavour(ABC):
    """One autopilot flavour. Subclasses implement the wire encoding of modes and the rules
    that differ between the autopilots; instances are the flavours (one per autopilot).

    Attributes:
        name: the flavour's name in the configuration (``sil.autopilot``).
        autopilot: the HEARTBEAT ``autopilot`` field (MAV_AUTOPILOT).
        modes: the modes the simulated vehicle flies, by name (the others are refused).
        mission_mode: where external setpoints are followed (GUIDED / OFFBOARD).
        hold_mode: where MAVSDK's ``hold()`` / ``Offboard.stop()`` end (MAVSDK maps its
            FlightMode::Hold to ArduCopter LOITER and to PX4 AUTO.LOITER).
        brake_mode: where it stops (BRAKE; PX4 has none: AUTO.LOITER brakes to a hold).
        land_mode: LAND / AUTO.LAND.
        rtl_mode: RTL / AUTO.RTL.
        takeoff_mode: the mode MAV_CMD_NAV_TAKEOFF runs in (GUIDED / AUTO.TAKEOFF).
        boot_mode: the mode after boot.
        mode_refused: the MAV_RESULT of a refused mode change or arming.
        set_mode_ack_command: the ``command`` field of the COMMAND_ACK answering SET_MODE.
        sw_version: (major, minor, patch) of the release whose behaviour the flavour follows.
        truth_msg_id: the ground-truth message its SITL streams.
        param_names: parameter key -> the autopilot's parameter name (absent: no such
            parameter in this flavour).
        param_si_keys: keys whose parameter this autopilot keeps in SI units (the others in
            the unit scale of :data:`uav_sim.params.SPECS`, e.g. cm).
        param_bytewise: integers are sent byte-wise in PARAM_VALUE's float (PX4) instead of
            C-cast (ArduPilot).
        failsafe_actions: value of the failsafe-action parameter -> the mode it goes to.
        failsafe_action_of: ``sil.failsafe_action`` (``brake`` / ``hold``) -> that value.
        vehicle_defaults: the simulated vehicle's default parameter values (SI) that differ
            between the flavours.
        mission: how it keeps missions (:class:`MissionRules`).
    """

    name: str
    autopilot: int
    modes: Mapping[str, ModeSpec]
    mission_mode: str
    hold_mode: str
    brake_mode: str
    land_mode: str
    rtl_mode: str
    takeoff_mode: str
    boot_mode: str
    mode_refused: int
    set_mode_ack_command: int
    sw_version: tuple[int, int, int]
    truth_msg_id: int
    param_names: Mapping[str, str]
    param_si_keys: frozenset[str]
    param_bytewise: bool
    failsafe_actions: Mapping[int, str]
    failsafe_action_of: Mapping[str, int]
    vehicle_defaults: Mapping[str, float]
    mission: MissionRules

    # --- names <-> numbers ---------------------------------------------------------------------
    @abstractmethod
    def mode_names(self) -> tuple[str, ...]:
        """Every mode name this flavour knows (pymavlink's spelling)."""

    @abstractmethod
    def command(self, name: str) -> ModeCommand:
        """The DO_SET_MODE params for mode ``name``; ValueError for an unknown name."""

    @abstractmethod
    def custom_mode(self, name: str) -> int:
        """The HEARTBEAT ``custom_mode`` of mode ``name``."""

    @abstractmethod
    def mode_flags(self, name: str) -> int:
        """The HEARTBEAT ``base_mode`` of mode ``name``, disarmed."""

    @abstractmethod
    def decode_command(self, base: int, main: int, sub: int) -> str | None:
        """The mode DO_SET_MODE's integral params select, None if none (CUSTOM_MODE_ENABLED
        in ``base`` is already checked)."""

    @abstractmethod
    def name_of_custom_mode(self, custom_mode: int) -> str | None:
        """The mode of a SET_MODE ``custom_mode``."""

    def mode_named(self, name: str) -> str | None:
        """The mode a ground-station user means by ``name`` (a scenario's ``gcs_mode``), in this
        flavour's spelling; None if it is none of the modes the simulated vehicle flies
        (:attr:`modes`)."""
        return name if name in self.modes else None

    def base_mode(self, name: str, armed: bool) -> int:
        """The HEARTBEAT ``base_mode`` of mode ``name`` as the autopilot sets it."""
        flags = self.mode_flags(name)
        return flags | mavlink2.MAV_MODE_FLAG_SAFETY_ARMED if armed else flags

    def name_of(self, custom_mode: int,
                base_mode: int = mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED) -> str:
        """Mode name of a HEARTBEAT's fields, decoded by pymavlink (``Mode(n)`` if unknown)."""
        hb = mavlink2.MAVLink_heartbeat_message(
            mavlink2.MAV_TYPE_QUADROTOR, self.autopilot, base_mode, custom_mode, 0, 3)
        return mavutil.mode_string_v10(hb)

    def name_of_command(self, param1: float, param2: float, param3: float) -> str | None:
        """The mode a DO_SET_MODE (or SET_MODE) selects, None if it selects no known mode.

        Both autopilots need CUSTOM_MODE_ENABLED in param1 (other flags, e.g. SAFETY_ARMED as
        MAVSDK sets it, are ignored); non-integral or negative params select nothing.
        """
        ints = integral_params(param1, param2, param3)
        if ints is None or not ints[0] & mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return None
        return self.decode_command(*ints)

    # --- what a mode change, arming, a take-off need -----------------------------------------
    @abstractmethod
    def mode_change_refusal(self, name: str, stream_alive: bool) -> str | None:
        """Why a known mode ``name`` cannot be entered now (STATUSTEXT), None if it can.
        ``stream_alive``: setpoints arrived within the failsafe timeout."""

    @abstractmethod
    def arming_refusal(self, mode: str, stream_alive: bool) -> str | None:
        """Why the vehicle cannot arm in ``mode`` now (STATUSTEXT), None if it can."""

    @property
    @abstractmethod
    def disarm_refused_text(self) -> str:
        """The STATUSTEXT of a disarm refused in the air."""

    @abstractmethod
    def clears_on_mode_change(self, new_mode: str) -> tuple[bool, bool]:
        """(clear the setpoint, clear the take-off target) on entering another mode."""

    @property
    @abstractmethod
    def disarm_clears_targets(self) -> bool:
        """Disarming forgets the setpoint and the take-off target."""

    @abstractmethod
    def takeoff_height(self, param7: float, origin_alt_m: float, default_m: float) -> float:
        """The height above home MAV_CMD_NAV_TAKEOFF asks for."""

    @abstractmethod
    def takeoff_refusal(self, height: float, armed: bool, mode: str, on_ground: bool) -> int | None:
        """The MAV_RESULT refusing a take-off, None if it is accepted."""

    @property
    @abstractmethod
    def takeoff_switches_mode(self) -> bool:
        """A take-off enters :attr:`takeoff_mode` (PX4) rather than running in the current one."""

    @abstractmethod
    def mode_after_takeoff(self, mode: str) -> str | None:
        """The mode a take-off that completed in ``mode`` ends in, None to stay."""

    # --- setpoints and their loss --------------------------------------------------------------
    @abstractmethod
    def target_axes(self, type_mask: int) -> TargetAxes | TargetRefusal:
        """The axes a SET_POSITION_TARGET_LOCAL_NED / _GLOBAL_INT ``type_mask`` selects, as this
        autopilot reads every bit of it, or why it refuses the mask."""

    @property
    @abstractmethod
    def refused_target_stops(self) -> bool:
        """A target refused in the mission mode stops the vehicle there (ArduCopter
        re-initialises GUIDED) instead of leaving the held target flying (PX4)."""

    @abstractmethod
    def setpoint_refusal(self, mode: str) -> str | None:
        """Why a valid setpoint is ignored in ``mode`` (STATUSTEXT), None if it is taken."""

    @property
    @abstractmethod
    def setpoints_are_a_stream(self) -> bool:
        """Every setpoint, in any mode, is proof of life of an offboard stream (PX4)."""

    @abstractmethod
    def failsafe_since(self, has_setpoint: bool, setpoint_times_out: bool, stopped: bool,
                       setpoint_s: float, stream_s: float) -> float | None:
        """Since when the setpoint-loss failsafe counts, None if it cannot fire."""

    def failsafe_mode(self, action: int) -> str:
        """The mode the failsafe-action parameter value ``action`` goes to (hold if unknown)."""
        return self.failsafe_actions.get(action, self.hold_mode)

    @property
    def stop_in_mission_on_failsafe(self) -> str | None:
        """The action mode that means "stop where you are and stay in the mission mode"."""
        return None

    @property
    @abstractmethod
    def failsafe_keeps_setpoint(self) -> bool:
        """The failsafe's mode change keeps the setpoint (PX4's offboard loss does)."""

    # --- how a ground station brings it into the mission -----------------------------------------
    @property
    @abstractmethod
    def arms_before_mission_mode(self) -> bool:
        """The ground station arms first and enters the mission mode after take-off (PX4)."""

    @abstractmethod
    def mission_mode_ready(self, streamed_s: float) -> bool:
        """May the ground station ask for the mission mode after streaming setpoints for
        ``streamed_s`` seconds?"""

    @abstractmethod
    def takeoff_param7(self, height_m: float, origin_alt_m: float) -> float:
        """The MAV_CMD_NAV_TAKEOFF param7 a ground station sends to reach ``height_m`` above home."""
