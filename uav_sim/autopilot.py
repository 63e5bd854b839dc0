"""The vehicle's autopilot: a MAVLink 2 component (id 1) that behaves like ArduCopter or PX4.

Bytes in, bytes out; independent of the transport (the caller moves the bytes) and of the
physics (the caller flies :attr:`Autopilot.guidance` and reports back with
:meth:`Autopilot.observe`). What each flavour does is documented per message in
``docs/mavlink.md``; the references are ArduCopter's ``GCS_Mavlink.cpp`` / ``mode*.cpp`` and
PX4's ``Commander.cpp`` / ``mavlink_receiver.cpp``.

Two clocks
    ``now`` is the autopilot's flight clock (setpoint and failsafe timers, physics): the wall
    clock of a free-running vehicle, the SIL's simulated time for a clocked one once it
    ticks. ``wall`` is the wall clock of housekeeping (HEARTBEAT, streams, rate limits).

Guidance log
    Every change of :attr:`guidance` is appended to :attr:`guidance_log` with the flight-clock
    time it takes effect (a failsafe takes effect when the timeout expired, not when it was
    noticed); the vehicle drains it with :meth:`take_guidance_log` to integrate piecewise.

Bad input never raises: everything dropped or refused is counted in :attr:`counters`.
"""
from __future__ import annotations

import math
import struct
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from scc.sil import mavlink_map as mm
from scc.flavours import Flavour
from scc.flavours.base import ModeSpec
from scc.sil.geodesy import Origin

from .flight import Guidance
from .params import ParamTable
from .statustext import StatusTextLimiter
from .telemetry import (GROUP_OF_STREAM, HEARTBEAT_S, Identity, StreamSchedule, TelemetryEncoder,
                        VehicleState, group_messages)

M = mavlink2
FORCE_MAGIC = 21196                      # ARM_DISARM param2: force (MAVLink spec)
FALL_MPS = 10.0                          # a vehicle disarmed in the air falls
TAKEOFF_DONE_M = 0.1                     # take-off complete within this of its height
RTL_ARRIVED_M = 1.0                      # RTL descends once this close to home
FTP_NAK, FTP_ERR_UNKNOWN_COMMAND = 129, 7    # MAVLink FTP opcode Nak, error UnknownCommand
#: Messages a GCS sends that need no action (HEARTBEAT, SYSTEM_TIME: the SIL clock is not
#: a MAVLink message, see docs/sil.md).
SILENT_MESSAGES = frozenset({"HEARTBEAT", "SYSTEM_TIME"})

_POS = M.POSITION_TARGET_TYPEMASK_X_IGNORE | M.POSITION_TARGET_TYPEMASK_Y_IGNORE | M.POSITION_TARGET_TYPEMASK_Z_IGNORE
_VEL = M.POSITION_TARGET_TYPEMASK_VX_IGNORE | M.POSITION_TARGET_TYPEMASK_VY_IGNORE | M.POSITION_TARGET_TYPEMASK_VZ_IGNORE
_ACC = M.POSITION_TARGET_TYPEMASK_AX_IGNORE | M.POSITION_TARGET_TYPEMASK_AY_IGNORE | M.POSITION_TARGET_TYPEMASK_AZ_IGNORE
#: (position, velocity, acceleration) used: the combinations ArduCopter's GUIDED accepts.
VALID_TARGETS = frozenset({(True, False, False), (False, True, False), (True, True, False),
                           (False, False, True), (False, True, True), (True, True, True)})
#: Coordinate frames of SET_POSITION_TARGET_LOCAL_NED; with yaw fixed at 0 the body axes are
#: the NED axes. Offset frames take the position relative to the current one.
FRAMES = {M.MAV_FRAME_LOCAL_NED: False, M.MAV_FRAME_LOCAL_OFFSET_NED: True,
          M.MAV_FRAME_BODY_NED: True, M.MAV_FRAME_BODY_OFFSET_NED: True}

#: Frames of SET_POSITION_TARGET_GLOBAL_INT: True when the altitude is AMSL, False when it is
#: relative to home (terrain-relative is taken as home-relative: the scenario is flat).
GLOBAL_FRAMES = {M.MAV_FRAME_GLOBAL_INT: True, M.MAV_FRAME_GLOBAL: True,
                 M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT: False, M.MAV_FRAME_GLOBAL_RELATIVE_ALT: False,
                 M.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT: False, M.MAV_FRAME_GLOBAL_TERRAIN_ALT: False}

REJECT_REASONS = (
    *mm.PARSER_ERRORS,
    "wrong_sysid", "other_component", "unhandled_message",
    "unsupported_command", "unsupported_request", "unsupported_stream", "bad_param",
    "unknown_mode", "mode_refused", "arm_refused", "disarm_refused", "takeoff_refused",
    "unsupported_frame", "unsupported_type_mask", "non_finite", "over_limit", "denied_mode",
    "param_unknown", "param_refused", "ftp_unsupported", "failsafe", "statustext_suppressed",
)


