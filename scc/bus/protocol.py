"""Every non-MAVLink Zenoh payload of the SIL: its schema, its encoder, its validating decoder.

MAVLink frames cross Zenoh as raw bytes (:mod:`scc.mavlink.zenoh`); everything else a SIL
process publishes is defined here, once. Each decoder checks what it is given before any
model code sees it (types, lengths, finite values, slot numbers, index ranges) and raises
:class:`ProtocolError` naming the key and the problem; the receiving process drops and counts
the sample, it never crashes on it.

Payloads (keys in :mod:`scc.bus.keys`, the contract in docs/sil.md):

=================  ======================================================  ==============
what               payload                                                 codec
=================  ======================================================  ==============
clock tick         JSON ``{"slot": t, "sub": s, "final": bool}``           :class:`Tick`
slot steps         ``S``, int64 slot, u16 n; per step u16 sub, u32 length,   :class:`SlotSteps`
                   a link bundle (lockstep, CC -> radio on ``clock``)
vehicle steps      int64 slot; per item u8 kind (0 tick, 1 datagram), u32   :class:`VehicleSteps`
                   sub or length, the datagram (radio -> vehicle on
                   ``uav/j/rx`` with the attachment ``steps``)
sense attachment   int64 LE slot of a sensing report                       :func:`slot_attachment`
sensing report     per part: u8 beacon link k, u16 LE length, the frames   :class:`ReportParts`
link bundle        per vehicle: u16 j, u16 length, u8 attachment length,   :class:`LinkBundle`
                   the attachment, the frames (CC <-> radio)
truth              int64 slot + 6 float64 (the paper's x), LE              :class:`Truth`
channel state      JSON ``{"slot": t, "gain": [|h_i|^2 ...]}``             :class:`Csi`
allocation         JSON ``{"slot": t, "links": [[j, k, theta] ...]}``      :class:`Alloc`
slot done          JSON ``{"slot": t, "counts": {reason: n}}``             :class:`SlotDone`
UE errors          int64 slot + M + N_A float64, LE                        :class:`UeErrors`
counters           JSON ``{name: non-negative int}``                       :func:`decode_counters`
evaluation         JSON ``{"slots", "max_position_error", "sum_err2", ...}`` :class:`EvalSummary`
=================  ======================================================  ==============
"""
from __future__ import annotations

import json
import math
import struct
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np


class ProtocolError(ValueError):
    """A payload does not match its schema; the message names where and what."""


MAX_SLOT = 2**40
"""Slots are int64 on the wire; anything beyond this is taken as garbage (35,000 years of 1 s)."""

MAX_JSON_BYTES = 1 << 20


def _json(data: bytes, where: str) -> Any:
    if len(data) > MAX_JSON_BYTES:
        raise ProtocolError(f"{where}: payload of {len(data)} bytes is too large")
    try:
        return json.loads(bytes(data).decode("utf-8"), parse_constant=_no_constant)
    except (ValueError, UnicodeDecodeError) as err:
        raise ProtocolError(f"{where}: not JSON ({err})") from None


def _no_constant(name: str) -> Any:
    raise ValueError(f"{name} is not allowed")


def json_object(data: bytes, where: str, fields: tuple[str, ...] = ()) -> dict:
    """A JSON object with at least ``fields`` (no NaN/Infinity, at most 1 MiB)."""
    return _object(data, where, fields)


def _object(data: bytes, where: str, fields: tuple[str, ...]) -> dict:
    obj = _json(data, where)
    if not isinstance(obj, dict):
        raise ProtocolError(f"{where}: expected a JSON object")
    missing = [f for f in fields if f not in obj]
    if missing:
        raise ProtocolError(f"{where}: missing field {missing[0]!r}")
    return obj


def _int(value: Any, where: str, name: str, low: int = 0, high: int = MAX_SLOT) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
        raise ProtocolError(f"{where}: {name} must be an integer in [{low}, {high}], got {value!r}")
    return value


