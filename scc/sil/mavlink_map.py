"""Which MAVLink 2 message carries which quantity of the paper, and the codecs for them.

This module is the single place that fixes the wire format between the vehicles
(UAV_A, ``uav_sim``) and the control centre (CC, ``cc``). It is transport-agnostic:
every encoder returns ``bytes`` (one or several concatenated MAVLink 2 frames) and
:class:`FrameParser` turns ``bytes`` back into pymavlink message objects. Every frame
is built and parsed by pymavlink (``pymavlink.dialects.v20.ardupilotmega``, which
contains ``common``).

Mapping (also in ``docs/mavlink.md``; keep both in sync)
--------------------------------------------------------

"A" is UAV_A j (system id j), "CC" the control centre (system 255). Every slot stamp is
``slot_ms`` = slot index * slot length in ms.

==========================  =====================================  =====  ========  =========
paper quantity (eq.)        message (id): field(s)                 unit   type      direction
==========================  =====================================  =====  ========  =========
commanded accel. u (11)     SET_POSITION_TARGET_LOCAL_NED (84):    m/s^2  float32   CC -> A
                            afx, afy; afz = 0 [1]
range d^i (2), i in triple  NAMED_VALUE_FLOAT (251): value,        m      float32   A -> CC,
                            name ``RNG_B{i}`` [2]                                   link k
velocity v (8)              LOCAL_POSITION_NED (32): vx, vy [3]    m/s    float32   A -> CC,
                                                                                    link 0
acceleration a (8)          HIGHRES_IMU (105): xacc, yacc [4]      m/s^2  float32   A -> CC,
                                                                                    link 0
arming                      COMMAND_LONG (76) cmd 400              -      float32   CC -> A
                            COMPONENT_ARM_DISARM: param1 = 1 / 0;
                            answer COMMAND_ACK (77): result        -      uint8     A -> CC
flight mode                 COMMAND_LONG cmd 176 DO_SET_MODE:      -      float32   CC -> A
                            param1 = 1, param2 = custom mode [5];
                            HEARTBEAT (0): custom_mode, base_mode  -      uint32    A -> CC
sensing request phi = 1     COMMAND_LONG cmd 512 REQUEST_MESSAGE:  ms     float32   CC -> A
                            param1 = 251, param2 = slot_ms [6]
failsafe notices, denials   STATUSTEXT (253): severity, text [7]   -      char[50]  A -> CC
channel state |h_i|^2       not MAVLink: Zenoh JSON                1      JSON      link em.
                            ``scc/link/csi`` ``gain``                               -> CC
==========================  =====================================  =====  ========  =========

[1] coordinate_frame MAV_FRAME_LOCAL_NED, type_mask 0x0C3F (:data:`ACCEL_ONLY_TYPE_MASK`:
    position, velocity, yaw, yaw rate ignored), time_boot_ms = slot_ms. Key ``scc/cc/tx``
    (vehicle j's entry).
[2] one frame per beacon link k = 0..2 of the triple N_B^{A_j}, time_boot_ms = slot_ms,
    sent by the ranging payload component; part k of key ``scc/uav/j/sense``.
[3] x = y = NaN, z = -h_v, vz = 0, time_boot_ms = slot_ms; in the blob of link 0. The
    autopilot (component 1) sends the same message as telemetry on ``scc/uav/j/tx``.
[4] zacc = 0, fields_updated = 0x7 (xacc | yacc | zacc), time_usec = slot_ms * 1000,
    other fields 0; in the blob of link 0.
[5] param1 = MAV_MODE_FLAG_CUSTOM_MODE_ENABLED; modes below.
[6] param1 = NAMED_VALUE_FLOAT's id, param2 = the slot the report must be stamped with
    (MAVLink leaves param2 to the requested message); exact as float32 up to 2^24 ms.
[7] severity WARNING for refused commands, CRITICAL for the failsafe; texts longer than
    50 characters are sent as MAVLink 2 chunks (id, chunk_seq).

Why NAMED_VALUE_FLOAT and not DISTANCE_SENSOR
    DISTANCE_SENSOR.current_distance is a ``uint16_t`` in centimetres: at most
    65535 cm = 655.35 m, with 1 cm resolution. The UAV_A-UAV_B ranges of the paper are
    1-3 km (UAV_B on a 2 km circle), so they do not fit. NAMED_VALUE_FLOAT carries a
    ``float32`` in metres: the resolution at 1.5 km is 2^-13 m ~ 0.12 mm, far below
    sigma_d = 1 m.

float32
    Every real number on the wire is a MAVLink ``float`` (IEEE float32, including the
    COMMAND_LONG params). Values are therefore rounded to float32 once, when packed;
    :func:`to_float32` gives the same rounding, and the batch engine rounds identically
    so SIL and batch see the same numbers. Integers carried in a float32 param (slot_ms,
    custom modes) are exact only up to 2^24; :func:`encode_request_sensing` refuses larger
    slots (2^24 ms = 4.66 h of simulated time).

Position is NaN in the sensing report
    The ranging payload cannot locate the UAV_A (paper Sec. II-B); the CC estimates Delta q
    from the three ranges. The report's LOCAL_POSITION_NED therefore carries x = y = NaN and
    only the altitude z = -h_v (NED, down positive). The autopilot's own LOCAL_POSITION_NED
    (component 1, uav_sim.telemetry) carries its position estimate; the CC never reads it.

Frames and axes
    The paper's x, y axes are used as the NED x, y axes unchanged (no rotation); vehicles
    are assumed level with yaw 0, so HIGHRES_IMU x/y (body frame) coincide with the local
    axes. The reported acceleration is the kinematic horizontal acceleration with gravity
    removed (zacc = 0), which is what eq. (8) measures.

Components
    Each vehicle runs two MAVLink components with system id j: the autopilot
    (:data:`AUTOPILOT_COMPONENT_ID` = 1) sends HEARTBEAT, COMMAND_ACK, STATUSTEXT and
    telemetry; the ranging payload (:data:`SENSING_COMPONENT_ID` = 158,
    MAV_COMP_ID_PERIPHERAL) sends the sensing report. The component id is what lets the CC
    tell a sensing report's LOCAL_POSITION_NED from a telemetry one. The CC is system 255,
    component 190 (MAV_COMP_ID_MISSIONPLANNER).

Custom modes
    :data:`MODE_OFFBOARD` = 4 is ArduCopter's GUIDED, what today's CC sends with
    :func:`encode_set_mode`; every flavour's modes (numbers, base-mode flags, PX4 main/sub
    modes) are in :mod:`scc.sil.flavours`, and :func:`encode_mode_command` sends any of them.

Sequence numbers
    :func:`pack` advances ``mav.seq`` after each frame exactly like ``MAVLink.send`` does,
    so receivers can detect lost frames; pymavlink's ``pack`` alone would stamp every
    frame with the same sequence number.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal, Mapping, Sequence

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

Mav = mavlink2.MAVLink
Message = mavlink2.MAVLink_message

# --- addressing --------------------------------------------------------------------------

CC_SYSTEM_ID = 255
CC_COMPONENT_ID = mavlink2.MAV_COMP_ID_MISSIONPLANNER  # 190
AUTOPILOT_COMPONENT_ID = mavlink2.MAV_COMP_ID_AUTOPILOT1  # 1
SENSING_COMPONENT_ID = mavlink2.MAV_COMP_ID_PERIPHERAL  # 158
BROADCAST_ID = 0

# --- custom modes (ArduCopter numbering) ---------------------------------------------------

MODE_HOLD = mavlink2.COPTER_MODE_ALT_HOLD  # 2
MODE_OFFBOARD = mavlink2.COPTER_MODE_GUIDED  # 4
MODE_BRAKE = mavlink2.COPTER_MODE_BRAKE  # 17
MODE_NAMES: Mapping[int, str] = {
    MODE_HOLD: "ALT_HOLD",
    MODE_OFFBOARD: "GUIDED",
    MODE_BRAKE: "BRAKE",
}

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
_IMU_XY_FIELDS = mavlink2.HIGHRES_IMU_UPDATED_XACC | mavlink2.HIGHRES_IMU_UPDATED_YACC

# --- limits ----------------------------------------------------------------------------------

FLOAT32_EXACT_INT_MAX = 2**24
STATUSTEXT_CHUNK_LEN = 50
RANGE_NAME_PREFIX = "RNG_B"
_NAME_LEN = 10
_UINT32_MAX = 2**32 - 1
BEACONS_PER_UAV = 3
REPORT_LINK_ID_BASE = 1
"""Signing link id of beacon link k's report parts: REPORT_LINK_ID_BASE + k (0 is the payload's own)."""

# --- pymavlink object ----------------------------------------------------------------------


class _NullFile:
    """File-like sink for pymavlink: frames are taken from ``pack()``, never written."""

    def write(self, data: bytes) -> None:
        """Discard ``data``."""

    def close(self) -> None:
        """Nothing to close."""


def make_mav(system_id: int, component_id: int) -> Mav:
    """A MAVLink 2 packer/parser for ``(system_id, component_id)`` with robust parsing on."""
    _check_int_range("system_id", system_id, 1, 255)
    _check_int_range("component_id", component_id, 0, 255)
    mav = mavlink2.MAVLink(_NullFile(), srcSystem=system_id, srcComponent=component_id)
    mav.robust_parsing = True
    return mav


def pack(mav: Mav, msg: Message) -> bytes:
    """Pack ``msg`` as one MAVLink 2 frame and advance the sequence number like ``send``."""
    frame = msg.pack(mav, force_mavlink1=False)
    mav.seq = (mav.seq + 1) % 256
    mav.total_packets_sent += 1
    mav.total_bytes_sent += len(frame)
    return frame


def to_float32(value: float) -> float:
    """``value`` rounded to float32, as it will read after a MAVLink round trip.

    Magnitudes beyond float32's range become +-inf (struct packing would raise instead);
    every encoder rounds its real-valued fields through this function.
    """
    with np.errstate(over="ignore"):
        return float(np.float32(value))


# --- validation helpers --------------------------------------------------------------------


def _check_int_range(name: str, value: int, low: int, high: int) -> None:
    """Raise ``ValueError`` unless ``value`` is an int in ``[low, high]``."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise ValueError(f"{name} must be an integer, got {value!r}")
    if not low <= int(value) <= high:
        raise ValueError(f"{name} must be in [{low}, {high}], got {value}")


