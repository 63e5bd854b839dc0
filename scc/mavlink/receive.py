"""Parsing with pymavlink's ``MAVLink`` object: good messages out, refusals counted, never a
raise on garbage.

Reasons (:data:`PARSE_ERRORS`): ``bad_crc`` (pymavlink's "invalid MAVLink CRC"), ``unsigned``
(a frame without signature on a signed link; every MAVLink 1 frame among them), ``bad_signature``
and ``replayed`` (counted by the check of :func:`scc.mavlink.signing.secure`), ``unknown_id``
(``MAVLink_unknown``: a well-framed message id the dialect does not know; its CRC cannot be
checked without the CRC extra) and ``bad_frame`` (every other ``MAVLink_bad_data``: bytes before
a start marker, bad incompat flags, undecodable payload; and truncated frames).

With ``datagram=True`` (each Zenoh sample or UDP datagram holds whole frames) bytes left in the
parser after a :meth:`Receiver.feed` are a truncated frame: dropped and counted as ``bad_frame``
so that they cannot swallow the next datagram. With ``datagram=False`` (a TCP byte stream)
partial frames are kept for the next feed.

A datagram that is exactly a run of whole MAVLink 2 frames (the usual case: what a node sent
together) is cut at the frame lengths its headers give (:func:`whole_frames`) and each frame
handed to pymavlink's ``MAVLink.decode``, which is what ``parse_buffer`` does for it after
walking the bytes one parser step at a time; anything else (a MAVLink 1 frame, bytes before a
start marker, bad incompat flags, a truncated frame, a partial frame waiting) takes
``parse_buffer`` itself. Messages, refusals and pymavlink's counters come out the same either way
(``tests/test_mavlink_stack.py``).
"""
from __future__ import annotations

import sys

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from .ids import Mav, Message
from .signing import is_signed

PARSE_ERRORS = ("bad_crc", "unsigned", "bad_signature", "replayed", "unknown_id", "bad_frame")
SIGNING_REJECTS = ("bad_signature", "replayed")
_REASONS = (("invalid MAVLink CRC", "bad_crc"), ("Invalid signature", "signature"))
_HEADER_V1 = mavlink2.HEADER_LEN_V1 + 2
_V2 = mavlink2.PROTOCOL_MARKER_V2
_SIGNED = mavlink2.MAVLINK_IFLAG_SIGNED
_V2_OVERHEAD = mavlink2.HEADER_LEN_V2 + 2                 # header and CRC around the payload
_SIGNATURE = mavlink2.MAVLINK_SIGNATURE_BLOCK_LEN


def whole_frames(data: bytes) -> list[bytearray] | None:
    """``data`` cut into its MAVLink 2 frames when it is exactly a run of them, each a
    ``bytearray`` (what ``MAVLink.decode`` takes); None for anything else (the parser's)."""
    frames, i, n = [], 0, len(data)
    while i < n:
        if data[i] != _V2 or i + 3 > n:
            return None
        flags = data[i + 2]
        if flags & ~_SIGNED:
            return None
        end = i + _V2_OVERHEAD + data[i + 1] + (_SIGNATURE if flags else 0)
        if end > n:
            return None
        frames.append(bytearray(data[i:end]))
        i = end
    return frames


def classify(msg: Message) -> str | None:
    """The parse error ``msg`` stands for, None for a good message: ``bad_crc``,
    ``signature`` (refused by signing), ``unknown_id`` or ``bad_frame`` (by pymavlink's type
    names, so that a MAVLink object of any dialect module is classified alike)."""
    kind = msg.get_type()
    if kind == "BAD_DATA":
        reason = str(msg.reason)
        return next((name for prefix, name in _REASONS if reason.startswith(prefix)), "bad_frame")
    if kind.startswith("UNKNOWN_"):
        return "unknown_id"
    return None


def _refusal_types(mav: Mav, keep_unknown: bool) -> tuple[type, ...]:
    """The classes of ``mav``'s dialect module that stand for a refused frame."""
    module = sys.modules[type(mav).__module__]
    bad = module.MAVLink_bad_data
    return (bad,) if keep_unknown else (bad, module.MAVLink_unknown)


def reset_parser(mav: Mav) -> None:
    """Drop a partial frame from ``mav``'s parser, keeping the object (and its signing state)."""
    mav.buf = bytearray()
    mav.buf_index = 0
    mav.expected_length = _HEADER_V1


class Receiver:
    """Bytes in, good pymavlink messages out, with ``mav`` (a robust-parsing MAVLink object:
    its ``signing`` state checks signatures); refusals in :attr:`counters`.

    With ``keep_unknown=True`` well-framed messages of ids the dialect does not know are
    returned (``MAVLink_unknown``, the frame in ``get_msgbuf()``) instead of counted: a bridge
    forwards them as they came.
    """

    def __init__(self, mav: Mav, *, datagram: bool = True, keep_unknown: bool = False) -> None:
        self.mav = mav
        self.datagram = datagram
        self._refused = _refusal_types(mav, keep_unknown)
        self._dialect = sys.modules[type(mav).__module__]
        self._counts: dict[str, int] = {name: 0 for name in PARSE_ERRORS}
        self.received = 0

    def feed(self, data: bytes) -> list[Message]:
        """Parse ``data``; return the good messages in order, count the rest."""
        mav = self.mav
        try:
            frames = (whole_frames(data) if self.datagram and mav.robust_parsing
                      and mav.buf_len() == 0 else None)
            parsed = (mav.parse_buffer(bytes(data)) or [] if frames is None
                      else self._decode(frames, len(data)))
        except Exception:  # noqa: BLE001 - hostile input must never take the process down
            parsed = []
            self._counts["bad_frame"] += 1
            reset_parser(mav)
        if self.datagram and mav.buf_len() > 0:
            self._counts["bad_frame"] += 1
            reset_parser(mav)
        refused = self._refused
        good = [m for m in parsed if not isinstance(m, refused)]
        if len(good) != len(parsed):
            self._count_refused(parsed)
        self.received += len(good)
        return good

    def _decode(self, frames: list[bytearray], size: int) -> list[Message]:
        """Whole frames through ``MAVLink.decode`` as ``parse_buffer`` takes them: a frame it
        refuses is ``MAVLink_bad_data`` with its reason, pymavlink's counters move alike."""
        mav, dialect = self.mav, self._dialect
        mav.total_bytes_received += size
        parsed = []
        for frame in frames:
            try:
                msg = mav.decode(frame)
            except dialect.MAVError as reason:
                msg = dialect.MAVLink_bad_data(frame, reason.message)
                mav.total_receive_errors += 1
            mav.total_packets_received += 1
            parsed.append(msg)
        if frames:
            mav.expected_length = _V2_OVERHEAD
        return parsed

    def _count_refused(self, parsed: list[Message]) -> None:
        """Count the refused messages among ``parsed`` by reason."""
        checked = hasattr(self.mav, "signing_rejects")
        for msg in parsed:
            if not isinstance(msg, self._refused):
                continue
            reason = classify(msg)
            if reason == "signature":
                if not is_signed(msg.get_msgbuf()):
                    reason = "unsigned"
                elif checked:
                    continue                           # counted by secure()'s check
                else:
                    reason = "bad_signature"
            if reason is not None:
                self._counts[reason] += 1

    @property
    def counters(self) -> dict[str, int]:
        """Frames refused, by reason (every :data:`PARSE_ERRORS` name present)."""
        out = dict(self._counts)
        for name, n in getattr(self.mav, "signing_rejects", {}).items():
            if name in SIGNING_REJECTS:
                out[name] += n
        return out
