"""What the autopilot's inner loops fly: the :class:`~uav_sim.flight.Guidance` that follows from
the armed state, the mode's behaviour and the targets the autopilot holds (setpoint, take-off,
held height, RTL progress). Pure: no MAVLink, no clock."""
from __future__ import annotations

import math
from dataclasses import dataclass

from scc.flavours.base import Behaviour

from .flight import Guidance
from .params import ParamTable
from .telemetry import VehicleState

FALL_MPS = 10.0                          # a vehicle disarmed in the air falls


@dataclass(frozen=True)
class Setpoint:
    """An accepted SET_POSITION_TARGET_LOCAL_NED, resolved to local NED (m, m/s, m/s^2); an
    axis its type mask leaves out of a group it uses is NaN (PX4 flies a horizontal velocity
    at a position's height, say)."""

    pos: tuple[float, float, float] | None
    vel: tuple[float, float, float] | None
    acc: tuple[float, float] | None
    time_boot_ms: int

    @property
    def times_out_in_guided(self) -> bool:
        """ArduCopter's guided timeout stops velocity/acceleration targets, not positions."""
        return self.pos is None


@dataclass
class FlightTargets:
    """The targets the autopilot flies towards, and the flight-clock times the setpoint-loss
    failsafe watches.

    ``setpoint_s``: the last accepted setpoint (or arming, mode change, clock rebase);
    ``stream_s``: the last setpoint of any kind (an offboard stream's proof of life);
    ``takeoff``: (north, east, height) of a take-off climbing; ``hold_alt``: a completed
    take-off's height, held; ``rtl_landing``: RTL is over home and descending;
    ``stopped_in_mission``: the failsafe stopped the vehicle in the mission mode.
    """

    setpoint: Setpoint | None = None
    setpoint_s: float = 0.0
    stream_s: float = -math.inf
    last_accel_slot_ms: int | None = None
    takeoff: tuple[float, float, float] | None = None
    hold_alt: float | None = None
    rtl_landing: bool = False
    stopped_in_mission: bool = False


def _vertical(params: ParamTable, **kw) -> dict:
    return {"up_mps": params["climb_mps"], "down_mps": params["descent_mps"], **kw}


def _landing(params: ParamTable) -> dict:
    """Descend at the land speed down to the ground."""
    land = params["land_mps"]
    return {"up_mps": 0.0, "down_mps": land, "climb": -land}


def motors_off(altitude_m: float) -> Guidance:
    """Motors stopped (disarmed, or an autopilot that is down): in the air the vehicle falls
    at FALL_MPS to the ground; on the ground nothing moves."""
    if altitude_m > 0:
        return Guidance("idle", climb=-FALL_MPS, up_mps=0.0, down_mps=FALL_MPS)
    return Guidance("idle")


def compute_guidance(armed: bool, behaviour: Behaviour, t: FlightTargets, state: VehicleState,
                     params: ParamTable) -> Guidance:
    """The guidance of the autopilot's current situation."""
    if not armed:
        return motors_off(state.altitude)
    if t.takeoff is not None and behaviour in ("mission", "takeoff"):
        north, east, height = t.takeoff
        return Guidance("position", (north, east), **_vertical(params, alt=height))
    if behaviour == "drift":
        return Guidance("drift", **_vertical(params))
    if behaviour in ("hold", "brake", "takeoff"):
        return Guidance("stop", **_vertical(params, alt=t.hold_alt))
    if behaviour == "land":
        return Guidance("stop", **_landing(params))
    if behaviour == "rtl":
        if t.rtl_landing:
            return Guidance("position", (0.0, 0.0), **_landing(params))
        alt = max(state.altitude, params["rtl_alt_m"])
        return Guidance("position", (0.0, 0.0), **_vertical(params, alt=alt))
    return _mission_guidance(t, params)


def _axis(group: tuple[float, float, float] | None, i: int) -> float | None:
    """Axis ``i`` of a target group, None when the group or the axis is not used."""
    if group is None or math.isnan(group[i]):
        return None
    return group[i]


def _mission_guidance(t: FlightTargets, params: ParamTable) -> Guidance:
    """GUIDED / OFFBOARD: the setpoint (position with velocity feed-forward, velocity, or
    acceleration horizontally; height, climb rate, or the height held vertically), or stop and
    hold without one."""
    sp = t.setpoint
    if sp is None or t.stopped_in_mission:
        return Guidance("stop", **_vertical(params, alt=t.hold_alt))
    z, vz = _axis(sp.pos, 2), _axis(sp.vel, 2)
    alt = None if z is None else -z
    climb = None if vz is None or alt is not None else -vz
    vertical = _vertical(params, alt=alt, climb=climb)
    ff = (sp.vel[0], sp.vel[1]) if _axis(sp.vel, 0) is not None else (0.0, 0.0)
    if _axis(sp.pos, 0) is not None:
        return Guidance("position", (sp.pos[0], sp.pos[1]), ff, **vertical)
    if _axis(sp.vel, 0) is not None:
        return Guidance("velocity", ff, **vertical)
    return Guidance("accel", sp.acc, **vertical)
