"""MAVLink over Zenoh: a pymavlink connection whose wire is the CC's link to one vehicle.

:class:`MavZenoh` is to Zenoh what ``mavutil.mavudp`` is to a UDP socket: a
``mavutil.mavfile`` whose ``write`` hands each datagram to its owner's sender (the CC puts it,
with the other vehicles' datagrams, in a :class:`~scc.sil.protocol.LinkBundle` on ``cc/tx``)
and whose ``recv`` returns the next datagram received for its vehicle. Everything above the wire is pymavlink's:
framing, sequence numbers (one counter per link and (system, component), as the MAVLink C
library keeps one per channel), loss accounting per sender (``mav_loss``, ``packet_loss()``),
message state (``messages``, ``flightmode``), MAVLink 2 signing (``setup_signing``). The CC,
the simulated vehicles and the bridge all speak MAVLink through it; the link emulator in
between only moves the bytes by key and never parses them.

Receiving. A link is fed by its owner (:meth:`MavZenoh.push`, or :meth:`MavZenoh.messages`
directly), which lets a process with hundreds of links take every sample from one queue in
arrival order and hand each datagram to its link. :meth:`MavZenoh.messages` parses
one datagram (a Zenoh sample holds whole frames) into good messages and counts the rest in
``counters`` by reason (``bad_crc``, ``unsigned``, ``bad_signature``, ``replayed``,
``unknown_id``, ``bad_frame``; the signing ones only on a link set up with
:func:`scc.sil.signing.secure`); it never raises on garbage.
"""
from __future__ import annotations

import collections
import time
from collections.abc import Callable

from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from .signing import is_signed

Sender = Callable[[bytes, "bytes | None"], None]
"""Where a link's datagrams go: ``send(frames, attachment)``."""

PARSE_ERRORS = ("bad_crc", "unsigned", "bad_signature", "replayed", "unknown_id", "bad_frame")
_REASONS = (("invalid MAVLink CRC", "bad_crc"), ("Invalid signature", "signature"))
_HEADER_V1 = mavlink2.HEADER_LEN_V1 + 2


def classify(msg: mavlink2.MAVLink_message) -> str | None:
    """The parse error ``msg`` stands for, None for a good message: ``bad_crc``,
    ``signature`` (refused by signing), ``unknown_id`` or ``bad_frame``."""
    if isinstance(msg, mavlink2.MAVLink_unknown):
        return "unknown_id"
    if isinstance(msg, mavlink2.MAVLink_bad_data):
        reason = str(msg.reason)
        return next((name for prefix, name in _REASONS if reason.startswith(prefix)), "bad_frame")
    return None


class MavZenoh(mavutil.mavfile):
    """A MAVLink 2 connection named ``name`` whose datagrams go to ``send``.

    Args:
        send: called with every datagram written (and ``attachment``).
        name: the link's name (pymavlink's ``address``), e.g. ``zenoh:cc/tx#7``.
        source_system, source_component: this end's MAVLink ids.
        attachment: bytes sent with every datagram (e.g. the slot of a request).
    """

    def __init__(self, send: Sender, name: str, *, source_system: int, source_component: int,
                 attachment: bytes | None = None) -> None:
        self._send = send
        self.attachment = attachment
        self._inbox: collections.deque[bytes] = collections.deque()
        super().__init__(None, name, source_system=source_system,
                         source_component=source_component)
        # MAVLink 2 from the first frame, whatever dialect mavutil was imported with
        self.mav = mavlink2.MAVLink(self, srcSystem=source_system, srcComponent=source_component)
        self.mav.robust_parsing = True
        self.WIRE_PROTOCOL_VERSION = "2.0"
        self.first_byte = False
        self._counts: dict[str, int] = {reason: 0 for reason in PARSE_ERRORS}

    # --- mavfile transport ---------------------------------------------------------------
    def push(self, data: bytes) -> None:
        """Hand one received datagram (a Zenoh sample's payload) to this link."""
        self._inbox.append(bytes(data))

    def recv(self, n: int | None = None) -> bytes:
        """The next received datagram, b"" when none is waiting."""
        try:
            return self._inbox.popleft()
        except IndexError:
            return b""

    def write(self, buf: bytes) -> None:
        """Send one frame (or several concatenated) as one datagram."""
        self._send(bytes(buf), self.attachment)

    def write_with(self, buf: bytes, attachment: bytes | None) -> None:
        """Send frames with this attachment (e.g. the radio's marker of a sensing request)."""
        self._send(bytes(buf), attachment)

    def select(self, timeout: float) -> bool:
        """True if a datagram is waiting (pymavlink's blocking helpers poll through this)."""
        if not self._inbox:
            time.sleep(min(timeout, 0.01))
        return bool(self._inbox)

    def close(self) -> None:
        """Nothing to release: the bus belongs to the process."""

    # --- parsing -------------------------------------------------------------------------
    def messages(self, data: bytes) -> list[mavlink2.MAVLink_message]:
        """Parse one datagram; return its good messages (post-processed like ``recv_msg``).

        Parse errors are counted in :attr:`counters`. A datagram holds whole frames, so bytes
        left in the parser afterwards are a truncated frame: dropped and counted as
        ``bad_frame`` so that they cannot swallow the next datagram.
        """
        try:
            parsed = self.mav.parse_buffer(bytes(data)) or []
        except Exception:  # noqa: BLE001 - hostile input must never take the process down
            parsed = []
            self._counts["bad_frame"] += 1
        if self.mav.buf_len() > 0:
            self._counts["bad_frame"] += 1
            self._reset_parser()
        good = []
        for msg in parsed:
            reason = classify(msg)
            if reason == "signature":
                if not is_signed(msg.get_msgbuf()):
                    self._counts["unsigned"] += 1      # signed ones: counted by the check
                continue
            if reason is not None:
                self._counts[reason] += 1
                continue
            self.post_message(msg)
            good.append(msg)
        return good

    @property
    def counters(self) -> dict[str, int]:
        """Frames rejected on this link, by reason (every PARSE_ERRORS name present)."""
        out = dict(self._counts)
        for name, n in getattr(self.mav, "signing_rejects", {}).items():
            if name != "unsigned":
                out[name] += n
        return out

    def drain(self) -> list[mavlink2.MAVLink_message]:
        """Parse every datagram received so far (see :meth:`messages`)."""
        out = []
        while self._inbox:
            out.extend(self.messages(self._inbox.popleft()))
        return out

    def _reset_parser(self) -> None:
        """Drop a partial frame, keeping the parser (and its signing state)."""
        self.mav.buf = bytearray()
        self.mav.buf_index = 0
        self.mav.expected_length = _HEADER_V1