def _check_slot_ms(slot_ms: int) -> int:
    """Validate a slot stamp for a uint32 time_boot_ms field."""
    _check_int_range("slot_ms", slot_ms, 0, _UINT32_MAX)
    return int(slot_ms)


def _pair(name: str, values: Sequence[float]) -> tuple[float, float]:
    """Validate a 2-vector (x, y) and round it to float32."""
    if len(values) != 2:
        raise ValueError(f"{name} must have 2 components (x, y), got {len(values)}")
    return to_float32(values[0]), to_float32(values[1])


def param_to_int(value: float) -> int | None:
    """A COMMAND_LONG float param as a non-negative integer, or None if it is not one."""
    if not math.isfinite(value) or value < 0 or value != math.floor(value):
        return None
    return int(value)


# --- CC -> vehicle: control --------------------------------------------------------------------


def encode_accel_target(
    mav: Mav,
    target_system: int,
    slot_ms: int,
    ax: float,
    ay: float,
    target_component: int = AUTOPILOT_COMPONENT_ID,
) -> bytes:
    """SET_POSITION_TARGET_LOCAL_NED carrying the commanded acceleration u = (ax, ay) of eq. (11).

    Acceleration-only type mask (:data:`ACCEL_ONLY_TYPE_MASK`), frame MAV_FRAME_LOCAL_NED,
    afz = 0, ``time_boot_ms = slot_ms``. Values are not checked here: the autopilot does.
    """
    msg = mav.set_position_target_local_ned_encode(
        _check_slot_ms(slot_ms),
        target_system,
        target_component,
        mavlink2.MAV_FRAME_LOCAL_NED,
        ACCEL_ONLY_TYPE_MASK,
        0.0, 0.0, 0.0,
        0.0, 0.0, 0.0,
        to_float32(ax), to_float32(ay), 0.0,
        0.0, 0.0,
    )
    return pack(mav, msg)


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
        source_system=msg.get_srcSystem(),
        target_system=msg.target_system,
        target_component=msg.target_component,
        slot_ms=msg.time_boot_ms,
        coordinate_frame=msg.coordinate_frame,
        type_mask=msg.type_mask,
        ax=msg.afx,
        ay=msg.afy,
    )


