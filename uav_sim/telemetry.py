"""What the autopilot tells a ground station: its telemetry messages and their stream schedule.

Messages (built by pymavlink from a :class:`VehicleState`): HEARTBEAT, SYS_STATUS,
SYSTEM_TIME, GPS_RAW_INT, ATTITUDE, LOCAL_POSITION_NED, GLOBAL_POSITION_INT, HOME_POSITION,
EXTENDED_SYS_STATE, AUTOPILOT_VERSION, and the simulator's ground truth as the autopilot's own
SITL sends it: SIM_STATE (108) for ArduPilot, HIL_STATE_QUATERNION (115) for PX4.

Streams follow ArduPilot's stream groups (``GCS_MAVLINK::all_stream_entries``): EXT_STAT
(SYS_STATUS, EXTENDED_SYS_STATE, GPS_RAW_INT), POSITION (GLOBAL_POSITION_INT,
LOCAL_POSITION_NED), EXTRA1 (ATTITUDE, ground truth), EXTRA3 (SYSTEM_TIME, HOME_POSITION),
each at the rate of its SRx parameter; REQUEST_DATA_STREAM sets a group's rate,
MAV_CMD_SET_MESSAGE_INTERVAL overrides one message (https://mavlink.io/en/services/telemetry.html).
HEARTBEAT is sent at 1 Hz from boot whatever the parameters say.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Mapping

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from scc.flavours import Flavour
from scc.mavlink.fields import to_float32
from scc.mavlink.geodesy import Origin
from scc.mavlink.ids import Mav, Message

GRAVITY = 9.80665
M = mavlink2
HEARTBEAT_S = 1.0
#: Stream groups (REQUEST_DATA_STREAM stream id -> parameter key, message ids).
GROUP_OF_STREAM: Mapping[int, str] = {
    M.MAV_DATA_STREAM_EXTENDED_STATUS: "sr_ext_stat_hz",
    M.MAV_DATA_STREAM_POSITION: "sr_position_hz",
    M.MAV_DATA_STREAM_EXTRA1: "sr_extra1_hz",
    M.MAV_DATA_STREAM_EXTRA3: "sr_extra3_hz",
}
#: Sensors the simulated autopilot reports present, enabled and healthy in SYS_STATUS.
SENSORS = (M.MAV_SYS_STATUS_SENSOR_3D_GYRO | M.MAV_SYS_STATUS_SENSOR_3D_ACCEL
           | M.MAV_SYS_STATUS_SENSOR_3D_MAG | M.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
           | M.MAV_SYS_STATUS_SENSOR_GPS | M.MAV_SYS_STATUS_AHRS
           | M.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS | M.MAV_SYS_STATUS_PREARM_CHECK)

#: MAV_PROTOCOL_CAPABILITY bits of what the vehicle does, whatever the flavour: MAVLink 2,
#: COMMAND_INT, both SET_POSITION_TARGET messages, the mission protocol with int and float
#: items (uav_sim/mission_protocol.py), PARAM_FLOAT. Not announced because not done: FTP
#: (NAK), SET_ATTITUDE_TARGET, flight termination, fence and rally uploads, terrain.
CAPABILITIES = (M.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
                | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
                | M.MAV_PROTOCOL_CAPABILITY_MISSION_INT | M.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT
                | M.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT)


def group_messages(flavour: Flavour) -> Mapping[str, tuple[int, ...]]:
    """Message ids of each stream group (by parameter key)."""
    return {
        "sr_ext_stat_hz": (M.MAVLINK_MSG_ID_SYS_STATUS, M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE,
                           M.MAVLINK_MSG_ID_GPS_RAW_INT),
        "sr_position_hz": (M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, M.MAVLINK_MSG_ID_LOCAL_POSITION_NED),
        "sr_extra1_hz": (M.MAVLINK_MSG_ID_ATTITUDE, flavour.truth_msg_id),
        "sr_extra3_hz": (M.MAVLINK_MSG_ID_SYSTEM_TIME, M.MAVLINK_MSG_ID_HOME_POSITION),
    }


@dataclass(frozen=True)
class VehicleState:
    """What the autopilot knows of its vehicle for telemetry (its estimate is the truth).

    ``x`` is the paper's state relative to home (= the hovering point), ``altitude`` the
    height above home (m), ``climb_rate`` m/s up.
    """

    x: np.ndarray
    altitude: float
    climb_rate: float
    landed_state: int


@dataclass(frozen=True)
class Identity:
    """Fixed facts of one autopilot for its messages."""

    flavour: Flavour
    sysid: int
    origin: Origin
    home_ne: tuple[float, float]     # home (the HP) in the scenario plane, north/east from origin
    boot_wall_s: float


class TelemetryEncoder:
    """Builds the autopilot's telemetry messages and sends them with its one pymavlink object
    ``mav`` (into the autopilot's outbox)."""

    def __init__(self, mav: Mav, ident: Identity) -> None:
        self.mav, self.ident = mav, ident
        self._home_e7 = ident.origin.to_global_e7(*ident.home_ne)
        self.builders: dict[int, Callable[[VehicleState, float], Message]] = {
            M.MAVLINK_MSG_ID_SYS_STATUS: self._sys_status,
            M.MAVLINK_MSG_ID_SYSTEM_TIME: self._system_time,
            M.MAVLINK_MSG_ID_GPS_RAW_INT: self._gps_raw_int,
            M.MAVLINK_MSG_ID_ATTITUDE: self._attitude,
            M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: self._local_position,
            M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: self._global_position,
            M.MAVLINK_MSG_ID_HOME_POSITION: self._home_position,
            M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: self._extended_sys_state,
            M.MAVLINK_MSG_ID_AUTOPILOT_VERSION: self._autopilot_version,
            M.MAVLINK_MSG_ID_SIM_STATE: self._sim_state,
            M.MAVLINK_MSG_ID_HIL_STATE_QUATERNION: self._hil_state_quaternion,
        }

    def from_home_e7(self, lat_e7: int, lon_e7: int) -> tuple[float, float]:
        """North/east (m) of a degE7 position from home, from the integer differences as
        ArduPilot's ``Location::get_distance_NE`` computes them: home itself is exactly 0."""
        lat0, lon0 = self._home_e7
        north, east = self.ident.origin.to_local_e7(lat_e7, lon_e7)
        hn, he = self.ident.origin.to_local_e7(lat0, lon0)
        if lat_e7 == lat0 and lon_e7 == lon0:
            return 0.0, 0.0
        return north - hn, east - he

    def supports(self, msg_id: int) -> bool:
        """True if the autopilot can send message ``msg_id`` (HEARTBEAT included)."""
        return msg_id == M.MAVLINK_MSG_ID_HEARTBEAT or msg_id in self.builders

    def send(self, msg_id: int, state: VehicleState, wall_s: float) -> None:
        """Send message ``msg_id`` (not HEARTBEAT: the autopilot sends that)."""
        self.mav.send(self.builders[msg_id](state, wall_s))

    # --- helpers --------------------------------------------------------------------------
    def boot_ms(self, wall_s: float) -> int:
        return int((wall_s - self.ident.boot_wall_s) * 1000) & 0xFFFFFFFF

    def _global_e7(self, s: VehicleState) -> tuple[int, int]:
        hn, he = self.ident.home_ne
        return self.ident.origin.to_global_e7(hn + float(s.x[0]), he + float(s.x[1]))

    def _amsl_mm(self, s: VehicleState) -> int:
        return int(round((self.ident.origin.alt_m + s.altitude) * 1000))

    # --- builders ----------------------------------------------------------------------------
    def _sys_status(self, s: VehicleState, wall_s: float) -> Message:
        """Every sensor present, enabled, healthy; GEOFENCE healthy (no breach) but absent, as
        ArduPilot reports a vehicle without a fence."""
        health = SENSORS | M.MAV_SYS_STATUS_GEOFENCE
        return self.mav.sys_status_encode(SENSORS, SENSORS, health, 0, 12600, -1, 100,
                                          0, 0, 0, 0, 0, 0)

    def _system_time(self, s: VehicleState, wall_s: float) -> Message:
        return self.mav.system_time_encode(0, self.boot_ms(wall_s))

    def _gps_raw_int(self, s: VehicleState, wall_s: float) -> Message:
        lat, lon = self._global_e7(s)
        speed = int(round(math.hypot(s.x[2], s.x[3]) * 100)) & 0xFFFF
        cog = int(round(math.degrees(math.atan2(s.x[3], s.x[2])) % 360 * 100)) % 36000
        return self.mav.gps_raw_int_encode(int(self.boot_ms(wall_s)) * 1000, M.GPS_FIX_TYPE_3D_FIX,
                                           lat, lon, self._amsl_mm(s), 70, 90, speed, cog, 16)

    def _attitude(self, s: VehicleState, wall_s: float) -> Message:
        return self.mav.attitude_encode(self.boot_ms(wall_s), 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)

    def _local_position(self, s: VehicleState, wall_s: float) -> Message:
        x = s.x
        return self.mav.local_position_ned_encode(
            self.boot_ms(wall_s), to_float32(x[0]), to_float32(x[1]), to_float32(-s.altitude),
            to_float32(x[2]), to_float32(x[3]), to_float32(-s.climb_rate))

    def _global_position(self, s: VehicleState, wall_s: float) -> Message:
        lat, lon = self._global_e7(s)
        vx, vy, vz = (int(round(v * 100)) for v in (s.x[2], s.x[3], -s.climb_rate))
        clamp = lambda v: max(min(v, 32767), -32768)  # noqa: E731 - int16 fields
        return self.mav.global_position_int_encode(
            self.boot_ms(wall_s), lat, lon, self._amsl_mm(s), int(round(s.altitude * 1000)),
            clamp(vx), clamp(vy), clamp(vz), 0)

    def _home_position(self, s: VehicleState, wall_s: float) -> Message:
        lat, lon = self._home_e7
        alt = int(round(self.ident.origin.alt_m * 1000))
        return self.mav.home_position_encode(lat, lon, alt, 0.0, 0.0, 0.0, [1.0, 0.0, 0.0, 0.0],
                                             0.0, 0.0, 0.0, int(self.boot_ms(wall_s)) * 1000)

    def _extended_sys_state(self, s: VehicleState, wall_s: float) -> Message:
        return self.mav.extended_sys_state_encode(M.MAV_VTOL_STATE_UNDEFINED, s.landed_state)

    def _autopilot_version(self, s: VehicleState, wall_s: float) -> Message:
        """flight_sw_version: the release the flavour follows (major << 24 | minor << 16 |
        patch << 8 | FIRMWARE_VERSION_TYPE_OFFICIAL); capabilities: what this vehicle does
        (:data:`CAPABILITIES`) and the parameter encoding it uses."""
        flavour = self.ident.flavour
        encoding = (M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE if flavour.param_bytewise
                    else M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST)
        caps = CAPABILITIES | encoding
        major, minor, patch = flavour.sw_version
        version = (major << 24) | (minor << 16) | (patch << 8) | M.FIRMWARE_VERSION_TYPE_OFFICIAL
        custom = list(b"scc-sil\0")
        return self.mav.autopilot_version_encode(caps, version, 0, 0, 0, custom, custom, custom,
                                                 0, 0, 0x5CC0000 + self.ident.sysid)

    def _sim_state(self, s: VehicleState, wall_s: float) -> Message:
        """ArduPilot SITL's SIM_STATE: level, yaw 0 (NED = body axes), lat/lon also as int."""
        lat, lon = self._global_e7(s)
        x = s.x
        return self.mav.sim_state_encode(
            1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, x[4], x[5], -GRAVITY, 0.0, 0.0, 0.0,
            lat / 1e7, lon / 1e7, self.ident.origin.alt_m + s.altitude, 0.0, 0.0,
            x[2], x[3], -s.climb_rate, lat, lon)

    def _hil_state_quaternion(self, s: VehicleState, wall_s: float) -> Message:
        """PX4 SITL's HIL_STATE_QUATERNION: speeds in cm/s, accelerations in mG (int16)."""
        lat, lon = self._global_e7(s)
        x = s.x
        cm = lambda v: max(min(int(round(v * 100)), 32767), -32768)  # noqa: E731
        mg = lambda a: max(min(int(round(a / GRAVITY * 1000)), 32767), -32768)  # noqa: E731
        speed = min(int(round(math.hypot(x[2], x[3]) * 100)), 65535)
        return self.mav.hil_state_quaternion_encode(
            int(self.boot_ms(wall_s)) * 1000, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, lat, lon,
            self._amsl_mm(s), cm(x[2]), cm(x[3]), cm(-s.climb_rate), speed, speed,
            mg(x[4]), mg(x[5]), -1000)


class StreamSchedule:
    """When each streamed message is due: O(1) to ask when nothing is due.

    ``interval_s`` per message id (absent = off). A message at interval i is due at the points
    ``origin_s + (phase + n) i`` of its grid: ``phase`` (a fraction of the interval) stands for
    when this vehicle booted. The vehicles of a fleet, each with its own phase, do not all send
    at once: 500 vehicles told to send five streams every 5 s would otherwise send 2500 frames in
    the same 20 ms. :meth:`due` returns the messages due at ``wall_s`` and moves each to its
    next grid point after ``wall_s`` (missed sends are not caught up).
    """

    def __init__(self, origin_s: float = 0.0, phase: float = 0.0) -> None:
        if not 0.0 <= phase < 1.0:
            raise ValueError(f"stream phase {phase} is not in [0, 1)")
        self._origin, self._phase = origin_s, phase
        self._interval: dict[int, float] = {}
        self._next: dict[int, float] = {}
        self._earliest = math.inf

    def _after(self, interval: float, wall_s: float, strictly: bool) -> float:
        """The first point of the grid of ``interval`` at (or, ``strictly``, after) ``wall_s``."""
        start = self._origin + self._phase * interval
        if wall_s < start:
            return start
        t = start + math.ceil((wall_s - start) / interval) * interval
        if t < wall_s:                                   # rounding
            t += interval
        return t + interval if strictly and t <= wall_s else t

    def set(self, intervals: Mapping[int, float], wall_s: float) -> None:
        """Replace the schedule: a message that stays on at its interval keeps its next due
        time; a new one, or one whose interval changed, is due at its grid's next point."""
        old_interval, old_next = self._interval, self._next
        self._interval = {m: i for m, i in intervals.items() if i > 0 and math.isfinite(i)}
        self._next = {m: old_next[m] if old_interval.get(m) == i else self._after(i, wall_s, False)
                      for m, i in self._interval.items()}
        self._earliest = min(self._next.values(), default=math.inf)

    @property
    def earliest(self) -> float:
        """When the next message is due (inf when every stream is off)."""
        return self._earliest

    def interval(self, msg_id: int) -> float | None:
        """The message's interval (s), None when off."""
        return self._interval.get(msg_id)

    def due(self, wall_s: float) -> list[int]:
        """Message ids due at ``wall_s``, in id order."""
        if wall_s < self._earliest:
            return []
        ids = sorted(m for m, t in self._next.items() if t <= wall_s)
        for m in ids:
            nxt = self._next[m] + self._interval[m]
            self._next[m] = nxt if nxt > wall_s else self._after(self._interval[m], wall_s, True)
        self._earliest = min(self._next.values(), default=math.inf)
        return ids
