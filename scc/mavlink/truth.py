"""A SITL's ground truth in the scenario plane: ArduPilot SITL's SIM_STATE (108) and PX4 SITL's
HIL_STATE_QUATERNION (115), which the bridge turns into the paper's state x for the evaluator
and the ranging payload. A real autopilot in a real aircraft sends neither."""
from __future__ import annotations

import math
from dataclasses import dataclass

from .geodesy import Origin
from .ids import Message

_GRAVITY = 9.80665


@dataclass(frozen=True)
class GroundTruth:
    """A vehicle's true horizontal state in the scenario plane (north/east of the origin, m),
    its height above the origin's ground (m), velocity (m/s) and acceleration (m/s^2)."""

    north_m: float
    east_m: float
    up_m: float
    vn: float
    ve: float
    an: float
    ae: float


def _rotate(yaw: float, x: float, y: float) -> tuple[float, float]:
    """Body x/y (forward/right) to north/east for heading ``yaw`` (rad)."""
    c, s = math.cos(yaw), math.sin(yaw)
    return c * x - s * y, s * x + c * y


def _sim_state(msg: Message, origin: Origin) -> GroundTruth:
    """SIM_STATE: lat/lon from ``lat_int``/``lon_int`` (degE7) when set, else the float
    ``lat``/``lon`` (deg); ``alt`` m AMSL; ``vn``/``ve`` m/s; body ``xacc``/``yacc`` m/s^2."""
    if getattr(msg, "lat_int", 0) or getattr(msg, "lon_int", 0):
        north, east = origin.to_local_e7(msg.lat_int, msg.lon_int)
    else:
        north, east = origin.to_local(msg.lat, msg.lon)
    an, ae = _rotate(msg.yaw, msg.xacc, msg.yacc)
    return GroundTruth(north, east, msg.alt - origin.alt_m, msg.vn, msg.ve, an, ae)


def _hil_state(msg: Message, origin: Origin) -> GroundTruth:
    """HIL_STATE_QUATERNION: lat/lon degE7, ``alt`` mm AMSL, ``vx``/``vy`` cm/s (NED), body
    ``xacc``/``yacc`` mG rotated by the quaternion's yaw."""
    w, x, y, z = msg.attitude_quaternion
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    north, east = origin.to_local_e7(msg.lat, msg.lon)
    an, ae = _rotate(yaw, msg.xacc * _GRAVITY / 1000, msg.yacc * _GRAVITY / 1000)
    return GroundTruth(north, east, msg.alt / 1000 - origin.alt_m, msg.vx / 100, msg.vy / 100,
                       an, ae)


def ground_truth(msg: Message, origin: Origin) -> GroundTruth | None:
    """The ground truth ``msg`` reports in the plane of ``origin``; None for other messages."""
    kind = msg.get_type()
    if kind == "SIM_STATE":
        return _sim_state(msg, origin)
    if kind == "HIL_STATE_QUATERNION":
        return _hil_state(msg, origin)
    return None