# --- CC -> vehicle: commands -------------------------------------------------------------------


def _command_long(
    mav: Mav, target: int, target_component: int, command: int, *params: float
) -> bytes:
    """COMMAND_LONG with up to 7 params (missing ones are 0), confirmation 0."""
    values = list(params) + [0.0] * (7 - len(params))
    msg = mav.command_long_encode(target, target_component, command, 0, *values)
    return pack(mav, msg)


def encode_arm(
    mav: Mav, target: int, arm: bool, target_component: int = AUTOPILOT_COMPONENT_ID
) -> bytes:
    """COMMAND_LONG MAV_CMD_COMPONENT_ARM_DISARM, param1 = 1 (arm) or 0 (disarm)."""
    command = mavlink2.MAV_CMD_COMPONENT_ARM_DISARM
    return _command_long(mav, target, target_component, command, 1.0 if arm else 0.0)


def encode_set_mode(
    mav: Mav, target: int, custom_mode: int, target_component: int = AUTOPILOT_COMPONENT_ID
) -> bytes:
    """COMMAND_LONG MAV_CMD_DO_SET_MODE, param1 = CUSTOM_MODE_ENABLED, param2 = custom mode."""
    _check_int_range("custom_mode", custom_mode, 0, FLOAT32_EXACT_INT_MAX)
    return _command_long(
        mav,
        target,
        target_component,
        mavlink2.MAV_CMD_DO_SET_MODE,
        float(mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED),
        float(custom_mode),
    )