@dataclass(frozen=True)
class Setpoint:
    """An accepted SET_POSITION_TARGET_LOCAL_NED, resolved to local NED (m, m/s, m/s^2)."""

    pos: tuple[float, float, float] | None
    vel: tuple[float, float, float] | None
    acc: tuple[float, float] | None
    time_boot_ms: int

    @property
    def times_out_in_guided(self) -> bool:
        """ArduCopter's guided timeout stops velocity/acceleration targets, not positions."""
        return self.pos is None


@dataclass(frozen=True)
class AutopilotSetup:
    """What an autopilot is built from: flavour, ids, where home is, parameter values (SI)."""

    flavour: Flavour
    sysid: int
    origin: Origin
    home_ne: tuple[float, float]
    params: dict[str, float]
    stream_phase: float = 0.0
    """When its HEARTBEAT and streams go out, as a fraction of their interval (the vehicles of a
    fleet booted at different times): see :class:`~uav_sim.telemetry.StreamSchedule`."""


#: (MAV_RESULT, what to send after the COMMAND_ACK): frames are built after the ACK is packed,
#: so that the wire order is the sequence-number order.
_Result = tuple[int, Callable[[], list[bytes]] | None]


class Autopilot:
    """The autopilot component of one simulated vehicle.

    Attributes reachable for MAVLink 2 signing: :attr:`mav` (the one pymavlink packer of
    (sysid, 1)) and :attr:`parser` (its :class:`~scc.sil.mavlink_map.FrameParser`).
    """

    def __init__(self, setup: AutopilotSetup, boot_wall_s: float, boot_now_s: float) -> None:
        self.flavour = setup.flavour
        self.sysid = setup.sysid
        self.params = ParamTable(self.flavour, setup.params)
        self.mav = mm.make_mav(self.sysid, mm.AUTOPILOT_COMPONENT_ID)
        self.parser = mm.FrameParser()
        self.telemetry = TelemetryEncoder(self.mav, Identity(
            self.flavour, self.sysid, setup.origin, setup.home_ne, boot_wall_s))
        self.statustext = StatusTextLimiter()
        self._counts = {r: 0 for r in REJECT_REASONS if r not in mm.PARSER_ERRORS}
        self.armed = False
        self.mode = self.flavour.boot_mode
        self.in_failsafe = False
        self.setpoint: Setpoint | None = None
        self._setpoint_s = boot_now_s            # flight clock of the last accepted setpoint
        self._stream_s = -math.inf               # PX4: last setpoint of any kind (proof of life)
        self.last_accel_slot_ms: int | None = None
        self._takeoff: tuple[float, float, float] | None = None   # (north, east, height)
        self._hold_alt: float | None = None      # a completed take-off's height, held
        self._rtl_landing = False
        self._stopped_in_guided = False
        self._state = VehicleState(np.zeros(6), 0.0, 0.0, M.MAV_LANDED_STATE_ON_GROUND)
        self.guidance = Guidance("idle")
        self.guidance_log: list[tuple[float, Guidance]] = []
        self._outbox: list[bytes] = []
        self._quiet_until = -math.inf            # no failsafe can fire before this flight time
        self._streams = StreamSchedule(boot_wall_s, setup.stream_phase)
        self._overrides: dict[int, float] = {}
        self._next_heartbeat = boot_wall_s + setup.stream_phase * HEARTBEAT_S
        self._groups = group_messages(self.flavour)
        self._reschedule(boot_wall_s)
        self._commands: dict[int, Callable[[mm.Message, float, float], _Result]] = {
            M.MAV_CMD_COMPONENT_ARM_DISARM: self._cmd_arm_disarm,
            M.MAV_CMD_DO_SET_MODE: self._cmd_set_mode,
            M.MAV_CMD_NAV_TAKEOFF: self._cmd_takeoff,
            M.MAV_CMD_NAV_LAND: lambda m, n, w: self._change_mode(self.flavour.land_mode, n),
            M.MAV_CMD_NAV_RETURN_TO_LAUNCH: lambda m, n, w: self._change_mode(self.flavour.rtl_mode, n),
            M.MAV_CMD_REQUEST_MESSAGE: self._cmd_request_message,
            M.MAV_CMD_SET_MESSAGE_INTERVAL: self._cmd_set_message_interval,
            M.MAV_CMD_GET_MESSAGE_INTERVAL: self._cmd_get_message_interval,
            M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: self._request(M.MAVLINK_MSG_ID_AUTOPILOT_VERSION),
            M.MAV_CMD_GET_HOME_POSITION: self._request(M.MAVLINK_MSG_ID_HOME_POSITION),
        }
        self._handlers: dict[str, Callable[[mm.Message, float, float], list[bytes]]] = {
            "COMMAND_LONG": self._on_command,
            "COMMAND_INT": self._on_command,
            "SET_MODE": self._on_set_mode,
            "SET_POSITION_TARGET_LOCAL_NED": self._on_position_target,
            "SET_POSITION_TARGET_GLOBAL_INT": self._on_global_target,
            "PARAM_REQUEST_LIST": self._on_param_request_list,
            "PARAM_REQUEST_READ": self._on_param_request_read,
            "PARAM_SET": self._on_param_set,
            "REQUEST_DATA_STREAM": self._on_request_data_stream,
            "TIMESYNC": self._on_timesync,
            "FILE_TRANSFER_PROTOCOL": self._on_ftp,
        }
        self._update_guidance(boot_now_s)

    # --- state ---------------------------------------------------------------------------------
    @property
    def counters(self) -> dict[str, int]:
        """Everything rejected or dropped, by reason (parser errors included)."""
        return {**self.parser.counters, **self._counts}

    @property
    def mode_spec(self) -> ModeSpec:
        return self.flavour.modes[self.mode]

    @property
    def taking_off(self) -> bool:
        """A take-off is climbing to its height."""
        return self._takeoff is not None

    @property
    def in_mission_mode(self) -> bool:
        """Armed in GUIDED / OFFBOARD."""
        return self.armed and self.mode == self.flavour.mission_mode

    def _count(self, reason: str) -> None:
        self._counts[reason] += 1

    def _text(self, severity: int, text: str, key: str, wall_s: float) -> list[bytes]:
        """A STATUSTEXT, unless the same ``key`` was said too recently (then counted)."""
        if not self.statustext.allow(key, wall_s):
            self._count("statustext_suppressed")
            return []
        return [mm.encode_statustext(self.mav, severity, text)]

    # --- vehicle-facing API ------------------------------------------------------------------------
    def observe(self, state: VehicleState, now: float) -> None:
        """The vehicle's state after its latest physics step (take-off, landing, RTL progress)."""
        self._state = state
        if self._takeoff is not None and state.altitude >= self._takeoff[2] - TAKEOFF_DONE_M:
            self._takeoff_complete(now)
        spec = self.mode_spec
        if self.armed and spec.behaviour in ("land", "rtl") and state.landed_state == M.MAV_LANDED_STATE_ON_GROUND \
                and (spec.behaviour == "land" or self._rtl_landing):
            self._set_armed(False, now)          # both autopilots disarm after landing
        if spec.behaviour == "rtl" and not self._rtl_landing \
                and math.hypot(state.x[0], state.x[1]) < RTL_ARRIVED_M:
            self._rtl_landing = True
            self._update_guidance(now)

    def rebase(self, now: float) -> None:
        """The flight clock switched (a clocked vehicle's first tick): restart its timers."""
        self._state_changed()
        self._setpoint_s = now
        if self._stream_s > -math.inf:
            self._stream_s = now

    def take_guidance_log(self) -> list[tuple[float, Guidance]]:
        """Guidance changes since the last call, with their flight-clock times."""
        log, self.guidance_log = self.guidance_log, []
        return log

    def heartbeat(self) -> bytes:
        """HEARTBEAT: the flavour's MAV_AUTOPILOT, base_mode and custom_mode."""
        f = self.flavour
        return mm.encode_heartbeat(self.mav, f.base_mode(self.mode, self.armed),
                                   f.custom_mode(self.mode), self._system_status(), f.autopilot)

    def handle(self, data: bytes, now: float, wall: float) -> list[bytes]:
        """MAVLink bytes in -> anything queued, then the immediate replies (packing order, so
        sequence numbers and signing timestamps go out increasing)."""
        self.check_failsafe(now, wall)
        replies = self._take_outbox()
        for msg in self.parser.feed(data):
            replies.extend(self._dispatch(msg, now, wall))
        return replies

    def poll(self, now: float, wall: float) -> list[bytes]:
        """Frames due at ``wall`` (HEARTBEAT, streams) and queued ones (failsafe notice).

        O(1) when nothing is due: two comparisons and a list check.
        """
        if now > self._quiet_until:
            self.check_failsafe(now, wall)
        if not self._outbox and wall < self._next_heartbeat and wall < self._streams.earliest:
            return []
        frames = self._take_outbox()
        if wall >= self._next_heartbeat:
            frames.append(self.heartbeat())
            self._next_heartbeat += HEARTBEAT_S
            if self._next_heartbeat <= wall:     # late (a stalled caller): no burst to catch up
                self._next_heartbeat = wall + HEARTBEAT_S
        for msg_id in self._streams.due(wall):
            frames.append(self._message(msg_id, wall))
        return frames

    def _take_outbox(self) -> list[bytes]:
        frames, self._outbox = self._outbox, []
        return frames

    # --- dispatch -----------------------------------------------------------------------------------
    def _dispatch(self, msg: mm.Message, now: float, wall: float) -> list[bytes]:
        kind = msg.get_type()
        if kind in SILENT_MESSAGES:
            return []
        handler = self._handlers.get(kind)
        if handler is None:
            self._count("unhandled_message")
            return []
        if not self._accepts_source(msg) or not self._addressed_to_me(msg):
            return []
        try:
            return handler(msg, now, wall)
        except (ValueError, OverflowError, struct.error):   # hostile field values
            self._count("bad_param")
            return []

    def _accepts_source(self, msg: mm.Message) -> bool:
        """SYSID_ENFORCE: only the GCS system id commands the vehicle (else any system)."""
        if self.params["gcs_enforce"] and msg.get_srcSystem() != int(self.params["gcs_sysid"]):
            self._count("wrong_sysid")
            return False
        return True

    def _addressed_to_me(self, msg: mm.Message) -> bool:
        target = getattr(msg, "target_system", mm.BROADCAST_ID)
        if target not in (mm.BROADCAST_ID, self.sysid):
            self._count("wrong_sysid")
            return False
        component = getattr(msg, "target_component", mm.BROADCAST_ID)
        if component not in (mm.BROADCAST_ID, mm.AUTOPILOT_COMPONENT_ID):
            self._count("other_component")       # e.g. the ranging payload (158): not ours
            return False
        return True

    # --- commands --------------------------------------------------------------------------------------
    def _on_command(self, msg: mm.Message, now: float, wall: float) -> list[bytes]:
        """COMMAND_LONG / COMMAND_INT -> COMMAND_ACK (+ frames), for every command."""
        command = self._commands.get(msg.command)
        if command is None:
            self._count("unsupported_command")
            result, then = M.MAV_RESULT_UNSUPPORTED, None
        else:
            result, then = command(_CommandParams(msg), now, wall)
        return self._ack(msg.command, result, then, msg)

    def _ack(self, command: int, result: int, then: Callable[[], list[bytes]] | None,
             msg: mm.Message) -> list[bytes]:
        """COMMAND_ACK to the sender, then the frames the command produces."""
        ack = mm.encode_command_ack(self.mav, command, result, msg.get_srcSystem(),
                                    msg.get_srcComponent())
        return [ack, *(then() if then is not None else [])]

    def _refused(self, reason: str, text: str, wall: float) -> _Result:
        self._count(reason)
        return self.flavour.mode_refused, lambda: self._text(M.MAV_SEVERITY_WARNING, text, reason, wall)

    def _cmd_arm_disarm(self, msg: "_CommandParams", now: float, wall: float) -> _Result:
        """param1 1 arm / 0 disarm; param2 21196 forces (disarm in flight)."""
        if msg.param1 not in (0.0, 1.0):
            self._count("bad_param")
            return M.MAV_RESULT_DENIED, None
        forced = msg.param2 == FORCE_MAGIC
        if msg.param1 == 1.0:
            if self.armed:
                return M.MAV_RESULT_ACCEPTED, None
            why = self._arming_refusal()
            if why is not None and not forced:
                return self._refused("arm_refused", why, wall)
            self._set_armed(True, now)
            return M.MAV_RESULT_ACCEPTED, None
        if self.armed and not forced and self._state.landed_state != M.MAV_LANDED_STATE_ON_GROUND:
            return self._refused("disarm_refused", self.flavour.disarm_refused_text, wall)
        self._set_armed(False, now)
        return M.MAV_RESULT_ACCEPTED, None

    def _arming_refusal(self) -> str | None:
        """Why the vehicle cannot arm now, None if it can."""
        return self.flavour.arming_refusal(self.mode, self._stream_alive(self._setpoint_s))

    def _cmd_set_mode(self, msg: "_CommandParams", now: float, wall: float) -> _Result:
        name = self.flavour.name_of_command(msg.param1, msg.param2, msg.param3)
        if name is None:
            self._count("unknown_mode")
            return self.flavour.mode_refused, None
        return self._change_mode(name, now, wall)

    def _on_set_mode(self, msg: mm.Message, now: float, wall: float) -> list[bytes]:
        """SET_MODE (deprecated, MAVProxy and QGC still send it) -> COMMAND_ACK."""
        name = None
        if msg.base_mode & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            name = self.flavour.name_of_custom_mode(msg.custom_mode)
        if name is None:
            self._count("unknown_mode")
            result, then = self.flavour.mode_refused, None
        else:
            result, then = self._change_mode(name, now, wall)
        return self._ack(self.flavour.set_mode_ack_command, result, then, msg)

    def _change_mode(self, name: str, now: float, wall: float | None = None) -> _Result:
        """Enter mode ``name`` if the flavour flies it and allows it now."""
        wall = now if wall is None else wall
        if name not in self.flavour.modes:
            return self._refused("mode_refused", f"Flight mode change failed: {name}", wall)
        why = self.flavour.mode_change_refusal(name, self._stream_alive(now))
        if why is not None:
            return self._refused("mode_refused", why, wall)
        self._enter_mode(name, now)
        return M.MAV_RESULT_ACCEPTED, None

    def _cmd_takeoff(self, msg: "_CommandParams", now: float, wall: float) -> _Result:
        """MAV_CMD_NAV_TAKEOFF: ArduCopter in GUIDED (param7 height above home), PX4 by
        switching to AUTO.TAKEOFF (param7 AMSL altitude, NaN: MIS_TAKEOFF_ALT)."""
        f, x = self.flavour, self._state.x
        height = f.takeoff_height(msg.param7, self.telemetry.ident.origin.alt_m,
                                  self.params["takeoff_alt_m"])
        refused = f.takeoff_refusal(height, self.armed, self.mode,
                                    self._state.landed_state == M.MAV_LANDED_STATE_ON_GROUND)
        if refused is not None:
            self._count("takeoff_refused")
            return refused, None
        self._takeoff = (float(x[0]), float(x[1]), float(height))
        if f.takeoff_switches_mode:
            return self._change_mode(f.takeoff_mode, now, wall)
        self._update_guidance(now)
        return M.MAV_RESULT_ACCEPTED, None

    def _request(self, msg_id: int) -> Callable[["_CommandParams", float, float], _Result]:
        return lambda msg, now, wall: (M.MAV_RESULT_ACCEPTED, lambda: [self._message(msg_id, wall)])

    def _cmd_request_message(self, msg: "_CommandParams", now: float, wall: float) -> _Result:
        msg_id = mm.param_to_int(msg.param1)
        if msg_id is None or not self.telemetry.supports(msg_id):
            self._count("unsupported_request")
            return M.MAV_RESULT_UNSUPPORTED, None
        return M.MAV_RESULT_ACCEPTED, lambda: [self._message(msg_id, wall)]

    def _message(self, msg_id: int, wall: float) -> bytes:
        if msg_id == M.MAVLINK_MSG_ID_HEARTBEAT:
            return self.heartbeat()
        return self.telemetry.frame(msg_id, self._state, wall)

    # --- streams ----------------------------------------------------------------------------------------
    def _reschedule(self, wall: float) -> None:
        intervals: dict[int, float] = {}
        for key, ids in self._groups.items():
            hz = self.params[key]
            for msg_id in ids:
                intervals[msg_id] = 1.0 / hz if hz > 0 else 0.0
        intervals.update(self._overrides)
        intervals.pop(M.MAVLINK_MSG_ID_HEARTBEAT, None)
        self._streams.set(intervals, wall)

    def _cmd_set_message_interval(self, msg: "_CommandParams", now: float, wall: float) -> _Result:
        """param1 message id, param2 interval in us (-1 off, 0 default)."""
        msg_id, interval = mm.param_to_int(msg.param1), msg.param2
        if msg_id is None or not self.telemetry.supports(msg_id) or msg_id == M.MAVLINK_MSG_ID_HEARTBEAT:
            self._count("unsupported_stream")
            return M.MAV_RESULT_UNSUPPORTED, None
        if not math.isfinite(interval) or interval < -1:
            self._count("bad_param")
            return M.MAV_RESULT_DENIED, None
        if interval == 0:
            self._overrides.pop(msg_id, None)
        else:
            self._overrides[msg_id] = 0.0 if interval < 0 else interval / 1e6
        self._reschedule(wall)
        return M.MAV_RESULT_ACCEPTED, None

    def _cmd_get_message_interval(self, msg: "_CommandParams", now: float, wall: float) -> _Result:
        msg_id = mm.param_to_int(msg.param1)
        if msg_id is None or not self.telemetry.supports(msg_id):
            self._count("unsupported_stream")
            return M.MAV_RESULT_UNSUPPORTED, None
        if msg_id == M.MAVLINK_MSG_ID_HEARTBEAT:
            interval_us = int(HEARTBEAT_S * 1e6)
        else:
            interval = self._streams.interval(msg_id)
            interval_us = -1 if interval is None else int(round(interval * 1e6))
        return M.MAV_RESULT_ACCEPTED, lambda: [
            mm.pack(self.mav, self.mav.message_interval_encode(msg_id, interval_us))]

    def _on_request_data_stream(self, msg: mm.Message, now: float, wall: float) -> list[bytes]:
        """REQUEST_DATA_STREAM sets the SRx rate of one group (ALL: of every group)."""
        rate = msg.req_message_rate if msg.start_stop else 0
        if msg.req_stream_id == M.MAV_DATA_STREAM_ALL:
            keys = list(GROUP_OF_STREAM.values())
        elif msg.req_stream_id in GROUP_OF_STREAM:
            keys = [GROUP_OF_STREAM[msg.req_stream_id]]
        else:
            self._count("unsupported_stream")
            return []
        for key in keys:
            self.params.set_key(key, min(rate, 50))
        self._reschedule(wall)
        return []

    # --- parameters -------------------------------------------------------------------------------------
    def _param_value(self, index: int) -> bytes:
        name, value, ptype = self.params.encode(index)
        return mm.pack(self.mav, self.mav.param_value_encode(
            name.encode("ascii"), value, ptype, len(self.params), index))

    def _on_param_request_list(self, msg: mm.Message, now: float, wall: float) -> list[bytes]:
        return [self._param_value(i) for i in range(len(self.params))]

    def _on_param_request_read(self, msg: mm.Message, now: float, wall: float) -> list[bytes]:
        index = msg.param_index
        if index < 0:
            index = self.params.index_of(_param_name(msg.param_id))
        if index is None or not 0 <= index < len(self.params):
            self._count("param_unknown")
            return []
        return [self._param_value(index)]

    def _on_param_set(self, msg: mm.Message, now: float, wall: float) -> list[bytes]:
        name = _param_name(msg.param_id)
        index = self.params.index_of(name)
        if index is None:
            self._count("param_unknown")
            return []
        value = self.params.decode(index, msg.param_value, msg.param_type)
        why = None if value is None else self.params.set(index, value)
        frames: list[bytes] = []
        if value is None or why is not None:
            self._count("param_refused")
            frames = self._text(M.MAV_SEVERITY_WARNING, f"Param set refused: {why}", "param", wall)
        self._reschedule(wall)
        self._update_guidance(now)
        return [self._param_value(index), *frames]

    # --- time sync --------------------------------------------------------------------------------------
    def _on_timesync(self, msg: mm.Message, now: float, wall: float) -> list[bytes]:
        """TIMESYNC request (tc1 = 0) -> answer tc1 = own time (ns), ts1 echoed."""
        if msg.tc1 != 0:
            return []
        own_ns = int((wall - self.telemetry.ident.boot_wall_s) * 1e9)
        return [mm.pack(self.mav, self.mav.timesync_encode(own_ns, msg.ts1))]

    # --- MAVLink FTP -------------------------------------------------------------------------------------
    def _on_ftp(self, msg: mm.Message, now: float, wall: float) -> list[bytes]:
        """No MAVLink FTP here: every request gets NAK UnknownCommand (the FTP service's answer
        to a command it does not support), so a GCS falls back to the parameter protocol at
        once instead of timing out (https://mavlink.io/en/services/ftp.html)."""
        payload = bytes(msg.payload)
        seq, session, opcode = struct.unpack_from("<HBB", payload)
        self._count("ftp_unsupported")
        reply = struct.pack("<HBBBBBBI", (seq + 1) % 65536, session, FTP_NAK, 1, opcode, 0, 0, 0)
        reply += bytes([FTP_ERR_UNKNOWN_COMMAND])
        reply += bytes(251 - len(reply))
        return [mm.pack(self.mav, self.mav.file_transfer_protocol_encode(
            0, msg.get_srcSystem(), msg.get_srcComponent(), list(reply)))]

    # --- setpoints --------------------------------------------------------------------------------------
    def _on_position_target(self, msg: mm.Message, now: float, wall: float) -> list[bytes]:
        """SET_POSITION_TARGET_LOCAL_NED: position, velocity or acceleration targets (yaw ignored)."""
        refusal = self._target_refusal(msg)
        if refusal is not None:
            reason, text = refusal
            self._count(reason)
            return self._text(M.MAV_SEVERITY_WARNING, text, reason, wall)
        setpoint = self._resolve_target(msg)
        self._state_changed()
        if self.flavour.setpoints_are_a_stream:
            self._stream_s = now                 # offboard proof of life, in any mode
        why = self.flavour.setpoint_refusal(self.mode)
        if why is not None:
            self._count("denied_mode")
            return self._text(M.MAV_SEVERITY_WARNING, why, "denied_mode", wall)
        self.setpoint = setpoint
        self._setpoint_s = now
        self._stopped_in_guided = False
        self._hold_alt = None
        if self.mode == self.flavour.mission_mode:
            self._takeoff = None                 # a target ends a GUIDED take-off (its sub-mode)
        if setpoint.acc is not None and setpoint.pos is None and setpoint.vel is None:
            self.last_accel_slot_ms = setpoint.time_boot_ms
        if self.mode == self.flavour.mission_mode:
            self._update_guidance(now)
        return []

    def _on_global_target(self, msg: mm.Message, now: float, wall: float) -> list[bytes]:
        """SET_POSITION_TARGET_GLOBAL_INT (ArduCopter GUIDED / PX4 OFFBOARD take it too): the
        position (degE7, m) turned into the local frame, then handled as a local target."""
        amsl = GLOBAL_FRAMES.get(msg.coordinate_frame)
        if amsl is None:
            self._count("unsupported_frame")
            return self._text(M.MAV_SEVERITY_WARNING,
                              f"Setpoint ignored: unsupported coordinate_frame {msg.coordinate_frame}",
                              "unsupported_frame", wall)
        ident = self.telemetry.ident
        north, east = self.telemetry.from_home_e7(msg.lat_int, msg.lon_int)
        height = msg.alt - ident.origin.alt_m if amsl else msg.alt
        local = _LocalTarget(M.MAV_FRAME_LOCAL_NED, msg.type_mask, north, east, -height,
                             msg.vx, msg.vy, msg.vz,
                             msg.afx, msg.afy, msg.afz, msg.time_boot_ms)
        return self._on_position_target(local, now, wall)

    def _target_refusal(self, msg: mm.Message) -> tuple[str, str] | None:
        """(counter, STATUSTEXT) for a target the autopilot cannot fly, None if it can."""
        if msg.coordinate_frame not in FRAMES:
            return "unsupported_frame", f"Setpoint ignored: unsupported coordinate_frame {msg.coordinate_frame}"
        used = _used(msg.type_mask)
        if msg.type_mask & M.POSITION_TARGET_TYPEMASK_FORCE_SET or used not in VALID_TARGETS:
            return "unsupported_type_mask", f"Setpoint ignored: unsupported type_mask 0x{msg.type_mask:04X}"
        fields = (("x", "y", "z"), ("vx", "vy", "vz"), ("afx", "afy"))
        values = [getattr(msg, f) for u, names in zip(used, fields) if u for f in names]
        if not all(math.isfinite(v) for v in values):
            return "non_finite", "Setpoint ignored: non-finite value"
        if used[2]:
            norm, limit = math.hypot(msg.afx, msg.afy), self.params["accel_limit_mps2"]
            if norm > limit:
                return "over_limit", f"Setpoint ignored: acceleration {norm:.2f} m/s^2 exceeds {limit:g}"
        return None

    def _resolve_target(self, msg: mm.Message) -> Setpoint:
        """The target in local NED relative to home; offset frames add the current position."""
        use_pos, use_vel, use_acc = _used(msg.type_mask)
        pos = vel = acc = None
        if use_pos:
            pos = (msg.x, msg.y, msg.z)
            if FRAMES[msg.coordinate_frame]:
                x = self._state.x
                pos = (pos[0] + float(x[0]), pos[1] + float(x[1]), pos[2] - self._state.altitude)
        if use_vel:
            vel = (msg.vx, msg.vy, msg.vz)
        if use_acc:
            acc = (msg.afx, msg.afy)
        return Setpoint(pos, vel, acc, int(msg.time_boot_ms))

    def _stream_alive(self, now: float) -> bool:
        """PX4: setpoints arrived within COM_OF_LOSS_T (the offboard signal is valid)."""
        return now - self._stream_s <= self.params["failsafe_timeout_s"]

    # --- modes, arming, failsafe -------------------------------------------------------------------------
    def _set_armed(self, armed: bool, now: float) -> None:
        if armed and not self.armed:
            self._setpoint_s = now
        if not armed:
            self._hold_alt = None
            if self.flavour.disarm_clears_targets:
                self._takeoff = None
                self.setpoint = None
        self.armed = armed
        self._update_guidance(now)

    def _enter_mode(self, name: str, now: float, keep_hold_alt: bool = False) -> None:
        if not keep_hold_alt:
            self._hold_alt = None
        if name != self.mode:
            clear_setpoint, clear_takeoff = self.flavour.clears_on_mode_change(name)
            if clear_setpoint:
                self.setpoint = None
            if clear_takeoff:
                self._takeoff = None
            self._rtl_landing = False
            self._stopped_in_guided = False
            self._setpoint_s = now
        self.mode = name
        self.in_failsafe = False
        self._update_guidance(now)

    def _state_changed(self) -> None:
        """Something the failsafe depends on changed: check it again at the next call."""
        self._quiet_until = -math.inf

    def check_failsafe(self, now: float, wall: float) -> None:
        """Setpoint loss: ArduCopter's guided timeout / PX4's offboard loss (COM_OF_LOSS_T)."""
        if not self.in_mission_mode:
            self._quiet_until = math.inf         # until a mode, arming or setpoint change
            return
        timeout, f, sp = self.params["failsafe_timeout_s"], self.flavour, self.setpoint
        since = f.failsafe_since(sp is not None, sp is not None and sp.times_out_in_guided,
                                 self._stopped_in_guided, self._setpoint_s, self._stream_s)
        if since is None:
            self._quiet_until = math.inf
            return
        if now - since <= timeout:
            self._quiet_until = since + timeout
            return
        at = since + timeout
        target = f.failsafe_mode(int(self.params["failsafe_action"]))
        self._count("failsafe")
        text = f"Failsafe: setpoints lost for {now - since:.1f} s, {target}"
        self._outbox.extend(self._text(M.MAV_SEVERITY_CRITICAL, text, "failsafe", wall))
        if target == f.stop_in_mission_on_failsafe:   # ArduCopter's own: stop, stay GUIDED
            self._stopped_in_guided = True
            self._update_guidance(at)
            return
        if not f.failsafe_keeps_setpoint:
            self.setpoint = None
        self._enter_mode(target, at)
        self.in_failsafe = True
        self._outbox.append(self.heartbeat())    # a mode change of its own: say so at once

    def _takeoff_complete(self, now: float) -> None:
        """PX4's AUTO.TAKEOFF ends in Hold; ArduCopter's GUIDED holds where it got to; both
        hold the take-off height."""
        self._hold_alt = self._takeoff[2]
        self._takeoff = None
        after = self.flavour.mode_after_takeoff(self.mode)
        if after is not None:
            self._enter_mode(after, now, keep_hold_alt=True)
            self._outbox.append(self.heartbeat())
            return
        self._update_guidance(now)

    def _system_status(self) -> int:
        if self.in_failsafe:
            return M.MAV_STATE_CRITICAL
        return M.MAV_STATE_ACTIVE if self.armed else M.MAV_STATE_STANDBY

    # --- guidance ------------------------------------------------------------------------------------------
    def _update_guidance(self, now: float) -> None:
        self._state_changed()
        g = self._compute_guidance()
        if g != self.guidance:
            self.guidance = g
            self.guidance_log.append((now, g))

    def _vertical(self, **kw) -> dict:
        p = self.params
        return {"up_mps": p["climb_mps"], "down_mps": p["descent_mps"], **kw}

    def _landing(self) -> dict:
        """Descend at the land speed down to the ground."""
        land = self.params["land_mps"]
        return {"up_mps": 0.0, "down_mps": land, "climb": -land}

    def _compute_guidance(self) -> Guidance:
        if not self.armed:
            if self._state.altitude > 0:
                return Guidance("idle", climb=-FALL_MPS, up_mps=0.0, down_mps=FALL_MPS)
            return Guidance("idle")
        behaviour = self.mode_spec.behaviour
        if self._takeoff is not None and behaviour in ("mission", "takeoff"):
            north, east, height = self._takeoff
            return Guidance("position", (north, east), **self._vertical(alt=height))
        if behaviour == "drift":
            return Guidance("drift", **self._vertical())
        if behaviour in ("hold", "brake", "takeoff"):
            return Guidance("stop", **self._vertical(alt=self._hold_alt))
        if behaviour == "land":
            return Guidance("stop", **self._landing())
        if behaviour == "rtl":
            if self._rtl_landing:
                return Guidance("position", (0.0, 0.0), **self._landing())
            alt = max(self._state.altitude, self.params["rtl_alt_m"])
            return Guidance("position", (0.0, 0.0), **self._vertical(alt=alt))
        return self._mission_guidance()

    def _mission_guidance(self) -> Guidance:
        sp = self.setpoint
        if sp is None or self._stopped_in_guided:
            return Guidance("stop", **self._vertical(alt=self._hold_alt))
        alt = None if sp.pos is None else -sp.pos[2]
        climb = None if sp.vel is None or alt is not None else -sp.vel[2]
        vertical = self._vertical(alt=alt, climb=climb)
        ff = (sp.vel[0], sp.vel[1]) if sp.vel is not None else (0.0, 0.0)
        if sp.pos is not None:
            return Guidance("position", (sp.pos[0], sp.pos[1]), ff, **vertical)
        if sp.vel is not None:
            return Guidance("velocity", ff, **vertical)
        return Guidance("accel", sp.acc, **vertical)


