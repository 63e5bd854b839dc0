"""The sensing report of one UAV_A for one slot (eq. 2 and 8): its frames, its parts, and the
CC's assembler.

Frames (sent by the ranging payload, component 158, for the slot the request named):

- NAMED_VALUE_FLOAT ``RNG_B{i}`` = measured range d^i (m, float32), one per beacon i of the
  triple, ``time_boot_ms`` = slot_ms. DISTANCE_SENSOR would not do: its ``current_distance`` is
  a uint16 in cm (at most 655.35 m), the paper's UAV_A-UAV_B ranges are 1-3 km.
- LOCAL_POSITION_NED with the measured velocity (vx, vy), vz = 0, x = y = NaN (the payload cannot
  locate the UAV_A, paper Sec. II-B) and z = -h_v.
- HIGHRES_IMU with the measured acceleration (xacc, yacc), zacc = 0, fields_updated = 0x7,
  ``time_usec`` = slot_ms * 1000, all else 0 (kinematic acceleration, gravity removed).

Parts. The report travels over the three beacon links: part k holds the range of beacon link k,
part 0 also the velocity and the acceleration. A signed report signs part k with signing link id
``REPORT_LINK_ID_BASE + k``: each beacon link is its own signing stream, so parts of different
links arriving out of order are not replays.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal, Mapping, Sequence

from .fields import check_int_range, check_slot_ms, pair, to_float32
from .ids import IMU_ACCEL_FIELDS, IMU_XY_FIELDS, SENSING_COMPONENT_ID, Mav, Message
from .outbox import outbox_of

RANGE_NAME_PREFIX = "RNG_B"
_NAME_LEN = 10
BEACONS_PER_UAV = 3
REPORT_LINK_ID_BASE = 1
"""Signing link id of beacon link k's report parts: REPORT_LINK_ID_BASE + k (0 is the payload's own)."""


def range_name(beacon_id: int) -> str:
    """NAMED_VALUE_FLOAT name of the range to UAV_B ``beacon_id`` (1-based): ``RNG_B{id}``."""
    check_int_range("beacon_id", beacon_id, 1, 10 ** (_NAME_LEN - len(RANGE_NAME_PREFIX)) - 1)
    return f"{RANGE_NAME_PREFIX}{beacon_id}"


def parse_range_name(name: str) -> int | None:
    """The beacon id of a ``RNG_B{id}`` name, or None if ``name`` is not a range name."""
    if not name.startswith(RANGE_NAME_PREFIX):
        return None
    digits = name[len(RANGE_NAME_PREFIX):]
    if not digits.isdigit() or digits.startswith("0"):
        return None
    return int(digits)


def send_range(mav: Mav, slot_ms: int, beacon_id: int, range_m: float) -> None:
    """NAMED_VALUE_FLOAT ``RNG_B{beacon_id}`` = measured range in metres (eq. 2)."""
    name = range_name(beacon_id).encode("ascii")
    mav.named_value_float_send(check_slot_ms(slot_ms), name, to_float32(range_m))


def send_local_position(mav: Mav, slot_ms: int, velocity: Sequence[float], h_v: float) -> None:
    """LOCAL_POSITION_NED with x = y = NaN (unknown to the UAV), z = -h_v, (vx, vy), vz = 0."""
    vx, vy = pair("velocity", velocity)
    time_boot_ms = check_slot_ms(slot_ms)
    mav.local_position_ned_send(time_boot_ms, math.nan, math.nan, to_float32(-h_v), vx, vy, 0.0)


def send_imu_acceleration(mav: Mav, slot_ms: int, acceleration: Sequence[float]) -> None:
    """HIGHRES_IMU with the measured acceleration (eq. 8): xacc, yacc, zacc = 0, rest 0."""
    ax, ay = pair("acceleration", acceleration)
    time_usec = check_slot_ms(slot_ms) * 1000
    mav.highres_imu_send(time_usec, ax, ay, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
                         0.0, IMU_ACCEL_FIELDS)


def _check_report_shape(beacon_ids: Sequence[int], ranges: Sequence[float]) -> None:
    """A report has three distinct beacons and one range per beacon."""
    if len(beacon_ids) != BEACONS_PER_UAV or len(ranges) != BEACONS_PER_UAV:
        raise ValueError(f"a sensing report has {BEACONS_PER_UAV} beacons and ranges, "
                         f"got {len(beacon_ids)} and {len(ranges)}")
    if len(set(beacon_ids)) != BEACONS_PER_UAV:
        raise ValueError(f"beacon ids must be distinct, got {list(beacon_ids)}")


def report_parts(mav: Mav, slot_ms: int, beacon_ids: Sequence[int], ranges: Sequence[float],
                 velocity: Sequence[float], acceleration: Sequence[float],
                 h_v: float) -> list[bytes]:
    """The sensing report of slot ``slot_ms``, one datagram per beacon link k = 0..2.

    ``mav`` is the vehicle's ranging payload (component :data:`SENSING_COMPONENT_ID`) writing
    into an outbox; the report's frames are taken out of it (frames sent before stay there).
    Frames are packed in the order the parts go out, so their sequence numbers increase on the
    wire; part k is signed on link id ``REPORT_LINK_ID_BASE + k``.
    """
    if mav.srcComponent != SENSING_COMPONENT_ID:
        raise ValueError(
            f"sensing reports are sent by the ranging payload component {SENSING_COMPONENT_ID}, "
            f"got component {mav.srcComponent}; use Node(j, SENSING_COMPONENT_ID)")
    _check_report_shape(beacon_ids, ranges)
    frames = outbox_of(mav).frames
    start, own_link = len(frames), mav.signing.link_id
    parts = []
    try:
        for k, (beacon, value) in enumerate(zip(beacon_ids, ranges)):
            mav.signing.link_id = REPORT_LINK_ID_BASE + k      # a signing stream per beacon link
            send_range(mav, slot_ms, beacon, value)
            if k == 0:
                send_local_position(mav, slot_ms, velocity, h_v)
                send_imu_acceleration(mav, slot_ms, acceleration)
            parts.append(b"".join(frames[start:]))
            del frames[start:]
    finally:
        mav.signing.link_id = own_link
        del frames[start:]
    return parts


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
    valid = (msg.fields_updated & IMU_XY_FIELDS) == IMU_XY_FIELDS and msg.time_usec % 1000 == 0
    return SensingPart(msg.get_srcSystem(), msg.time_usec // 1000, "acceleration",
                       (msg.xacc, msg.yacc), valid=valid)


_PART_DECODERS = {
    "NAMED_VALUE_FLOAT": _range_part,
    "LOCAL_POSITION_NED": _velocity_part,
    "HIGHRES_IMU": _acceleration_part,
}


def decode_sensing_part(msg: Message) -> SensingPart | None:
    """The sensing-report part carried by ``msg``, or None if it is not one (only messages of
    the ranging payload component count: the autopilot's LOCAL_POSITION_NED is telemetry)."""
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
    "unknown_uav", "late", "non_finite", "beacon_not_in_triple", "duplicate", "invalid_part")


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
                    f"UAV_A {uav}: needs {BEACONS_PER_UAV} distinct beacons, got {list(triple)}")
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
        if current is not None and (part.slot_ms < current
                                    or (self._closed and part.slot_ms == current)):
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

    def _complete(self, key: tuple[int, int],
                  parts: dict[tuple[str, int | None], tuple[float, ...]]) -> SensingReport | None:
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