def encode_request_message(
    mav: Mav, target: int, msg_id: int, target_component: int = AUTOPILOT_COMPONENT_ID
) -> bytes:
    """COMMAND_LONG MAV_CMD_REQUEST_MESSAGE, param1 = ``msg_id`` (a one-shot request)."""
    _check_int_range("msg_id", msg_id, 0, FLOAT32_EXACT_INT_MAX)
    command = mavlink2.MAV_CMD_REQUEST_MESSAGE
    return _command_long(mav, target, target_component, command, float(msg_id))


def encode_request_sensing(
    mav: Mav, target: int, slot_ms: int, target_component: int = AUTOPILOT_COMPONENT_ID
) -> bytes:
    """The CC's sensing request for slot ``slot_ms`` (phi_{j,t} = 1).

    COMMAND_LONG MAV_CMD_REQUEST_MESSAGE with param1 = 251 (NAMED_VALUE_FLOAT, the range
    message of the report) and param2 = ``slot_ms``. MAVLink leaves param2 of
    REQUEST_MESSAGE to be defined by the requested message; here it is the slot the report
    must be stamped with. As a float32 it is exact only up to 2^24 ms, hence the check.
    """
    _check_int_range("slot_ms", slot_ms, 0, FLOAT32_EXACT_INT_MAX)
    command = mavlink2.MAV_CMD_REQUEST_MESSAGE
    return _command_long(
        mav, target, target_component, command, float(SENSING_MSG_ID), float(slot_ms)
    )


def decode_sensing_request(msg: Message) -> int | None:
    """The requested slot_ms if ``msg`` is a well-formed sensing request, else None."""
    if msg.get_type() != "COMMAND_LONG" or msg.command != mavlink2.MAV_CMD_REQUEST_MESSAGE:
        return None
    if param_to_int(msg.param1) != SENSING_MSG_ID:
        return None
    return param_to_int(msg.param2)


# --- vehicle -> CC: telemetry --------------------------------------------------------------------


def encode_local_position(mav: Mav, slot_ms: int, velocity: Sequence[float], h_v: float) -> bytes:
    """LOCAL_POSITION_NED with x = y = NaN (unknown to the UAV), z = -h_v, (vx, vy), vz = 0."""
    vx, vy = _pair("velocity", velocity)
    time_boot_ms = _check_slot_ms(slot_ms)
    z = to_float32(-h_v)
    msg = mav.local_position_ned_encode(time_boot_ms, math.nan, math.nan, z, vx, vy, 0.0)
    return pack(mav, msg)


def encode_heartbeat(mav: Mav, base_mode: int, custom_mode: int, system_status: int,
                     autopilot: int = mavlink2.MAV_AUTOPILOT_GENERIC) -> bytes:
    """HEARTBEAT of a quadrotor with the given MAV_AUTOPILOT (ArduPilot 3, PX4 12)."""
    msg = mav.heartbeat_encode(
        mavlink2.MAV_TYPE_QUADROTOR,
        autopilot,
        base_mode,
        custom_mode,
        system_status,
    )
    return pack(mav, msg)


def encode_command_ack(
    mav: Mav, command: int, result: int, target_system: int, target_component: int
) -> bytes:
    """COMMAND_ACK for ``command`` with ``result`` (a MAV_RESULT), addressed to the requester."""
    msg = mav.command_ack_encode(command, result, 0, 0, target_system, target_component)
    return pack(mav, msg)


def _statustext_chunks(text: str) -> list[bytes]:
    """Split ASCII ``text`` into <= 50-byte chunks; the last one is shorter (NUL-terminated)."""
    try:
        raw = text.encode("ascii")
    except UnicodeEncodeError as exc:
        raise ValueError(f"STATUSTEXT must be ASCII (pymavlink decodes ASCII): {text!r}") from exc
    if len(raw) <= STATUSTEXT_CHUNK_LEN:
        return [raw]
    chunks = [raw[i : i + STATUSTEXT_CHUNK_LEN] for i in range(0, len(raw), STATUSTEXT_CHUNK_LEN)]
    if len(chunks[-1]) == STATUSTEXT_CHUNK_LEN:
        chunks.append(b"")  # an empty final chunk marks the end
    return chunks


def encode_statustext(mav: Mav, severity: int, text: str) -> bytes:
    """STATUSTEXT; texts longer than 50 characters are sent as MAVLink 2 chunks.

    A single chunk has id 0. A chunked text uses id = (sequence number of its first frame)
    + 1 (unique over the sender's last 256 frames) and chunk_seq 0, 1, ...; the last chunk
    is shorter than 50 bytes (NUL-padded), as the MAVLink spec requires.
    """
    chunks = _statustext_chunks(text)
    if len(chunks) > 256:
        raise ValueError(f"STATUSTEXT too long: {len(text)} characters")
    text_id = 0 if len(chunks) == 1 else mav.seq + 1
    frames = [
        pack(mav, mav.statustext_encode(severity, chunk, text_id, seq))
        for seq, chunk in enumerate(chunks)
    ]
    return b"".join(frames)


