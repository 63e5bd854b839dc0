"""Relaying a message another node sent, under this node's signature: a signing router.

A router between two signed links cannot forward a frame as it came when the links have
different keys: the next link's receiver would refuse its signature. It passes the message on
as its sender sent it (source system, component and sequence number kept; the payload packed
again by pymavlink from the decoded fields), signed with the next link's key, link id and
signing clock, as MAVProxy signs what it passes to its master link once ``signing key`` is set
(https://mavlink.io/en/guide/message_signing.html: the signature covers the header, so the
frame is signed anew, never edited).
"""
from __future__ import annotations

from .ids import Mav, Message


def relay(mav: Mav, msg: Message) -> None:
    """Send ``msg`` through ``mav`` (into its outbox or file) as ``msg``'s sender sent it; signed
    if ``mav`` signs. ``mav``'s own identity and sequence counter are left as they were."""
    own = mav.srcSystem, mav.srcComponent, mav.seq
    mav.srcSystem, mav.srcComponent, mav.seq = msg.get_srcSystem(), msg.get_srcComponent(), msg.get_seq()
    try:
        mav.send(msg)
    finally:
        mav.srcSystem, mav.srcComponent, mav.seq = own