def _float(value: Any, where: str, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ProtocolError(f"{where}: {name} must be a finite number, got {value!r}")
    return float(value)


def _dumps(obj: Any) -> bytes:
    return json.dumps(obj, separators=(",", ":"), allow_nan=False).encode()


# --- clock ---------------------------------------------------------------------------------


@dataclass(frozen=True)
class Tick:
    """A SIL clock tick: sim time ``slot * dt + sub * dt / subs`` into the mission; ``final``
    ends the run. Slot -1 is the flight phase before the mission (lockstep only): its ticks
    count ``sub`` up from 0, one per ``dt / subs`` of sim time. ``resend`` (a resumed CC's
    first tick): the evaluator sends the errors of its last slots again, since those it sent
    to the CC that died may never have been recorded."""

    slot: int
    sub: int = 0
    final: bool = False
    resend: bool = False

    def encode(self) -> bytes:
        obj = {"slot": self.slot, "sub": self.sub, "final": self.final}
        if self.resend:
            obj["resend"] = True
        return _dumps(obj)

    @classmethod
    def decode(cls, data: bytes, where: str) -> "Tick":
        obj = _object(data, where, ("slot", "final"))
        final, resend = obj["final"], obj.get("resend", False)
        for name, flag in (("final", final), ("resend", resend)):
            if not isinstance(flag, bool):
                raise ProtocolError(f"{where}: {name} must be true or false, got {flag!r}")
        return cls(_int(obj["slot"], where, "slot", -1), _int(obj.get("sub", 0), where, "sub", 0, 10**9),
                   final, resend)


def subticks(command_rate_hz: float, slot_s: float) -> int:
    """Ticks per slot: the CC streams one setpoint per tick, so that the setpoint rate reaches
    ``command_rate_hz`` in sim time (lockstep) as on the wall clock (real time)."""
    return max(1, math.ceil(command_rate_hz * slot_s - 1e-9))


def tick_time_s(tick: "Tick", slot_s: float, subs: int) -> float:
    """The sim time of a tick."""
    return (tick.slot + tick.sub / subs) * slot_s


# --- sensing-report attachment ---------------------------------------------------------------

_SLOT = struct.Struct("<q")


def slot_attachment(slot: int) -> bytes:
    """The attachment of a sensing-report part: the slot it reports (int64 LE)."""
    return _SLOT.pack(int(slot))


def decode_slot_attachment(attachment: bytes | None, where: str) -> int:
    if attachment is None or len(attachment) != _SLOT.size:
        raise ProtocolError(f"{where}: a sensing part needs an 8-byte slot attachment")
    return _int(_SLOT.unpack(attachment)[0], where, "slot")


_PART = struct.Struct("<BH")
MAX_PART_BYTES = 4096


@dataclass(frozen=True)
class ReportParts:
    """One UAV_A's sensing report of a slot: one part per beacon link k (0..2), each the MAVLink
    frames that cross that link. One message carries them all (a message per part cost the
    radio a Zenoh message each: the bottleneck of a 500-vehicle fleet); the radio still judges
    every part on its own link and forwards the ones that got through."""

    parts: tuple[tuple[int, bytes], ...]

    def encode(self) -> bytes:
        return b"".join(_PART.pack(k, len(blob)) + blob for k, blob in self.parts)

    @classmethod
    def decode(cls, data: bytes, where: str) -> ReportParts:
        parts, seen, i, n = [], set(), 0, len(data)
        while i < n:
            if i + _PART.size > n:
                raise ProtocolError(f"{where}: truncated part header at byte {i}")
            k, length = _PART.unpack_from(data, i)
            i += _PART.size
            if k > 2 or k in seen:
                raise ProtocolError(f"{where}: beacon link {k} is not one of 0..2 or repeated")
            if not 0 < length <= MAX_PART_BYTES or i + length > n:
                raise ProtocolError(f"{where}: part of link {k} has length {length} "
                                    f"({n - i} bytes left)")
            seen.add(k)
            parts.append((k, bytes(data[i:i + length])))
            i += length
        if not parts:
            raise ProtocolError(f"{where}: a report without parts")
        return cls(tuple(parts))


_ENTRY = struct.Struct("<HHB")
MAX_DATAGRAM_BYTES = 65535
"""The largest datagram a link carries (a bundle entry's u16 length): a vehicle's datagram above
it, or an empty one, is refused where it enters the radio, never inside a bundle."""


def check_datagram(frames: bytes, where: str) -> bytes:
    """``frames`` if a link can carry it (1..MAX_DATAGRAM_BYTES bytes), else a ProtocolError."""
    if not 0 < len(frames) <= MAX_DATAGRAM_BYTES:
        raise ProtocolError(f"{where}: a datagram of {len(frames)} bytes "
                            f"(a link carries 1..{MAX_DATAGRAM_BYTES})")
    return frames


@dataclass(frozen=True)
class LinkBundle:
    """The MAVLink traffic between the CC and the radio (the link emulator) in one message:
    per UAV_A link j the frames that cross it (one datagram of that link) and the attachment
    that goes with them (the slot of a sensing request, for the radio), in order.

    The radio still carries every vehicle's datagram over that vehicle's own link (its loss and
    latency); only the ground side, the CC's connection to its radio, takes them together. A
    message per vehicle cost the CC and the radio a Zenoh message each, and the CC's Python
    threads a turn of the interpreter lock each: the bottleneck of a 500-vehicle fleet."""

    entries: tuple[tuple[int, bytes, bytes | None], ...]

    def encode(self) -> bytes:
        """The bundle's bytes; an entry the decoder would refuse is a ProtocolError here."""
        out = []
        for j, frames, attachment in self.entries:
            att = b"" if attachment is None else attachment
            check_datagram(frames, f"bundle entry for UAV_A {j}")
            if not 1 <= j <= 0xFFFF or len(att) > 0xFF:
                raise ProtocolError(f"bundle entry for UAV_A {j}: {len(att)} bytes of attachment")
            out.append(_ENTRY.pack(j, len(frames), len(att)))
            out.append(att)
            out.append(frames)
        return b"".join(out)

    @classmethod
    def decode(cls, data: bytes, where: str, n_uav: int) -> LinkBundle:
        """Check the framing and that every j is one of 1..``n_uav`` with frames in it."""
        entries, i, n = [], 0, len(data)
        while i < n:
            if i + _ENTRY.size > n:
                raise ProtocolError(f"{where}: truncated entry header at byte {i}")
            j, length, att_len = _ENTRY.unpack_from(data, i)
            i += _ENTRY.size
            if not 1 <= j <= n_uav:
                raise ProtocolError(f"{where}: entry {len(entries)} is for UAV_A {j}, "
                                    f"the scenario has 1..{n_uav}")
            if length == 0 or i + att_len + length > n:
                raise ProtocolError(f"{where}: entry {len(entries)} (UAV_A {j}) has {length} bytes "
                                    f"of frames and {att_len} of attachment, {n - i} bytes left")
            attachment = bytes(data[i:i + att_len]) if att_len else None
            i += att_len
            entries.append((j, bytes(data[i:i + length]), attachment))
            i += length
        if not entries:
            raise ProtocolError(f"{where}: an empty bundle")
        return cls(tuple(entries))


# --- truth -------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Truth:
    """The true state of one UAV_A at a slot (evaluation and the ranging payload only)."""

    slot: int
    x: np.ndarray

    FORMAT = struct.Struct("<q6d")

    def encode(self) -> bytes:
        return self.FORMAT.pack(int(self.slot), *map(float, self.x))

    @classmethod
    def decode(cls, data: bytes, where: str) -> "Truth":
        if len(data) != cls.FORMAT.size:
            raise ProtocolError(f"{where}: truth sample of {len(data)} bytes, expected {cls.FORMAT.size}")
        slot, *x = cls.FORMAT.unpack(data)
        if not all(math.isfinite(v) for v in x):
            raise ProtocolError(f"{where}: truth sample has a non-finite value")
        return cls(_int(slot, where, "slot"), np.array(x))


# --- channel state and allocation ------------------------------------------------------------


@dataclass(frozen=True)
class Csi:
    """|h_i,t|^2 of every UAV_B -> BS link in slot ``slot`` (the CC's channel estimate)."""

    slot: int
    gain: np.ndarray

    def encode(self) -> bytes:
        return _dumps({"slot": self.slot, "gain": [float(g) for g in self.gain]})

    @classmethod
    def decode(cls, data: bytes, where: str, n_beacon: int) -> "Csi":
        obj = _object(data, where, ("slot", "gain"))
        gain = obj["gain"]
        if not isinstance(gain, list) or len(gain) != n_beacon:
            raise ProtocolError(f"{where}: gain must be a list of {n_beacon} numbers")
        values = [_float(g, where, "gain") for g in gain]
        if any(g < 0 for g in values):
            raise ProtocolError(f"{where}: a power gain is negative")
        return cls(_int(obj["slot"], where, "slot"), np.array(values))


@dataclass(frozen=True)
class Alloc:
    """The blocklength θ the CC allocated to each scheduled sensing link (j 1-based, k 0..2)."""

    slot: int
    links: tuple[tuple[int, int, float], ...]

    def encode(self) -> bytes:
        return _dumps({"slot": self.slot, "links": [[j, k, float(th)] for j, k, th in self.links]})

    @classmethod
    def decode(cls, data: bytes, where: str, n_uav: int, max_theta: float) -> "Alloc":
        obj = _object(data, where, ("slot", "links"))
        raw = obj["links"]
        if not isinstance(raw, list) or len(raw) > 3 * n_uav:
            raise ProtocolError(f"{where}: links must be a list of at most {3 * n_uav} [j, k, theta]")
        links = []
        for item in raw:
            if not isinstance(item, list) or len(item) != 3:
                raise ProtocolError(f"{where}: a link is [j, k, theta], got {item!r}")
            j = _int(item[0], where, "j", 1, n_uav)
            k = _int(item[1], where, "k", 0, 2)
            theta = _float(item[2], where, "theta")
            if not 0 < theta <= max_theta:
                raise ProtocolError(f"{where}: theta must be in (0, {max_theta:g}], got {theta!r}")
            links.append((j, k, theta))
        if len({(j, k) for j, k, _ in links}) != len(links):
            raise ProtocolError(f"{where}: a link is allocated twice")
        return cls(_int(obj["slot"], where, "slot"), tuple(links))


@dataclass(frozen=True)
class SlotDone:
    """Every scheduled report part of slot ``slot`` was delivered or dropped (link counters)."""

    slot: int
    counts: Mapping[str, int]

    def encode(self) -> bytes:
        return _dumps({"slot": self.slot, "counts": dict(self.counts)})

    @classmethod
    def decode(cls, data: bytes, where: str) -> "SlotDone":
        obj = _object(data, where, ("slot", "counts"))
        return cls(_int(obj["slot"], where, "slot"), _counters(obj["counts"], where))


# --- evaluation ----------------------------------------------------------------------------------


@dataclass(frozen=True)
class UeErrors:
    """The evaluator's per-slot record after slot ``slot``: the realised ILS error of every UE
    and the true position error ||q_j - HP_j|| of every UAV_A at the slot's end."""

    slot: int
    errors: np.ndarray
    positions: np.ndarray

    def encode(self) -> bytes:
        return (_SLOT.pack(int(self.slot)) + np.asarray(self.errors, "<f8").tobytes()
                + np.asarray(self.positions, "<f8").tobytes())

    @classmethod
    def decode(cls, data: bytes, where: str, n_ue: int, n_uav: int) -> "UeErrors":
        want = _SLOT.size + 8 * (n_ue + n_uav)
        if len(data) != want:
            raise ProtocolError(f"{where}: UE errors of {len(data)} bytes, expected {want} "
                                f"({n_ue} UEs, {n_uav} UAV_A)")
        slot = _int(_SLOT.unpack(data[:_SLOT.size])[0], where, "slot")
        values = np.frombuffer(data[_SLOT.size:], "<f8").astype(float)
        if not np.all(np.isfinite(values)) or np.any(values < 0):
            raise ProtocolError(f"{where}: UE and position errors must be finite and >= 0")
        return cls(slot, values[:n_ue], values[n_ue:])


@dataclass(frozen=True)
class EvalSummary:
    """The evaluator's totals at the end of a run (what metrics.json takes from it)."""

    slots: int
    max_position_error: float
    sum_err2: float
    err_count: int

    def encode(self) -> bytes:
        return _dumps(self.__dict__)

    @classmethod
    def decode(cls, data: bytes, where: str) -> "EvalSummary":
        fields = ("slots", "max_position_error", "sum_err2", "err_count")
        obj = _object(data, where, fields)
        out = cls(_int(obj["slots"], where, "slots"), _float(obj["max_position_error"], where, "max_position_error"),
                  _float(obj["sum_err2"], where, "sum_err2"), _int(obj["err_count"], where, "err_count"))
        if out.max_position_error < 0 or out.sum_err2 < 0:
            raise ProtocolError(f"{where}: errors must be >= 0")
        return out


# --- counters ------------------------------------------------------------------------------------

MAX_COUNTER_NAMES = 256


def _counters(obj: Any, where: str) -> dict[str, int]:
    if not isinstance(obj, dict) or len(obj) > MAX_COUNTER_NAMES:
        raise ProtocolError(f"{where}: counters must be an object of at most {MAX_COUNTER_NAMES} names")
    out = {}
    for name, value in obj.items():
        if not isinstance(name, str) or not 0 < len(name) <= 64 or not name.isidentifier():
            raise ProtocolError(f"{where}: bad counter name {name!r}")
        out[name] = _int(value, where, name, 0, 2**62)
    return out


def encode_counters(counts: Mapping[str, int]) -> bytes:
    return _dumps({k: int(v) for k, v in counts.items()})


def decode_counters(data: bytes, where: str) -> dict[str, int]:
    """``{name: count}`` with identifier names and non-negative integer counts."""
    return _counters(_json(data, where), where)
