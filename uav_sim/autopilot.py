"""The vehicle's MAVLink behaviour: an autopilot that speaks MAVLink 2, bytes in, bytes out.

Independent of the transport (the caller moves the bytes) and of the dynamics (the caller
asks :meth:`Autopilot.commanded_accel` what to apply). The wire format is fixed in
:mod:`scc.sil.mavlink_map`.

Behaviour
    * COMMAND_LONG ``COMPONENT_ARM_DISARM`` / ``DO_SET_MODE`` / ``REQUEST_MESSAGE`` are
      answered with COMMAND_ACK; unknown commands with ``MAV_RESULT_UNSUPPORTED``.
    * SET_POSITION_TARGET_LOCAL_NED with an acceleration-only type mask, armed and in the
      offboard mode, becomes the commanded acceleration (zero-order hold until the next
      one). Everything else is refused with a STATUSTEXT saying why, and counted.
    * Frames addressed to another system (target_system not this id and not the broadcast
      id 0) or sent by a system not in ``accept_sysids`` are dropped (``wrong_sysid``);
      frames for another component (not this one, not 0) are dropped (``wrong_compid``).

Offboard failsafe
    Real autopilots stop following external setpoints when the stream stops: PX4 leaves
    OFFBOARD when setpoints arrive at less than 2 Hz (after ``COM_OF_LOSS_T``) and runs its
    offboard-loss action; ArduPilot Copter stops a velocity/acceleration target in GUIDED
    after 3 s without an update. Here the timeout and the action come from
    :class:`AutopilotConfig` (default 3 s, ``brake``). Once no setpoint has arrived for more
    than ``failsafe_timeout_s`` while armed in the offboard mode (the clock starts when the
    mode is entered or the vehicle armed, so "never received" also triggers it), the
    autopilot queues one STATUSTEXT ``failsafe: no setpoint for X s, action A`` and leaves
    the offboard mode like PX4: to ``MODE_BRAKE`` (``brake``) or ``MODE_HOLD``
    (``hold``). To resume, the CC sets the offboard mode again and streams setpoints.
    Note that the SIL's CC sends one setpoint per slot (1 Hz with 1 s slots), below PX4's
    2 Hz, which is why the default timeout follows ArduPilot.

Custom modes (ArduCopter numbering, see :mod:`scc.sil.mavlink_map`)
    ``MODE_OFFBOARD`` = 4 (GUIDED), ``MODE_HOLD`` = 2 (ALT_HOLD, the initial mode),
    ``MODE_BRAKE`` = 17 (BRAKE).

What the vehicle applies (:meth:`Autopilot.commanded_accel`)
    ``Command("accel", ax, ay)``: the held target. ``Command("hold", 0, 0)``: zero commanded
    acceleration, attitude held, position/velocity drift uncontrolled (ALT_HOLD, disarmed,
    or offboard before the first setpoint). ``Command("brake", 0, 0)``: the vehicle model
    decelerates to rest with its own braking law (BRAKE).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Literal

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from scc.sil import mavlink_map as mm

FailsafeAction = Literal["hold", "brake"]
CommandKind = Literal["accel", "hold", "brake"]

_FAILSAFE_MODES: dict[str, int] = {"hold": mm.MODE_HOLD, "brake": mm.MODE_BRAKE}

#: Every reason the autopilot counts (parser errors included); all start at 0.
REJECT_REASONS = (
    *mm.PARSER_ERRORS,
    "wrong_sysid",
    "wrong_compid",
    "unhandled_message",
    "unsupported_command",
    "unsupported_request",
    "bad_param",
    "unknown_mode",
    "not_ready",
    "unsupported_frame",
    "unsupported_type_mask",
    "non_finite",
    "over_limit",
    "denied_disarmed",
    "denied_mode",
    "failsafe",
)


@dataclass(frozen=True)
class AutopilotConfig:
    """Autopilot parameters.

    ``offboard_mode`` is the custom mode in which acceleration targets are followed
    (default 4 = ArduCopter GUIDED). ``accept_sysids`` are the systems allowed to command
    the vehicle (default: the CC, 255).
    """

    accel_limit_mps2: float = 10.0
    failsafe_timeout_s: float = 3.0
    failsafe_action: FailsafeAction = "brake"
    offboard_mode: int = mm.MODE_OFFBOARD
    accept_sysids: frozenset[int] = field(default_factory=lambda: frozenset({mm.CC_SYSTEM_ID}))

    def __post_init__(self) -> None:
        if not (math.isfinite(self.accel_limit_mps2) and self.accel_limit_mps2 > 0):
            raise ValueError(
                f"accel_limit_mps2 must be finite and > 0, got {self.accel_limit_mps2!r}"
            )
        if not (math.isfinite(self.failsafe_timeout_s) and self.failsafe_timeout_s > 0):
            raise ValueError(
                f"failsafe_timeout_s must be finite and > 0, got {self.failsafe_timeout_s!r}"
            )
        if self.failsafe_action not in _FAILSAFE_MODES:
            raise ValueError(
                f"failsafe_action must be 'hold' or 'brake', got {self.failsafe_action!r}"
            )
        if self.offboard_mode in _FAILSAFE_MODES.values():
            raise ValueError(f"offboard_mode {self.offboard_mode} collides with a failsafe mode")
        object.__setattr__(self, "accept_sysids", frozenset(self.accept_sysids))


@dataclass(frozen=True)
class Command:
    """What the vehicle applies now: an acceleration target, hold, or brake."""

    kind: CommandKind
    ax: float = 0.0
    ay: float = 0.0


@dataclass(frozen=True)
class _Telemetry:
    """Latest state estimate the vehicle gave the autopilot (for LOCAL_POSITION_NED)."""

    slot_ms: int
    velocity: tuple[float, float]
    h_v: float


_ACK = tuple[int, list[bytes]]  # (MAV_RESULT, frames to queue after the ACK)


class Autopilot:
    """MAVLink 2 autopilot of UAV_A ``system_id`` (component 1)."""

    def __init__(self, system_id: int, config: AutopilotConfig | None = None) -> None:
        self._config = config if config is not None else AutopilotConfig()
        self._system_id = system_id
        self._mav = mm.make_mav(system_id, mm.AUTOPILOT_COMPONENT_ID)
        self._parser = mm.FrameParser()
        self._counts: dict[str, int] = {
            reason: 0 for reason in REJECT_REASONS if reason not in mm.PARSER_ERRORS
        }
        self._armed = False
        self._mode = mm.MODE_HOLD
        self._in_failsafe = False
        self._setpoint: tuple[float, float] | None = None
        self._setpoint_slot_ms: int | None = None
        self._timer_start_s: float | None = None  # last setpoint, offboard entry or arming
        self._pending_sensing: list[int] = []
        self._outgoing: list[bytes] = []
        self._telemetry: _Telemetry | None = None

    # --- state ------------------------------------------------------------------------------

    @property
    def system_id(self) -> int:
        """MAVLink system id (= UAV_A index, 1-based)."""
        return self._system_id

    @property
    def config(self) -> AutopilotConfig:
        """The parameters."""
        return self._config

    @property
    def armed(self) -> bool:
        """True when armed."""
        return self._armed

    @property
    def mode(self) -> int:
        """Current custom mode."""
        return self._mode

    @property
    def in_failsafe(self) -> bool:
        """True from the offboard failsafe until the next accepted mode change."""
        return self._in_failsafe

    @property
    def last_setpoint_slot_ms(self) -> int | None:
        """time_boot_ms (slot stamp) of the acceleration target being held, if any."""
        return self._setpoint_slot_ms

    @property
    def counters(self) -> dict[str, int]:
        """Everything rejected or dropped, by reason (parser errors included).

        ``failsafe`` counts failsafe entries. All reasons of :data:`REJECT_REASONS` are present.
        """
        return {**self._parser.counters, **self._counts}

    # --- vehicle-facing API ------------------------------------------------------------------

    def update_telemetry(self, slot_ms: int, velocity: tuple[float, float], h_v: float) -> None:
        """Give the autopilot its velocity estimate (to answer LOCAL_POSITION_NED requests)."""
        self._telemetry = _Telemetry(slot_ms, (float(velocity[0]), float(velocity[1])), float(h_v))

    def commanded_accel(self, now_s: float) -> Command:
        """The command to apply at time ``now_s`` (runs the failsafe check first)."""
        self._check_failsafe(now_s)
        if not self._armed:
            return Command("hold")
        if self._mode == self._config.offboard_mode:
            return Command("hold") if self._setpoint is None else Command("accel", *self._setpoint)
        if self._mode == mm.MODE_BRAKE:
            return Command("brake")
        return Command("hold")

    def heartbeat(self) -> bytes:
        """HEARTBEAT with the armed and custom-mode flags, the custom mode and the state."""
        base_mode = mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if self._armed:
            base_mode |= mavlink2.MAV_MODE_FLAG_SAFETY_ARMED
        return mm.encode_heartbeat(self._mav, base_mode, self._mode, self._system_status())

    def pending_sensing(self) -> list[int]:
        """Slots (slot_ms) for which a sensing report was requested since the last call."""
        slots, self._pending_sensing = self._pending_sensing, []
        return slots

    def outgoing(self) -> list[bytes]:
        """Queued frames (failsafe STATUSTEXT, requested messages) since the last call."""
        frames, self._outgoing = self._outgoing, []
        return frames

    def handle(self, data: bytes, now_s: float) -> list[bytes]:
        """Process incoming bytes received at ``now_s``; return the immediate replies."""
        self._check_failsafe(now_s)
        replies: list[bytes] = []
        for msg in self._parser.feed(data):
            replies.extend(self._dispatch(msg, now_s))
        return replies

    # --- dispatch ----------------------------------------------------------------------------

    def _count(self, reason: str) -> None:
        """Count one rejection."""
        self._counts[reason] += 1

    def _dispatch(self, msg: mm.Message, now_s: float) -> list[bytes]:
        """Route one good message to its handler."""
        if msg.get_srcSystem() not in self._config.accept_sysids:
            self._count("wrong_sysid")
            return []
        handlers: dict[str, Callable[[mm.Message, float], list[bytes]]] = {
            "COMMAND_LONG": self._on_command_long,
            "SET_POSITION_TARGET_LOCAL_NED": self._on_position_target,
        }
        handler = handlers.get(msg.get_type())
        if handler is None:
            if msg.get_type() != "HEARTBEAT":  # a GCS heartbeat needs no action
                self._count("unhandled_message")
            return []
        if not self._addressed_to_me(msg):
            return []
        return handler(msg, now_s)

    def _addressed_to_me(self, msg: mm.Message) -> bool:
        """True if the message targets this system and component (or broadcasts); counts drops."""
        if msg.target_system not in (mm.BROADCAST_ID, self._system_id):
            self._count("wrong_sysid")
            return False
        if msg.target_component not in (mm.BROADCAST_ID, mm.AUTOPILOT_COMPONENT_ID):
            self._count("wrong_compid")
            return False
        return True

    # --- COMMAND_LONG ------------------------------------------------------------------------

    def _on_command_long(self, msg: mm.Message, now_s: float) -> list[bytes]:
        """Execute a COMMAND_LONG and return its COMMAND_ACK."""
        commands: dict[int, Callable[[mm.Message, float], _ACK]] = {
            mavlink2.MAV_CMD_COMPONENT_ARM_DISARM: self._cmd_arm_disarm,
            mavlink2.MAV_CMD_DO_SET_MODE: self._cmd_set_mode,
            mavlink2.MAV_CMD_REQUEST_MESSAGE: self._cmd_request_message,
        }
        command = commands.get(msg.command)
        if command is None:
            self._count("unsupported_command")
            result, queued = mavlink2.MAV_RESULT_UNSUPPORTED, []
        else:
            result, queued = command(msg, now_s)
        self._outgoing.extend(queued)
        source = (msg.get_srcSystem(), msg.get_srcComponent())
        return [mm.encode_command_ack(self._mav, msg.command, result, *source)]

    def _cmd_arm_disarm(self, msg: mm.Message, now_s: float) -> _ACK:
        """param1 = 1 arm, 0 disarm (param2 = 21196 force is accepted and not needed)."""
        if msg.param1 not in (0.0, 1.0):
            self._count("bad_param")
            return mavlink2.MAV_RESULT_DENIED, []
        arm = msg.param1 == 1.0
        if arm and not self._armed:
            self._timer_start_s = now_s
        if not arm:
            self._clear_setpoint()
        self._armed = arm
        return mavlink2.MAV_RESULT_ACCEPTED, []

    def _cmd_set_mode(self, msg: mm.Message, now_s: float) -> _ACK:
        """param1 must carry MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, param2 a known custom mode."""
        flags = mm.param_to_int(msg.param1)
        if flags is None or not flags & mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            self._count("bad_param")
            return mavlink2.MAV_RESULT_DENIED, []
        mode = mm.param_to_int(msg.param2)
        if mode not in (self._config.offboard_mode, mm.MODE_HOLD, mm.MODE_BRAKE):
            self._count("unknown_mode")
            return mavlink2.MAV_RESULT_DENIED, []
        self._enter_mode(mode, now_s)
        return mavlink2.MAV_RESULT_ACCEPTED, []

    def _cmd_request_message(self, msg: mm.Message, now_s: float) -> _ACK:
        """Sensing request (param1 = 251, param2 = slot_ms) or a one-shot message request."""
        msg_id = mm.param_to_int(msg.param1)
        if msg_id == mm.SENSING_MSG_ID:
            return self._request_sensing(msg.param2)
        if msg_id == mm.HEARTBEAT_MSG_ID:
            return mavlink2.MAV_RESULT_ACCEPTED, [self.heartbeat()]
        if msg_id == mm.LOCAL_POSITION_NED_MSG_ID:
            return self._request_local_position()
        self._count("unsupported_request")
        return mavlink2.MAV_RESULT_UNSUPPORTED, []

    def _request_sensing(self, slot_param: float) -> _ACK:
        """Record a pending sensing report for slot ``slot_param``."""
        slot_ms = mm.param_to_int(slot_param)
        if slot_ms is None:
            self._count("bad_param")
            return mavlink2.MAV_RESULT_DENIED, []
        self._pending_sensing.append(slot_ms)
        return mavlink2.MAV_RESULT_ACCEPTED, []

    def _request_local_position(self) -> _ACK:
        """Queue LOCAL_POSITION_NED, or refuse temporarily before the first state estimate."""
        if self._telemetry is None:
            self._count("not_ready")
            return mavlink2.MAV_RESULT_TEMPORARILY_REJECTED, []
        t = self._telemetry
        frame = mm.encode_local_position(self._mav, t.slot_ms, t.velocity, t.h_v)
        return mavlink2.MAV_RESULT_ACCEPTED, [frame]

    # --- SET_POSITION_TARGET_LOCAL_NED ----------------------------------------------------------

    def _on_position_target(self, msg: mm.Message, now_s: float) -> list[bytes]:
        """Apply an acceleration target, or refuse it with a STATUSTEXT."""
        target = mm.decode_accel_target(msg)
        refusal = self._refusal(target)
        if refusal is not None:
            reason, text = refusal
            self._count(reason)
            return [mm.encode_statustext(self._mav, mavlink2.MAV_SEVERITY_WARNING, text)]
        self._setpoint = (target.ax, target.ay)
        self._setpoint_slot_ms = target.slot_ms
        self._timer_start_s = now_s
        return []

    def _refusal(self, target: mm.AccelTarget) -> tuple[str, str] | None:
        """(counter, STATUSTEXT) explaining why ``target`` is refused, or None to accept it."""
        if target.coordinate_frame != mavlink2.MAV_FRAME_LOCAL_NED:
            return "unsupported_frame", (
                f"unsupported coordinate_frame {target.coordinate_frame}: only MAV_FRAME_LOCAL_NED"
            )
        if not mm.is_accel_only(target.type_mask):
            return "unsupported_type_mask", (
                f"unsupported type_mask 0x{target.type_mask:04X}: "
                "only acceleration targets are supported"
            )
        if not (math.isfinite(target.ax) and math.isfinite(target.ay)):
            return "non_finite", "rejected: non-finite acceleration"
        norm = math.hypot(target.ax, target.ay)
        limit = self._config.accel_limit_mps2
        if norm > limit:
            return "over_limit", (
                f"rejected: acceleration {norm:.2f} m/s^2 exceeds limit {limit:g} m/s^2"
            )
        if not self._armed:
            return "denied_disarmed", "denied: disarmed, acceleration target ignored"
        offboard = self._config.offboard_mode
        if self._mode != offboard:
            return "denied_mode", (
                f"denied: mode {self._mode_name(self._mode)} ({self._mode}), "
                f"needs {self._mode_name(offboard)} ({offboard})"
            )
        return None

    # --- modes and failsafe --------------------------------------------------------------------

    def _mode_name(self, mode: int) -> str:
        """Human-readable mode name for STATUSTEXT."""
        default = "OFFBOARD" if mode == self._config.offboard_mode else "UNKNOWN"
        return mm.MODE_NAMES.get(mode, default)

    def _clear_setpoint(self) -> None:
        """Forget the held acceleration target."""
        self._setpoint = None
        self._setpoint_slot_ms = None

    def _enter_mode(self, mode: int, now_s: float) -> None:
        """Switch mode; entering offboard drops any stale target and starts the setpoint clock."""
        if mode == self._config.offboard_mode and self._mode != mode:
            self._clear_setpoint()
            self._timer_start_s = now_s
        self._mode = mode
        self._in_failsafe = False

    def _check_failsafe(self, now_s: float) -> None:
        """Enter the failsafe once the setpoint stream has been silent for too long."""
        streaming = self._armed and self._mode == self._config.offboard_mode
        if not streaming or self._timer_start_s is None:
            return
        silent_s = now_s - self._timer_start_s
        if silent_s <= self._config.failsafe_timeout_s:
            return
        action = self._config.failsafe_action
        self._clear_setpoint()
        self._mode = _FAILSAFE_MODES[action]
        self._in_failsafe = True
        self._count("failsafe")
        text = f"failsafe: no setpoint for {silent_s:.1f} s, action {action}"
        self._outgoing.append(mm.encode_statustext(self._mav, mavlink2.MAV_SEVERITY_CRITICAL, text))

    def _system_status(self) -> int:
        """MAV_STATE for the heartbeat."""
        if self._in_failsafe:
            return mavlink2.MAV_STATE_CRITICAL
        return mavlink2.MAV_STATE_ACTIVE if self._armed else mavlink2.MAV_STATE_STANDBY
