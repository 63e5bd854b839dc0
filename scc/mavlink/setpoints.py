"""The CC's control: the commanded acceleration u_{j,t} of eq. (11) as
SET_POSITION_TARGET_LOCAL_NED, and how the autopilot reads it back.

Acceleration-only type mask (:data:`~scc.mavlink.ids.ACCEL_ONLY_TYPE_MASK` = 0x0C3F: position,
velocity, yaw, yaw rate ignored), frame MAV_FRAME_LOCAL_NED, afx/afy = u rounded to float32,
afz = 0, ``time_boot_ms`` = slot_ms. The paper's x, y axes are the NED x, y axes unchanged.
"""
from __future__ import annotations

from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from .fields import check_slot_ms, to_float32
from .ids import ACCEL_ONLY_TYPE_MASK, ACCEL_REQUIRED_CLEAR, AUTOPILOT_COMPONENT_ID, Mav, Message

_LOCAL_NED = mavlink2.MAV_FRAME_LOCAL_NED


def send_accel_target(mav: Mav, target_system: int, slot_ms: int, ax: float, ay: float,
                      target_component: int = AUTOPILOT_COMPONENT_ID) -> None:
    """SET_POSITION_TARGET_LOCAL_NED carrying u = (ax, ay) of eq. (11) for slot ``slot_ms``.

    Values are not checked here: the autopilot does.
    """
    mav.set_position_target_local_ned_send(
        check_slot_ms(slot_ms), target_system, target_component, _LOCAL_NED,
        ACCEL_ONLY_TYPE_MASK, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
        to_float32(ax), to_float32(ay), 0.0, 0.0, 0.0)


def is_accel_only(type_mask: int) -> bool:
    """True if ``type_mask`` ignores position, velocity, yaw and yaw rate and uses afx, afy."""
    ignored_ok = (type_mask & ACCEL_ONLY_TYPE_MASK) == ACCEL_ONLY_TYPE_MASK
    return ignored_ok and (type_mask & ACCEL_REQUIRED_CLEAR) == 0


@dataclass(frozen=True)
class AccelTarget:
    """The content of a SET_POSITION_TARGET_LOCAL_NED as the autopilot sees it."""

    source_system: int
    target_system: int
    target_component: int
    slot_ms: int
    coordinate_frame: int
    type_mask: int
    ax: float
    ay: float


def decode_accel_target(msg: Message) -> AccelTarget:
    """Extract an :class:`AccelTarget` from a SET_POSITION_TARGET_LOCAL_NED message."""
    if msg.get_type() != "SET_POSITION_TARGET_LOCAL_NED":
        raise ValueError(f"expected SET_POSITION_TARGET_LOCAL_NED, got {msg.get_type()}")
    return AccelTarget(
        source_system=msg.get_srcSystem(), target_system=msg.target_system,
        target_component=msg.target_component, slot_ms=msg.time_boot_ms,
        coordinate_frame=msg.coordinate_frame, type_mask=msg.type_mask, ax=msg.afx, ay=msg.afy)
