"""MAVLink over Zenoh: a pymavlink connection whose wire is the CC's link to one vehicle.

:class:`MavZenoh` is to Zenoh what ``mavutil.mavudp`` is to a UDP socket: a ``mavutil.mavfile``
whose datagrams go to its owner's sender (the CC puts them, with the other vehicles' datagrams,
in a :class:`~scc.bus.protocol.LinkBundle` on ``cc/tx``). Everything above the wire is
pymavlink's: framing, sequence numbers, loss accounting per sender (``mav_loss``,
``packet_loss()``), message state (``messages``, ``flightmode``), MAVLink 2 signing.

Sending. ``link.mav.<message>_send(...)`` packs into the link's :class:`~scc.mavlink.outbox.Outbox`;
:meth:`MavZenoh.flush` sends what was packed since the last flush as one datagram (frames
produced together go out together, as a radio modem packs them). :meth:`MavZenoh.write` sends a
frame packed elsewhere (a ground station's) as it is.

Receiving. A link is fed by its owner (:meth:`MavZenoh.push`, or :meth:`MavZenoh.messages`
directly), which lets a process with hundreds of links take every sample from one queue in
arrival order and hand each datagram to its link. :meth:`MavZenoh.messages` parses one datagram
(a Zenoh sample holds whole frames) with the link's :class:`~scc.mavlink.receive.Receiver`:
refusals counted in :attr:`MavZenoh.counters` by reason; it never raises on garbage.
"""
from __future__ import annotations

import collections
import time
from collections.abc import Callable

from pymavlink import mavutil

from .ids import Message
from .node import make_mav
from .outbox import Outbox
from .receive import Receiver

Sender = Callable[[bytes, "bytes | None"], None]
"""Where a link's datagrams go: ``send(frames, attachment)``."""


class MavZenoh(mavutil.mavfile):
    """A MAVLink 2 connection named ``name`` whose datagrams go to ``send``.

    Args:
        send: called with every datagram sent (and its attachment).
        name: the link's name (pymavlink's ``address``), e.g. ``zenoh:cc/tx#7``.
        source_system, source_component: this end's MAVLink ids.
        attachment: bytes sent with every datagram unless one is given (e.g. a slot).
    """

    def __init__(self, send: Sender, name: str, *, source_system: int, source_component: int,
                 attachment: bytes | None = None) -> None:
        self._send = send
        self.attachment = attachment
        self._inbox: collections.deque[bytes] = collections.deque()
        super().__init__(None, name, source_system=source_system,
                         source_component=source_component)
        # MAVLink 2 from the first frame, whatever dialect mavutil was imported with
        self.outbox = Outbox()
        self.mav = make_mav(source_system, source_component, self.outbox)
        self.receiver = Receiver(self.mav)
        self.WIRE_PROTOCOL_VERSION = "2.0"
        self.first_byte = False

    # --- sending ---------------------------------------------------------------------------
    def flush(self, attachment: bytes | None = None) -> list[bytes]:
        """Send the frames packed since the last flush as one datagram (with ``attachment``,
        else the link's); returns them (nothing is sent if there are none)."""
        frames = self.outbox.take()
        if frames:
            self._send(b"".join(frames), self.attachment if attachment is None else attachment)
        return frames

    def write(self, buf: bytes) -> None:
        """Send frames packed elsewhere as one datagram, as they are."""
        self._send(bytes(buf), self.attachment)

    def write_with(self, buf: bytes, attachment: bytes | None) -> None:
        """Send frames with this attachment (e.g. the radio's marker of a sensing request)."""
        self._send(bytes(buf), attachment)

    # --- mavfile transport -------------------------------------------------------------------
    def push(self, data: bytes) -> None:
        """Hand one received datagram (a Zenoh sample's payload) to this link."""
        self._inbox.append(bytes(data))

    def recv(self, n: int | None = None) -> bytes:
        """The next received datagram, b"" when none is waiting."""
        try:
            return self._inbox.popleft()
        except IndexError:
            return b""

    def select(self, timeout: float) -> bool:
        """True if a datagram is waiting (pymavlink's blocking helpers poll through this)."""
        if not self._inbox:
            time.sleep(min(timeout, 0.01))
        return bool(self._inbox)

    def close(self) -> None:
        """Nothing to release: the bus belongs to the process."""

    # --- parsing -------------------------------------------------------------------------
    def messages(self, data: bytes) -> list[Message]:
        """Parse one datagram; return its good messages (post-processed like ``recv_msg``).

        Refusals are counted in :attr:`counters`; bytes left after the datagram are a truncated
        frame, dropped and counted as ``bad_frame``.
        """
        good = self.receiver.feed(data)
        for msg in good:
            self.post_message(msg)
        return good

    @property
    def counters(self) -> dict[str, int]:
        """Frames refused on this link, by reason (every PARSE_ERRORS name present)."""
        return self.receiver.counters

    def drain(self) -> list[Message]:
        """Parse every datagram received so far (see :meth:`messages`)."""
        out = []
        while self._inbox:
            out.extend(self.messages(self._inbox.popleft()))
        return out