@dataclass(frozen=True)
class _LocalTarget:
    """The fields of a SET_POSITION_TARGET_LOCAL_NED that the setpoint handling reads."""

    coordinate_frame: int
    type_mask: int
    x: float
    y: float
    z: float
    vx: float
    vy: float
    vz: float
    afx: float
    afy: float
    afz: float
    time_boot_ms: int


class _CommandParams:
    """COMMAND_LONG and COMMAND_INT seen alike: param1..7 (COMMAND_INT x, y, z as 5, 6, 7)."""

    __slots__ = ("command", "param1", "param2", "param3", "param4", "param5", "param6", "param7")

    def __init__(self, msg: mm.Message) -> None:
        self.command = msg.command
        self.param1, self.param2, self.param3, self.param4 = msg.param1, msg.param2, msg.param3, msg.param4
        if msg.get_type() == "COMMAND_INT":
            self.param5, self.param6, self.param7 = float(msg.x), float(msg.y), float(msg.z)
        else:
            self.param5, self.param6, self.param7 = msg.param5, msg.param6, msg.param7


def _used(type_mask: int) -> tuple[bool, bool, bool]:
    """(position, velocity, acceleration) used: none of the group's ignore bits set."""
    return not type_mask & _POS, not type_mask & _VEL, not type_mask & _ACC


def _param_name(raw) -> str:
    name = raw.decode("ascii", "replace") if isinstance(raw, bytes) else str(raw)
    return name.split("\0", 1)[0]