@dataclass(frozen=True)
class StatusText:
    """A complete (re-assembled) status text."""

    system_id: int
    severity: int
    text: str


class StatusTextAssembler:
    """Re-assembles chunked STATUSTEXT messages (MAVLink 2 ``id`` / ``chunk_seq``)."""

    def __init__(self) -> None:
        self._pending: dict[tuple[int, int, int], dict[int, str]] = {}

    def accept(self, msg: Message) -> StatusText | None:
        """Feed one decoded message; returns the text once complete, None otherwise."""
        if msg.get_type() != "STATUSTEXT":
            return None
        sysid = msg.get_srcSystem()
        if msg.id == 0:
            return StatusText(sysid, msg.severity, msg.text)
        key = (sysid, msg.get_srcComponent(), msg.id)
        parts = self._pending.setdefault(key, {})
        parts[msg.chunk_seq] = msg.text
        if len(msg.text) == STATUSTEXT_CHUNK_LEN or len(parts) != msg.chunk_seq + 1:
            return None
        del self._pending[key]
        return StatusText(sysid, msg.severity, "".join(parts[i] for i in range(len(parts))))


# --- vehicle -> CC: sensing report --------------------------------------------------------------


def range_name(beacon_id: int) -> str:
    """NAMED_VALUE_FLOAT name of the range to UAV_B ``beacon_id`` (1-based): ``RNG_B{id}``."""
    _check_int_range("beacon_id", beacon_id, 1, 10 ** (_NAME_LEN - len(RANGE_NAME_PREFIX)) - 1)
    return f"{RANGE_NAME_PREFIX}{beacon_id}"


def parse_range_name(name: str) -> int | None:
    """The beacon id of a ``RNG_B{id}`` name, or None if ``name`` is not a range name."""
    if not name.startswith(RANGE_NAME_PREFIX):
        return None
    digits = name[len(RANGE_NAME_PREFIX) :]
    if not digits.isdigit() or digits.startswith("0"):
        return None
    return int(digits)


def encode_range(mav: Mav, slot_ms: int, beacon_id: int, range_m: float) -> bytes:
    """NAMED_VALUE_FLOAT ``RNG_B{beacon_id}`` = measured range in metres (eq. 2)."""
    name = range_name(beacon_id).encode("ascii")
    value = to_float32(range_m)
    return pack(mav, mav.named_value_float_encode(_check_slot_ms(slot_ms), name, value))


def encode_imu_acceleration(mav: Mav, slot_ms: int, acceleration: Sequence[float]) -> bytes:
    """HIGHRES_IMU with the measured acceleration (eq. 8): xacc, yacc, zacc = 0, rest 0."""
    ax, ay = _pair("acceleration", acceleration)
    time_usec = _check_slot_ms(slot_ms) * 1000
    msg = mav.highres_imu_encode(
        time_usec, ax, ay, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, IMU_ACCEL_FIELDS
    )
    return pack(mav, msg)


def _check_report_shape(beacon_ids: Sequence[int], ranges: Sequence[float]) -> None:
    """A report has three distinct beacons and one range per beacon."""
    if len(beacon_ids) != BEACONS_PER_UAV or len(ranges) != BEACONS_PER_UAV:
        raise ValueError(
            f"a sensing report has {BEACONS_PER_UAV} beacons and ranges, "
            f"got {len(beacon_ids)} and {len(ranges)}"
        )
    if len(set(beacon_ids)) != BEACONS_PER_UAV:
        raise ValueError(f"beacon ids must be distinct, got {list(beacon_ids)}")


