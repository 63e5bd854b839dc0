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
        self._counts: dict[str, int] = {name: 0 for name in PARSE_ERRORS}
        self.received = 0

    def feed(self, data: bytes) -> list[Message]:
        """Parse ``data``; return the good messages in order, count the rest."""
        mav = self.mav
        try:
            parsed = mav.parse_buffer(bytes(data)) or []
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
