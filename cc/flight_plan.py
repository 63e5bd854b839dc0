"""Where the CC flies each vehicle and the commands it flies it with: the flight plan (hovering
point at the scenario altitude, arrival, take-off) and the COMMAND_LONG builders of the flight
phase and the watch (:mod:`cc.fleet` decides when each is sent).

A builder is a :data:`~cc.links.FrameBuilder`: it writes one frame into a link's ``MAVLink``
object when the link sends it. Commands go to the autopilot component of the vehicle's system
id, in its flavour's own encoding (:mod:`scc.flavours`).
"""
from __future__ import annotations

import math
from typing import Protocol

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from scc.flavours import Flavour
from scc.mavlink.commands import send_command_long
from scc.mavlink.geodesy import Origin
from scc.mavlink.ids import AUTOPILOT_COMPONENT_ID, Mav, Message

from .links import FrameBuilder

ALTITUDE_TOLERANCE_M = 1.0
AIRBORNE_M = 0.1
"""Above this height (GLOBAL_POSITION_INT relative_alt) a vehicle is off the ground."""
SPEED_TOLERANCE_MPS = 0.5

#: SET_POSITION_TARGET_GLOBAL_INT type_mask: position only (velocity, acceleration, yaw ignored).
POSITION_ONLY_TYPE_MASK = (
    mavlink2.POSITION_TARGET_TYPEMASK_VX_IGNORE | mavlink2.POSITION_TARGET_TYPEMASK_VY_IGNORE
    | mavlink2.POSITION_TARGET_TYPEMASK_VZ_IGNORE | mavlink2.POSITION_TARGET_TYPEMASK_AX_IGNORE
    | mavlink2.POSITION_TARGET_TYPEMASK_AY_IGNORE | mavlink2.POSITION_TARGET_TYPEMASK_AZ_IGNORE
    | mavlink2.POSITION_TARGET_TYPEMASK_YAW_IGNORE | mavlink2.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE)


class Addressed(Protocol):
    """A vehicle as a command needs it (:class:`cc.fleet.VehicleView` is one)."""

    sysid: int
    flavour: Flavour


class FlightPlan:
    """Where each vehicle must go: its hovering point at the scenario altitude."""

    def __init__(self, origin: Origin, hps, altitude_m: float, tolerance_m: float) -> None:
        self.origin, self.altitude_m, self.tolerance_m = origin, float(altitude_m), tolerance_m
        self.hps = [(float(n), float(e)) for n, e in hps]
        self.targets_e7 = [origin.to_global_e7(n, e) for n, e in self.hps]

    def arrived(self, uav: int, pos: Message | None) -> bool:
        """Within tolerance of the hovering point, at altitude, and nearly still."""
        if pos is None:
            return False
        north, east = self.origin.to_local_e7(pos.lat, pos.lon)
        hp_n, hp_e = self.hps[uav - 1]
        close = math.hypot(north - hp_n, east - hp_e) <= self.tolerance_m
        height = abs(pos.relative_alt / 1000.0 - self.altitude_m) <= ALTITUDE_TOLERANCE_M
        still = math.hypot(pos.vx, pos.vy) / 100.0 <= SPEED_TOLERANCE_MPS
        return close and height and still

    def at_altitude(self, pos: Message | None) -> bool:
        return pos is not None and pos.relative_alt / 1000.0 >= self.altitude_m - ALTITUDE_TOLERANCE_M

    def airborne(self, pos: Message | None) -> bool:
        """Off the ground (its take-off cut short by another ground station, or its autopilot
        rebooted in flight and armed again before it came down): an autopilot takes off only
        from the ground, its position targets bring it up."""
        return pos is not None and pos.relative_alt / 1000.0 > AIRBORNE_M

    def position_target(self, uav: int, sysid: int, time_ms: int) -> FrameBuilder:
        """SET_POSITION_TARGET_GLOBAL_INT to the hovering point at the scenario altitude."""
        lat, lon = self.targets_e7[uav - 1]

        def build(mav: Mav) -> None:
            mav.set_position_target_global_int_send(
                time_ms & 0xFFFFFFFF, sysid, AUTOPILOT_COMPONENT_ID,
                mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, POSITION_ONLY_TYPE_MASK,
                lat, lon, self.altitude_m, 0, 0, 0, 0, 0, 0, 0, 0)
        return build

    def takeoff(self, view: Addressed) -> FrameBuilder:
        """MAV_CMD_NAV_TAKEOFF: ArduCopter takes param7 relative to home, PX4 AMSL."""
        alt = view.flavour.takeoff_param7(self.altitude_m, self.origin.alt_m)
        return _command(view.sysid, mavlink2.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, math.nan,
                        math.nan, alt)


def _command(sysid: int, command: int, *params: float) -> FrameBuilder:
    """COMMAND_LONG ``command`` to the autopilot of system ``sysid`` (missing params 0)."""
    return lambda mav: send_command_long(mav, sysid, AUTOPILOT_COMPONENT_ID, command, *params)


def set_mode(view: Addressed, name: str) -> FrameBuilder:
    """MAV_CMD_DO_SET_MODE for mode ``name`` in the vehicle's own encoding."""
    cmd = view.flavour.command(name)
    return _command(view.sysid, mavlink2.MAV_CMD_DO_SET_MODE, cmd.base_mode, cmd.main, cmd.sub)


def arm(view: Addressed) -> FrameBuilder:
    return _command(view.sysid, mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 1)


def request_message(view: Addressed, msg_id: int) -> FrameBuilder:
    return _command(view.sysid, mavlink2.MAV_CMD_REQUEST_MESSAGE, msg_id)


def message_interval(view: Addressed, msg_id: int, interval_s: float) -> FrameBuilder:
    return _command(view.sysid, mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, interval_s * 1e6)