def encode_sensing_report(
    mav: Mav,
    slot_ms: int,
    beacon_ids: Sequence[int],
    ranges: Sequence[float],
    velocity: Sequence[float],
    acceleration: Sequence[float],
    h_v: float,
) -> list[bytes]:
    """The sensing report of one UAV_A for slot ``slot_ms``, one blob per beacon link k = 0..2.

    Blob k holds NAMED_VALUE_FLOAT ``RNG_B{beacon_ids[k]}`` = ``ranges[k]``; blob 0 also holds
    LOCAL_POSITION_NED (velocity) and HIGHRES_IMU (acceleration). ``mav`` must be the
    vehicle's ranging payload, component :data:`SENSING_COMPONENT_ID`. Frames are packed in the
    order the blobs go out, so their sequence numbers increase on the wire; a signed report
    uses signing link id ``REPORT_LINK_ID_BASE + k`` for blob k: each beacon link is its own
    signing stream, so parts of different links arriving out of order are not replays.
    """
    if mav.srcComponent != SENSING_COMPONENT_ID:
        raise ValueError(
            f"sensing reports are sent by the ranging payload component {SENSING_COMPONENT_ID}, "
            f"got component {mav.srcComponent}; use make_mav(j, SENSING_COMPONENT_ID)"
        )
    _check_report_shape(beacon_ids, ranges)
    own_link = mav.signing.link_id
    blobs = []
    try:
        for k, (beacon, value) in enumerate(zip(beacon_ids, ranges)):
            mav.signing.link_id = REPORT_LINK_ID_BASE + k      # a signing stream per beacon link
            blob = encode_range(mav, slot_ms, beacon, value)
            if k == 0:
                blob += encode_local_position(mav, slot_ms, velocity, h_v)
                blob += encode_imu_acceleration(mav, slot_ms, acceleration)
            blobs.append(blob)
    finally:
        mav.signing.link_id = own_link
    return blobs


PartKind = Literal["range", "velocity", "acceleration"]


@dataclass(frozen=True)
class SensingPart:
    """One piece of a sensing report, as decoded from one message."""

    uav: int
    slot_ms: int
    kind: PartKind
    values: tuple[float, ...]
    beacon_id: int | None = None
    valid: bool = True

    @property
    def key(self) -> tuple[str, int | None]:
        """Identifies the part within its report: (kind, beacon id or None)."""
        return (self.kind, self.beacon_id)


def _range_part(msg: Message) -> SensingPart | None:
    """A range part from NAMED_VALUE_FLOAT ``RNG_B{id}``, None for other names."""
    beacon = parse_range_name(msg.name)
    if beacon is None:
        return None
    return SensingPart(msg.get_srcSystem(), msg.time_boot_ms, "range", (msg.value,), beacon)


def _velocity_part(msg: Message) -> SensingPart:
    """A velocity part from LOCAL_POSITION_NED."""
    return SensingPart(msg.get_srcSystem(), msg.time_boot_ms, "velocity", (msg.vx, msg.vy))


def _acceleration_part(msg: Message) -> SensingPart:
    """An acceleration part from HIGHRES_IMU; invalid unless xacc and yacc are flagged updated."""
    valid = (msg.fields_updated & _IMU_XY_FIELDS) == _IMU_XY_FIELDS and msg.time_usec % 1000 == 0
    slot_ms = msg.time_usec // 1000
    values = (msg.xacc, msg.yacc)
    return SensingPart(msg.get_srcSystem(), slot_ms, "acceleration", values, valid=valid)


_PART_DECODERS = {
    "NAMED_VALUE_FLOAT": _range_part,
    "LOCAL_POSITION_NED": _velocity_part,
    "HIGHRES_IMU": _acceleration_part,
}


def decode_sensing_part(msg: Message) -> SensingPart | None:
    """The sensing-report part carried by ``msg``, or None if it is not one.

    Only messages from the ranging payload component count; the autopilot's telemetry
    LOCAL_POSITION_NED is not a sensing part.
    """
    decoder = _PART_DECODERS.get(msg.get_type())
    if decoder is None or msg.get_srcComponent() != SENSING_COMPONENT_ID:
        return None
    return decoder(msg)


@dataclass(frozen=True)
class SensingReport:
    """A complete sensing report of UAV_A ``uav`` for slot ``slot_ms`` (float32-rounded values)."""

    uav: int
    slot_ms: int
    ranges: dict[int, float]
    velocity: tuple[float, float]
    acceleration: tuple[float, float]


PART_REJECT_REASONS = (
    "unknown_uav",
    "late",
    "non_finite",
    "beacon_not_in_triple",
    "duplicate",
    "invalid_part",
)


