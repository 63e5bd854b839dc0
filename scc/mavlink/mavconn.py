"""MAVLink over UDP and TCP: pymavlink's own connections (``mavutil.mavudp``, ``mavtcp``,
``mavtcpin``), read so that a node always gets whole frames (a vehicle's ``--mavlink URL``).

A UDP datagram holds whole frames and is handed over as it came (the autopilot counts any
garbage in it); a TCP byte stream is cut into frames by pymavlink first, since one read may end
in the middle of a frame. A ``tcpin:`` endpoint waits on its listening socket until a peer
connects.
"""
from __future__ import annotations

from pymavlink import mavutil

READ_BYTES = 65536


def socket_of(conn):
    """What to wait on: the connection's socket, or a tcpin's listening one until a peer connects."""
    port = getattr(conn, "port", None)
    return port if port is not None else conn.listen


def read_frames(conn) -> list[bytes]:
    """What the connection has received: datagrams as they came, a stream cut into frames."""
    data = conn.recv(READ_BYTES)
    if not data:
        return []
    if not isinstance(conn, (mavutil.mavtcp, mavutil.mavtcpin)):
        return [bytes(data)]
    try:
        return [bytes(m.get_msgbuf()) for m in conn.mav.parse_buffer(bytes(data)) or []]
    except Exception:  # noqa: BLE001 - garbage on the wire never stops the vehicle
        return []


def write_frames(conn, frames: list[bytes]) -> None:
    """Send frames; dropped while a udpin/tcpin endpoint has no peer yet."""
    for frame in frames:
        try:
            conn.write(frame)
        except OSError:
            pass
