"""The numbers of the wire that are not flavour specific: who is who (system and component
ids), which message carries what (message ids), type masks and flags, ArduCopter's custom modes
that the CC sends, and the limits of the fields.

"A" is UAV_A j (system id j), "CC" the control centre (system 255). Each vehicle runs two
components with system id j: the autopilot (:data:`AUTOPILOT_COMPONENT_ID` = 1) and the ranging
payload (:data:`SENSING_COMPONENT_ID` = 158, MAV_COMP_ID_PERIPHERAL); the component id is what
tells a sensing report's LOCAL_POSITION_NED from a telemetry one. The CC is component 190
(MAV_COMP_ID_MISSIONPLANNER). Every flavour's modes are in :mod:`scc.flavours`.
"""
from __future__ import annotations

from typing import Mapping

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

Mav = mavlink2.MAVLink
Message = mavlink2.MAVLink_message

# --- addressing --------------------------------------------------------------------------
CC_SYSTEM_ID = 255
CC_COMPONENT_ID = mavlink2.MAV_COMP_ID_MISSIONPLANNER  # 190
AUTOPILOT_COMPONENT_ID = mavlink2.MAV_COMP_ID_AUTOPILOT1  # 1
SENSING_COMPONENT_ID = mavlink2.MAV_COMP_ID_PERIPHERAL  # 158
BROADCAST_ID = 0
OTHER_GCS_COMPONENT_ID = 230
"""A second ground station on a vehicle's link (a scenario's ``gcs_mode`` event): MAVProxy's
default ``--source-component``; its system id is the CC's, 255, as MAVProxy's default is."""

# --- custom modes (ArduCopter numbering) ---------------------------------------------------
MODE_HOLD = mavlink2.COPTER_MODE_ALT_HOLD  # 2
MODE_OFFBOARD = mavlink2.COPTER_MODE_GUIDED  # 4
MODE_BRAKE = mavlink2.COPTER_MODE_BRAKE  # 17
MODE_NAMES: Mapping[int, str] = {MODE_HOLD: "ALT_HOLD", MODE_OFFBOARD: "GUIDED", MODE_BRAKE: "BRAKE"}

# --- message ids ----------------------------------------------------------------------------
SENSING_MSG_ID = mavlink2.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT  # 251
HEARTBEAT_MSG_ID = mavlink2.MAVLINK_MSG_ID_HEARTBEAT  # 0
LOCAL_POSITION_NED_MSG_ID = mavlink2.MAVLINK_MSG_ID_LOCAL_POSITION_NED  # 32

# --- bit masks ------------------------------------------------------------------------------
#: POSITION_TARGET_TYPEMASK bits that must be set (ignored) for an acceleration-only target.
ACCEL_ONLY_TYPE_MASK = (
    mavlink2.POSITION_TARGET_TYPEMASK_X_IGNORE
    | mavlink2.POSITION_TARGET_TYPEMASK_Y_IGNORE
    | mavlink2.POSITION_TARGET_TYPEMASK_Z_IGNORE
    | mavlink2.POSITION_TARGET_TYPEMASK_VX_IGNORE
    | mavlink2.POSITION_TARGET_TYPEMASK_VY_IGNORE
    | mavlink2.POSITION_TARGET_TYPEMASK_VZ_IGNORE
    | mavlink2.POSITION_TARGET_TYPEMASK_YAW_IGNORE
    | mavlink2.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE
)  # 0x0C3F
#: Bits that must be clear in an acceleration target: afx/afy used, and "force" not set.
ACCEL_REQUIRED_CLEAR = (
    mavlink2.POSITION_TARGET_TYPEMASK_AX_IGNORE
    | mavlink2.POSITION_TARGET_TYPEMASK_AY_IGNORE
    | mavlink2.POSITION_TARGET_TYPEMASK_FORCE_SET
)
#: HIGHRES_IMU.fields_updated for the sensing report: xacc | yacc | zacc.
IMU_ACCEL_FIELDS = (
    mavlink2.HIGHRES_IMU_UPDATED_XACC
    | mavlink2.HIGHRES_IMU_UPDATED_YACC
    | mavlink2.HIGHRES_IMU_UPDATED_ZACC
)
IMU_XY_FIELDS = mavlink2.HIGHRES_IMU_UPDATED_XACC | mavlink2.HIGHRES_IMU_UPDATED_YACC

# --- limits ----------------------------------------------------------------------------------
FLOAT32_EXACT_INT_MAX = 2**24
UINT32_MAX = 2**32 - 1
