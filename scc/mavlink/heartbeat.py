"""HEARTBEAT: a vehicle's (a quadrotor with its flavour's MAV_AUTOPILOT, base and custom mode)
and a ground station's (the CC's own, MAV_TYPE_GCS)."""
from __future__ import annotations

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from .ids import Mav


def send_heartbeat(mav: Mav, base_mode: int, custom_mode: int, system_status: int,
                   autopilot: int = mavlink2.MAV_AUTOPILOT_GENERIC) -> None:
    """HEARTBEAT of a quadrotor with the given MAV_AUTOPILOT (ArduPilot 3, PX4 12)."""
    mav.heartbeat_send(mavlink2.MAV_TYPE_QUADROTOR, autopilot, base_mode, custom_mode,
                       system_status)


def send_gcs_heartbeat(mav: Mav) -> None:
    """A ground station's HEARTBEAT (MAV_TYPE_GCS, no autopilot, active), as the CC sends it."""
    mav.heartbeat_send(mavlink2.MAV_TYPE_GCS, mavlink2.MAV_AUTOPILOT_INVALID, 0, 0,
                       mavlink2.MAV_STATE_ACTIVE)