class SensingAssembler:
    """CC side: collects the parts of sensing reports and yields complete ones.

    ``triples`` maps each UAV_A id (= MAVLink system id) to its three UAV_B ids. A report for
    (uav, slot) is complete when the three ranges, the velocity and the acceleration are
    present. Parts are rejected and counted in :attr:`rejected` by reason: ``unknown_uav``,
    ``late`` (slot older than the one given to :meth:`set_slot`), ``non_finite``,
    ``beacon_not_in_triple``, ``duplicate`` (part already received, also after completion),
    ``invalid_part`` (HIGHRES_IMU without xacc/yacc flagged or a time not on a millisecond).
    Incomplete reports of slots left behind by :meth:`set_slot` are dropped and counted in
    :attr:`expired`. After :meth:`close` (real time: the slot's report deadline has passed)
    the current slot's parts are late too; :attr:`late_parts` counts the late beacon-link parts
    (one range each), the work that missed its deadline.
    """

    def __init__(self, triples: Mapping[int, Sequence[int]]) -> None:
        for uav, triple in triples.items():
            if len(triple) != BEACONS_PER_UAV or len(set(triple)) != BEACONS_PER_UAV:
                raise ValueError(
                    f"UAV_A {uav}: needs {BEACONS_PER_UAV} distinct beacons, got {list(triple)}"
                )
        self._triples: dict[int, tuple[int, ...]] = {uav: tuple(t) for uav, t in triples.items()}
        self._partial: dict[tuple[int, int], dict[tuple[str, int | None], tuple[float, ...]]] = {}
        self._completed: set[tuple[int, int]] = set()
        self._current_slot_ms: int | None = None
        self.rejected: dict[str, int] = {reason: 0 for reason in PART_REJECT_REASONS}
        self.expired = 0
        self.late_parts = 0
        self._closed = False

    @property
    def current_slot_ms(self) -> int | None:
        """The slot given to the last :meth:`set_slot`, None before the first."""
        return self._current_slot_ms

    def set_slot(self, slot_ms: int) -> None:
        """Advance to ``slot_ms``: older parts become late, older incomplete reports expire."""
        if self._current_slot_ms is not None and slot_ms < self._current_slot_ms:
            raise ValueError(f"slot went backwards: {slot_ms} < {self._current_slot_ms}")
        self._current_slot_ms = slot_ms
        self._closed = False
        stale = [key for key in self._partial if key[1] < slot_ms]
        for key in stale:
            del self._partial[key]
        self.expired += len(stale)
        self._completed = {key for key in self._completed if key[1] >= slot_ms}

    def close(self) -> None:
        """The current slot's reports have been used: its parts from now on are late."""
        self._closed = True

    def accept(self, msg: Message) -> SensingReport | None:
        """Feed one decoded message; returns the report it completes. Non-parts are ignored."""
        part = decode_sensing_part(msg)
        return None if part is None else self.accept_part(part)

    def accept_part(self, part: SensingPart) -> SensingReport | None:
        """Feed one part; returns the report it completes, None otherwise (also when rejected)."""
        reason = self._rejection(part)
        if reason is not None:
            self.rejected[reason] += 1
            if reason == "late" and part.kind == "range":
                self.late_parts += 1
            return None
        key = (part.uav, part.slot_ms)
        parts = self._partial.setdefault(key, {})
        parts[part.key] = part.values
        return self._complete(key, parts)

    def _rejection(self, part: SensingPart) -> str | None:
        """Why ``part`` is rejected, or None if it is acceptable."""
        triple = self._triples.get(part.uav)
        if triple is None:
            return "unknown_uav"
        current = self._current_slot_ms
        if current is not None and (part.slot_ms < current or (self._closed and part.slot_ms == current)):
            return "late"
        if not part.valid:
            return "invalid_part"
        if not all(math.isfinite(v) for v in part.values):
            return "non_finite"
        if part.kind == "range" and part.beacon_id not in triple:
            return "beacon_not_in_triple"
        key = (part.uav, part.slot_ms)
        if key in self._completed or part.key in self._partial.get(key, {}):
            return "duplicate"
        return None

    def _complete(
        self, key: tuple[int, int], parts: dict[tuple[str, int | None], tuple[float, ...]]
    ) -> SensingReport | None:
        """Build the report if all parts of ``key`` are present."""
        uav, slot_ms = key
        triple = self._triples[uav]
        needed = [("range", b) for b in triple] + [("velocity", None), ("acceleration", None)]
        if any(k not in parts for k in needed):
            return None
        del self._partial[key]
        self._completed.add(key)
        vx, vy = parts[("velocity", None)]
        ax, ay = parts[("acceleration", None)]
        ranges = {b: parts[("range", b)][0] for b in triple}
        return SensingReport(uav, slot_ms, ranges, (vx, vy), (ax, ay))


# --- parsing -----------------------------------------------------------------------------------

PARSER_ERRORS = ("bad_crc", "unknown_id", "bad_frame")
_CRC_REASON = "invalid MAVLink CRC"


