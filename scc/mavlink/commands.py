"""COMMAND_LONG as the CC sends it (arm, mode change, one-shot request, the sensing request
phi_{j,t} = 1) and COMMAND_ACK as the vehicle answers.

Every param is a float32 (7 of them, missing ones 0, confirmation 0). A sensing request is
MAV_CMD_REQUEST_MESSAGE with param1 = 251 (NAMED_VALUE_FLOAT, the range message of the report)
and param2 = slot_ms: MAVLink leaves param2 of REQUEST_MESSAGE to the requested message; here it
is the slot the report must be stamped with, exact as float32 up to 2^24 ms (4.66 h).
"""
from __future__ import annotations

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from .fields import check_int_range, param_to_int
from .ids import (AUTOPILOT_COMPONENT_ID, FLOAT32_EXACT_INT_MAX, SENSING_MSG_ID, Mav, Message)


def send_command_long(mav: Mav, target: int, target_component: int, command: int,
                      *params: float) -> None:
    """COMMAND_LONG with up to 7 params (missing ones are 0), confirmation 0."""
    values = list(params) + [0.0] * (7 - len(params))
    mav.command_long_send(target, target_component, command, 0, *values)


def send_arm(mav: Mav, target: int, arm: bool,
             target_component: int = AUTOPILOT_COMPONENT_ID) -> None:
    """MAV_CMD_COMPONENT_ARM_DISARM, param1 = 1 (arm) or 0 (disarm)."""
    send_command_long(mav, target, target_component, mavlink2.MAV_CMD_COMPONENT_ARM_DISARM,
                      1.0 if arm else 0.0)


def send_set_mode(mav: Mav, target: int, custom_mode: int,
                  target_component: int = AUTOPILOT_COMPONENT_ID) -> None:
    """MAV_CMD_DO_SET_MODE, param1 = CUSTOM_MODE_ENABLED, param2 = ``custom_mode``."""
    check_int_range("custom_mode", custom_mode, 0, FLOAT32_EXACT_INT_MAX)
    send_command_long(mav, target, target_component, mavlink2.MAV_CMD_DO_SET_MODE,
                      float(mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED), float(custom_mode))


def send_mode_command(mav: Mav, target: int, base_mode: int, main: int, sub: int = 0,
                      target_component: int = AUTOPILOT_COMPONENT_ID) -> None:
    """MAV_CMD_DO_SET_MODE with the three params of a flavour's mode
    (``scc.flavours.Flavour.command(name)``: ArduPilot param2 = mode number, PX4
    param2/param3 = main/sub mode)."""
    send_command_long(mav, target, target_component, mavlink2.MAV_CMD_DO_SET_MODE,
                      float(base_mode), float(main), float(sub))


def send_request_message(mav: Mav, target: int, msg_id: int,
                         target_component: int = AUTOPILOT_COMPONENT_ID) -> None:
    """MAV_CMD_REQUEST_MESSAGE, param1 = ``msg_id`` (a one-shot request)."""
    check_int_range("msg_id", msg_id, 0, FLOAT32_EXACT_INT_MAX)
    send_command_long(mav, target, target_component, mavlink2.MAV_CMD_REQUEST_MESSAGE,
                      float(msg_id))


def send_request_sensing(mav: Mav, target: int, slot_ms: int,
                         target_component: int = AUTOPILOT_COMPONENT_ID) -> None:
    """The CC's sensing request for slot ``slot_ms``: REQUEST_MESSAGE(251, slot_ms)."""
    check_int_range("slot_ms", slot_ms, 0, FLOAT32_EXACT_INT_MAX)
    send_command_long(mav, target, target_component, mavlink2.MAV_CMD_REQUEST_MESSAGE,
                      float(SENSING_MSG_ID), float(slot_ms))


def decode_sensing_request(msg: Message) -> int | None:
    """The requested slot_ms if ``msg`` is a well-formed sensing request, else None."""
    if msg.get_type() != "COMMAND_LONG" or msg.command != mavlink2.MAV_CMD_REQUEST_MESSAGE:
        return None
    if param_to_int(msg.param1) != SENSING_MSG_ID:
        return None
    return param_to_int(msg.param2)


def send_command_ack(mav: Mav, command: int, result: int, target_system: int,
                     target_component: int) -> None:
    """COMMAND_ACK for ``command`` with ``result`` (a MAV_RESULT), addressed to the requester."""
    mav.command_ack_send(command, result, 0, 0, target_system, target_component)
