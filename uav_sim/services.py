"""The autopilot's small MAVLink services: TIMESYNC answers, and the NAK that tells a ground
station there is no MAVLink FTP here."""
from __future__ import annotations

import struct

from scc.mavlink.ids import Message

from .component import Component

FTP_NAK, FTP_ERR_UNKNOWN_COMMAND = 129, 7    # MAVLink FTP opcode Nak, error UnknownCommand


def on_timesync(core: Component, msg: Message, now: float, wall: float) -> None:
    """TIMESYNC request (tc1 = 0) -> answer tc1 = own time (ns), ts1 echoed."""
    if msg.tc1 != 0:
        return
    own_ns = int((wall - core.telemetry.ident.boot_wall_s) * 1e9)
    core.mav.timesync_send(own_ns, msg.ts1)


def on_ftp(core: Component, msg: Message, now: float, wall: float) -> None:
    """No MAVLink FTP here: every request gets NAK UnknownCommand (the FTP service's answer
    to a command it does not support), so a GCS falls back to the parameter protocol at
    once instead of timing out (https://mavlink.io/en/services/ftp.html)."""
    payload = bytes(msg.payload)
    seq, session, opcode = struct.unpack_from("<HBB", payload)
    core.count("ftp_unsupported")
    reply = struct.pack("<HBBBBBBI", (seq + 1) % 65536, session, FTP_NAK, 1, opcode, 0, 0, 0)
    reply += bytes([FTP_ERR_UNKNOWN_COMMAND])
    reply += bytes(251 - len(reply))
    core.mav.file_transfer_protocol_send(0, msg.get_srcSystem(), msg.get_srcComponent(),
                                         list(reply))
