"""Command handling: COMMAND_LONG / COMMAND_INT (and the older SET_MODE message) dispatched to
the mode machine or the message scheduler, every one answered with a COMMAND_ACK to its sender
and then the frames it produces, all sent into the autopilot's outbox
(https://mavlink.io/en/services/command.html)."""
from __future__ import annotations

from collections.abc import Callable

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from scc.mavlink.commands import send_command_ack
from scc.mavlink.ids import Message

from .component import Component, Result
from .messaging import MessageScheduler
from .modes import ModeMachine, Refusal

M = mavlink2
FORCE_MAGIC = 21196                      # ARM_DISARM param2: force (MAVLink spec)


class CommandParams:
    """COMMAND_LONG and COMMAND_INT seen alike: param1..7 (COMMAND_INT x, y, z as 5, 6, 7)."""

    __slots__ = ("command", "param1", "param2", "param3", "param4", "param5", "param6", "param7")

    def __init__(self, msg: Message) -> None:
        self.command = msg.command
        self.param1, self.param2, self.param3, self.param4 = msg.param1, msg.param2, msg.param3, msg.param4
        if msg.get_type() == "COMMAND_INT":
            self.param5, self.param6, self.param7 = float(msg.x), float(msg.y), float(msg.z)
        else:
            self.param5, self.param6, self.param7 = msg.param5, msg.param6, msg.param7


class CommandHandler:
    """The autopilot's commands, by MAV_CMD."""

    def __init__(self, core: Component, modes: ModeMachine, messages: MessageScheduler) -> None:
        self.core, self.modes = core, modes
        f = core.flavour
        self._commands: dict[int, Callable[[CommandParams, float, float], Result]] = {
            M.MAV_CMD_COMPONENT_ARM_DISARM: self._arm_disarm,
            M.MAV_CMD_DO_SET_MODE: self._set_mode,
            M.MAV_CMD_NAV_TAKEOFF: lambda m, n, w: self._answer(self.modes.takeoff(m.param7, n), w),
            # LAND and RTL say why they are refused on the flight clock, as they always did
            M.MAV_CMD_NAV_LAND: lambda m, n, w: self._answer(self.modes.change_mode(f.land_mode, n), n),
            M.MAV_CMD_NAV_RETURN_TO_LAUNCH:
                lambda m, n, w: self._answer(self.modes.change_mode(f.rtl_mode, n), n),
            M.MAV_CMD_REQUEST_MESSAGE: messages.cmd_request_message,
            M.MAV_CMD_SET_MESSAGE_INTERVAL: messages.cmd_set_message_interval,
            M.MAV_CMD_GET_MESSAGE_INTERVAL: messages.cmd_get_message_interval,
            M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: messages.request(M.MAVLINK_MSG_ID_AUTOPILOT_VERSION),
            M.MAV_CMD_GET_HOME_POSITION: messages.request(M.MAVLINK_MSG_ID_HOME_POSITION),
        }

    def on_command(self, msg: Message, now: float, wall: float) -> None:
        """COMMAND_LONG / COMMAND_INT -> COMMAND_ACK (+ frames), for every command."""
        command = self._commands.get(msg.command)
        if command is None:
            self.core.count("unsupported_command")
            result, then = M.MAV_RESULT_UNSUPPORTED, None
        else:
            result, then = command(CommandParams(msg), now, wall)
        self._ack(msg.command, result, then, msg)

    def on_set_mode(self, msg: Message, now: float, wall: float) -> None:
        """SET_MODE (deprecated, MAVProxy and QGC still send it) -> COMMAND_ACK."""
        f, name = self.core.flavour, None
        if msg.base_mode & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            name = f.name_of_custom_mode(msg.custom_mode)
        if name is None:
            self.core.count("unknown_mode")
            result, then = f.mode_refused, None
        else:
            result, then = self._answer(self.modes.change_mode(name, now), wall)
        self._ack(f.set_mode_ack_command, result, then, msg)

    def _ack(self, command: int, result: int, then: Callable[[], None] | None,
             msg: Message) -> None:
        """COMMAND_ACK to the sender, then the frames the command produces."""
        send_command_ack(self.core.mav, command, result, msg.get_srcSystem(), msg.get_srcComponent())
        if then is not None:
            then()

    def _answer(self, refusal: Refusal | None, wall: float) -> Result:
        """ACCEPTED, or the refusal counted, its result and its STATUSTEXT after the ACK."""
        if refusal is None:
            return M.MAV_RESULT_ACCEPTED, None
        core = self.core
        core.count(refusal.reason)
        if refusal.text is None:
            return refusal.result, None
        return refusal.result, lambda: core.text(M.MAV_SEVERITY_WARNING, refusal.text,
                                                 refusal.reason, wall)

    def _arm_disarm(self, msg: CommandParams, now: float, wall: float) -> Result:
        """param1 1 arm / 0 disarm; param2 21196 forces (disarm in flight)."""
        if msg.param1 not in (0.0, 1.0):
            self.core.count("bad_param")
            return M.MAV_RESULT_DENIED, None
        forced = msg.param2 == FORCE_MAGIC
        if msg.param1 == 1.0:
            return self._answer(self.modes.arm(forced, now), wall)
        return self._answer(self.modes.disarm(forced, now), wall)

    def _set_mode(self, msg: CommandParams, now: float, wall: float) -> Result:
        """MAV_CMD_DO_SET_MODE: the flavour decodes the params into a mode."""
        name = self.core.flavour.name_of_command(msg.param1, msg.param2, msg.param3)
        if name is None:
            self.core.count("unknown_mode")
            return self.core.flavour.mode_refused, None
        return self._answer(self.modes.change_mode(name, now), wall)
