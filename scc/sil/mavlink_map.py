"""TEMPORARY re-export shim of the old MAVLink names, on top of :mod:`scc.mavlink`.

The wire format, its codecs and the parser moved to the package :mod:`scc.mavlink` (one concept
per module; the mapping is in ``docs/mavlink.md``), where pymavlink's ``MAVLink`` object is the
only packer and parser and frames are sent with ``mav.<message>_send(...)`` into the node's
outbox. This module keeps the old names working for the modules not converted yet
(``uav_sim/autopilot.py``, ``uav_sim/telemetry.py``, ``cc/service.py``, ``cc/fleet.py``,
``bench/bench_vehicle.py``, some tests): every ``encode_*`` sends with the new senders and takes
the frames it sent back out of the MAVLink object's outbox, so there is one packer underneath.
Delete it once nothing imports ``scc.sil.mavlink_map``.
"""
from __future__ import annotations

from collections.abc import Callable

from scc.mavlink import commands, heartbeat, ranging, setpoints, statustext
from scc.mavlink.fields import param_to_int, to_float32  # noqa: F401
from scc.mavlink.ids import (  # noqa: F401
    ACCEL_ONLY_TYPE_MASK, ACCEL_REQUIRED_CLEAR, AUTOPILOT_COMPONENT_ID, BROADCAST_ID,
    CC_COMPONENT_ID, CC_SYSTEM_ID, FLOAT32_EXACT_INT_MAX, HEARTBEAT_MSG_ID, IMU_ACCEL_FIELDS,
    LOCAL_POSITION_NED_MSG_ID, MODE_BRAKE, MODE_HOLD, MODE_NAMES, MODE_OFFBOARD,
    SENSING_COMPONENT_ID, SENSING_MSG_ID,
    Mav, Message)
from scc.mavlink.node import make_mav
from scc.mavlink.outbox import outbox_of
from scc.mavlink.ranging import (  # noqa: F401
    BEACONS_PER_UAV, PART_REJECT_REASONS, RANGE_NAME_PREFIX, REPORT_LINK_ID_BASE,
    SensingAssembler, SensingPart, SensingReport, decode_sensing_part, parse_range_name,
    range_name)
from scc.mavlink.receive import PARSE_ERRORS as PARSER_ERRORS
from scc.mavlink.receive import Receiver
from scc.mavlink.setpoints import AccelTarget, decode_accel_target, is_accel_only  # noqa: F401
from scc.mavlink.statustext import (  # noqa: F401
    STATUSTEXT_CHUNK_LEN, StatusText, StatusTextAssembler)
from scc.mavlink.truth import GroundTruth, ground_truth  # noqa: F401

decode_sensing_request = commands.decode_sensing_request


def pack(mav: Mav, msg: Message) -> bytes:
    """Old ``pack``: send ``msg`` with pymavlink's ``MAVLink.send`` and take its frame back out
    of the outbox (``mm.pack(mav, mav.x_encode(a))`` is ``mav.x_send(a)``)."""
    mav.send(msg)
    return outbox_of(mav).frames.pop()


def _encoder(send: Callable[..., None]) -> Callable[..., bytes]:
    """The old ``encode_*`` of a new sender: the frames it sent, taken back as bytes."""
    def encode(mav: Mav, *args, **kwargs) -> bytes:
        frames = outbox_of(mav).frames
        start = len(frames)
        try:
            send(mav, *args, **kwargs)
            return b"".join(frames[start:])
        finally:
            del frames[start:]
    encode.__name__ = send.__name__.replace("send_", "encode_")
    encode.__doc__ = f"Old name: the bytes of :func:`{send.__module__}.{send.__name__}`."
    return encode


encode_accel_target = _encoder(setpoints.send_accel_target)
encode_arm = _encoder(commands.send_arm)
encode_set_mode = _encoder(commands.send_set_mode)
encode_mode_command = _encoder(commands.send_mode_command)
encode_request_message = _encoder(commands.send_request_message)
encode_request_sensing = _encoder(commands.send_request_sensing)
encode_command_ack = _encoder(commands.send_command_ack)
encode_heartbeat = _encoder(heartbeat.send_heartbeat)
encode_statustext = _encoder(statustext.send_statustext)
encode_range = _encoder(ranging.send_range)
encode_local_position = _encoder(ranging.send_local_position)
encode_imu_acceleration = _encoder(ranging.send_imu_acceleration)
encode_sensing_report = ranging.report_parts


class FrameParser(Receiver):
    """Old ``FrameParser()``: a :class:`~scc.mavlink.receive.Receiver` with a parser of its own
    (``.mav``, ``.feed``, ``.counters``, ``.received``)."""

    def __init__(self, datagram: bool = True) -> None:
        super().__init__(make_mav(CC_SYSTEM_ID, 0), datagram=datagram)
