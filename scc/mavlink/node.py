"""A MAVLink node: one pymavlink ``MAVLink`` object (MAVLink 2, robust parsing) that packs into
an :class:`~scc.mavlink.outbox.Outbox` and parses through a
:class:`~scc.mavlink.receive.Receiver`, optionally signed.

Sending is pymavlink's: ``node.mav.<message>_send(...)`` (or the senders of
:mod:`scc.mavlink.commands`, :mod:`~scc.mavlink.setpoints`, ... which call them); the caller
then takes the frames (:meth:`Node.take`) and moves them over its transport. Packing and parsing
share the object, as in pymavlink's ``mavutil`` connections: a received signature's timestamp
moves this node's own signing clock forward, as the MAVLink C library does.
"""
from __future__ import annotations

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from .fields import check_int_range
from .ids import Mav, Message
from .outbox import Outbox
from .receive import Receiver
from .signing import secure


def make_mav(system_id: int, component_id: int, file=None) -> Mav:
    """A MAVLink 2 packer/parser for ``(system_id, component_id)`` with robust parsing on,
    writing to ``file`` (a new :class:`Outbox` if None)."""
    check_int_range("system_id", system_id, 1, 255)
    check_int_range("component_id", component_id, 0, 255)
    mav = mavlink2.MAVLink(Outbox() if file is None else file, srcSystem=system_id,
                           srcComponent=component_id)
    mav.robust_parsing = True
    return mav


class Node:
    """MAVLink component ``(system_id, component_id)``: :attr:`mav` sends into :attr:`outbox`,
    :attr:`receiver` parses with the same object.

    Args:
        datagram: each fed ``bytes`` holds whole frames (Zenoh, UDP); False for a byte stream.
    """

    def __init__(self, system_id: int, component_id: int, *, datagram: bool = True) -> None:
        self.outbox = Outbox()
        self.mav = make_mav(system_id, component_id, self.outbox)
        self.receiver = Receiver(self.mav, datagram=datagram)

    def sign(self, key: bytes, link_id: int = 0) -> None:
        """MAVLink 2 signing with ``key``: sign what is sent, accept only validly signed frames."""
        secure(self.mav, key, link_id)

    def take(self) -> list[bytes]:
        """The frames sent since the last take, in order."""
        return self.outbox.take()

    def take_bytes(self) -> bytes:
        """The frames sent since the last take, as one datagram."""
        return self.outbox.take_bytes()

    def parse(self, data: bytes) -> list[Message]:
        """The good messages of ``data`` (refusals counted in :attr:`counters`)."""
        return self.receiver.feed(data)

    @property
    def counters(self) -> dict[str, int]:
        """Frames refused by the receiver, by reason."""
        return self.receiver.counters
