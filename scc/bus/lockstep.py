"""Lockstep: the rest of a slot in one message each way (what the CC sends on ``clock`` besides
its ticks, and what the radio hands each vehicle on ``uav/j/rx``), with validating decoders.

A lockstep slot is tick (t, 0), the sensing round, then ``subs - 1`` sub-ticks each followed by a
round of setpoints (10 Hz in sim time). Instead of a message per tick and per round, the CC sends
the rest of the slot as one :class:`SlotSteps`; the radio judges every datagram in it on its own
link, in the CC's order (the same random draws as one by one), and gives each vehicle its share
as one :class:`VehicleSteps` (docs/sil.md, "Time").
"""
from __future__ import annotations

import struct
from dataclasses import dataclass

from .protocol import _SLOT, LinkBundle, ProtocolError, Tick, _int


def decode_clock(data: bytes, where: str, n_uav: int) -> "Tick | SlotSteps":
    """What the CC publishes on ``clock``: a :class:`Tick` or (lockstep) a :class:`SlotSteps`."""
    if bytes(data[:1]) == SlotSteps.MAGIC:
        return SlotSteps.decode(data, where, n_uav)
    return Tick.decode(data, where)



_STEPS_HEAD = struct.Struct("<cqH")
_STEP_HEAD = struct.Struct("<HI")
MAX_SUB = 10**6


@dataclass(frozen=True)
class SlotSteps:
    """Lockstep: the rest of slot ``slot`` in sim time in one message from the CC to the radio.

    Step 0 holds the datagrams the CC sends when the slot closes (u, the HEARTBEAT requests to
    external autopilots);
    step ``s`` >= 1 is the tick ``(slot, s)`` followed by the datagrams of that sub-slot (the
    setpoints streamed at ``command_rate_hz`` in sim time), each step a :class:`LinkBundle`'s
    entries. It replaces ``subs - 1`` ticks and ``subs + 1`` bundles: the radio judges every
    datagram on its own link in the same order as before and hands each vehicle its share as
    one :class:`VehicleSteps`."""

    slot: int
    steps: tuple[tuple[int, tuple[tuple[int, bytes, bytes | None], ...]], ...]

    MAGIC = b"S"

    def encode(self) -> bytes:
        out = [_STEPS_HEAD.pack(self.MAGIC, int(self.slot), len(self.steps))]
        for sub, entries in self.steps:
            body = LinkBundle(tuple(entries)).encode() if entries else b""
            out.append(_STEP_HEAD.pack(sub, len(body)))
            out.append(body)
        return b"".join(out)

    @classmethod
    def decode(cls, data: bytes, where: str, n_uav: int) -> "SlotSteps":
        """Check the framing, that the subs increase and every bundle (see LinkBundle.decode)."""
        n = len(data)
        if n < _STEPS_HEAD.size or bytes(data[:1]) != cls.MAGIC:
            raise ProtocolError(f"{where}: not a slot-steps message ({n} bytes)")
        _, slot, count = _STEPS_HEAD.unpack_from(data, 0)
        slot = _int(slot, where, "slot")
        steps, i, last = [], _STEPS_HEAD.size, -1
        for _ in range(count):
            if i + _STEP_HEAD.size > n:
                raise ProtocolError(f"{where}: truncated step header at byte {i}")
            sub, length = _STEP_HEAD.unpack_from(data, i)
            i += _STEP_HEAD.size
            if not last < sub <= MAX_SUB or i + length > n:
                raise ProtocolError(f"{where}: step {len(steps)} (sub {sub} after {last}) has "
                                    f"{length} bytes, {n - i} left")
            entries = LinkBundle.decode(data[i:i + length], where, n_uav).entries if length else ()
            steps.append((sub, entries))
            i, last = i + length, sub
        if i != n:
            raise ProtocolError(f"{where}: {n - i} bytes after the last step")
        return cls(slot, tuple(steps))


STEPS_ATTACHMENT = b"steps"
"""The attachment that marks a :class:`VehicleSteps` on ``uav/j/rx`` (else: MAVLink frames)."""

_ITEM = struct.Struct("<BI")


@dataclass(frozen=True)
class VehicleSteps:
    """Lockstep, radio -> vehicle j: its share of a :class:`SlotSteps` in order, each item a
    sub-tick of slot ``slot`` (an int: tick ``(slot, item)``) or a datagram that crossed the
    vehicle's link (bytes). The vehicle plays them in order, as it would the separate ticks
    and datagrams. The datagrams are for the autopilot (the CC never puts a sensing request
    in a :class:`SlotSteps`)."""

    slot: int
    items: tuple[int | bytes, ...]

    def encode(self) -> bytes:
        out = [_SLOT.pack(int(self.slot))]
        for item in self.items:
            if isinstance(item, int):
                out.append(_ITEM.pack(0, item))
            else:
                out.append(_ITEM.pack(1, len(item)))
                out.append(item)
        return b"".join(out)

    @classmethod
    def decode(cls, data: bytes, where: str) -> "VehicleSteps":
        n = len(data)
        if n < _SLOT.size:
            raise ProtocolError(f"{where}: vehicle steps of {n} bytes")
        slot = _int(_SLOT.unpack_from(data, 0)[0], where, "slot")
        items: list[int | bytes] = []
        i, last = _SLOT.size, 0
        while i < n:
            if i + _ITEM.size > n:
                raise ProtocolError(f"{where}: truncated item header at byte {i}")
            kind, value = _ITEM.unpack_from(data, i)
            i += _ITEM.size
            if kind == 0:
                if not last < value <= MAX_SUB:
                    raise ProtocolError(f"{where}: sub-tick {value} after {last}")
                items.append(value)
                last = value
            elif kind == 1:
                if value == 0 or i + value > n:
                    raise ProtocolError(f"{where}: datagram of {value} bytes, {n - i} left")
                items.append(bytes(data[i:i + value]))
                i += value
            else:
                raise ProtocolError(f"{where}: item kind {kind} is not 0 (tick) or 1 (datagram)")
        return cls(slot, tuple(items))