class FrameParser:
    """Bytes in, good pymavlink messages out; never raises on garbage.

    Wraps one robust pymavlink parser. Errors are counted in :attr:`counters`:
    ``bad_crc`` (pymavlink ``MAVLink_bad_data`` with an "invalid MAVLink CRC" reason),
    ``unknown_id`` (``MAVLink_unknown``: a well-framed message id this dialect does not
    know; pymavlink cannot check its CRC without the CRC extra) and ``bad_frame``
    (every other ``MAVLink_bad_data``: bytes before a start marker, bad incompat flags,
    undecodable payload; plus truncated frames, see below).

    With ``datagram=True`` (the default: each Zenoh sample holds whole frames) bytes left
    in the parser after a :meth:`feed` are a truncated frame: they are discarded and
    counted as ``bad_frame`` so that they cannot swallow the next datagram. With
    ``datagram=False`` partial frames are kept for the next feed (a byte stream).
    """

    def __init__(self, datagram: bool = True) -> None:
        self._datagram = datagram
        self._mav = self._new_parser()
        self.counters: dict[str, int] = {name: 0 for name in PARSER_ERRORS}
        self.received = 0

    @staticmethod
    def _new_parser() -> Mav:
        """A fresh robust parser (its own ids are irrelevant for parsing)."""
        return make_mav(CC_SYSTEM_ID, 0)

    @property
    def mav(self) -> Mav:
        """The pymavlink object that parses (its ``signing`` state checks signatures)."""
        return self._mav

    def _reset(self) -> None:
        """Drop a partial frame, keeping the parser object (and its signing state)."""
        self._mav.buf = bytearray()
        self._mav.buf_index = 0
        self._mav.expected_length = mavlink2.HEADER_LEN_V1 + 2

    def feed(self, data: bytes) -> list[Message]:
        """Parse ``data``; return the good messages in order, count the rest."""
        try:
            messages = self._mav.parse_buffer(bytes(data)) or []
        except Exception:  # hostile input must never take the process down
            self.counters["bad_frame"] += 1
            self._reset()
            return []
        good = [m for m in messages if self._is_good(m)]
        if self._datagram and self._mav.buf_len() > 0:
            self.counters["bad_frame"] += 1
            self._reset()
        self.received += len(good)
        return good

    def _is_good(self, msg: Message) -> bool:
        """Classify ``msg``; count it and return False if it is an error."""
        if isinstance(msg, mavlink2.MAVLink_unknown):
            self.counters["unknown_id"] += 1
            return False
        if isinstance(msg, mavlink2.MAVLink_bad_data):
            reason = "bad_crc" if str(msg.reason).startswith(_CRC_REASON) else "bad_frame"
            self.counters[reason] += 1
            return False
        return True


# --- ground truth of a simulator (ArduPilot SITL SIM_STATE, PX4 SITL HIL_STATE_QUATERNION) ------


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


_GRAVITY = 9.80665


def _rotate(yaw: float, x: float, y: float) -> tuple[float, float]:
    """Body x/y (forward/right) to north/east for heading ``yaw`` (rad)."""
    c, s = math.cos(yaw), math.sin(yaw)
    return c * x - s * y, s * x + c * y


def ground_truth(msg: Message, origin) -> GroundTruth | None:
    """The ground truth a SITL reports, in the scenario plane of ``origin`` (geodesy.Origin).

    SIM_STATE (108, ArduPilot SITL): lat/lon from ``lat_int``/``lon_int`` (degE7) when set,
    else the float ``lat``/``lon`` (deg); ``alt`` m AMSL; ``vn``/``ve`` m/s; ``xacc``/``yacc``
    body-frame m/s^2 rotated by ``yaw``. HIL_STATE_QUATERNION (115, PX4 SITL): lat/lon degE7,
    ``alt`` mm AMSL, ``vx``/``vy`` cm/s (NED), ``xacc``/``yacc`` body-frame mG rotated by the
    quaternion's yaw. None for any other message.
    """
    kind = msg.get_type()
    if kind == "SIM_STATE":
        if getattr(msg, "lat_int", 0) or getattr(msg, "lon_int", 0):
            north, east = origin.to_local_e7(msg.lat_int, msg.lon_int)
        else:
            north, east = origin.to_local(msg.lat, msg.lon)
        an, ae = _rotate(msg.yaw, msg.xacc, msg.yacc)
        return GroundTruth(north, east, msg.alt - origin.alt_m, msg.vn, msg.ve, an, ae)
    if kind == "HIL_STATE_QUATERNION":
        w, x, y, z = msg.attitude_quaternion
        yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
        north, east = origin.to_local_e7(msg.lat, msg.lon)
        an, ae = _rotate(yaw, msg.xacc * _GRAVITY / 1000, msg.yacc * _GRAVITY / 1000)
        return GroundTruth(north, east, msg.alt / 1000 - origin.alt_m, msg.vx / 100, msg.vy / 100,
                           an, ae)
    return None


def encode_mode_command(mav: Mav, target: int, base_mode: int, main: int, sub: int = 0,
                        target_component: int = AUTOPILOT_COMPONENT_ID) -> bytes:
    """COMMAND_LONG MAV_CMD_DO_SET_MODE with the three params of a flavour's mode
    (``scc.sil.flavours.Flavour.command(name)``: ArduPilot param2 = mode number, PX4
    param2/param3 = main/sub mode)."""
    return _command_long(mav, target, target_component, mavlink2.MAV_CMD_DO_SET_MODE,
                         float(base_mode), float(main), float(sub))
