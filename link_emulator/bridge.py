"""Bridge a real MAVLink endpoint (an external autopilot, e.g. `udpin:0.0.0.0:14550`) into the
SIL, so that the same loss model applies to it as to the simulated vehicles.

Frames from the endpoint are split like a simulated vehicle's: the sensing report parts
(component 158) are grouped per beacon link — link k carries RNG_B<i> of the k-th beacon of the
UAV_A's triple, link 0 also LOCAL_POSITION_NED and HIGHRES_IMU — and go through the link model;
everything else is telemetry on the command link.
"""
from __future__ import annotations

import queue
import select
import threading

from pymavlink import mavutil

from scc.sil import mavlink_map as mm


class PartGrouper:
    """Collects the frames of one UAV_A's sensing report into per-link blobs."""

    NEEDS = ({"range", "velocity", "acceleration"}, {"range"}, {"range"})   # per link k

    def __init__(self, beacon_ids: list[int]) -> None:
        self.beacon_ids = beacon_ids
        self.parts: dict[tuple[int, int], dict[str, bytes]] = {}   # (slot_ms, k) -> kind -> frame

    def link_of(self, part: mm.SensingPart) -> int | None:
        if part.kind != "range":
            return 0
        return self.beacon_ids.index(part.beacon_id) if part.beacon_id in self.beacon_ids else None

    def feed(self, msg) -> tuple[int, bytes] | None:
        """Add one frame; return (k, blob) once link k's part is complete."""
        part = mm.decode_sensing_part(msg)
        k = None if part is None else self.link_of(part)
        if k is None:
            return None
        got = self.parts.setdefault((part.slot_ms, k), {})
        got[part.kind] = msg.get_msgbuf()
        if set(got) < self.NEEDS[k]:
            return None
        del self.parts[(part.slot_ms, k)]
        self.parts = {key: v for key, v in self.parts.items() if key[0] >= part.slot_ms}
        return k, b"".join(got[kind] for kind in ("range", "velocity", "acceleration") if kind in got)


class MavlinkBridge:
    """One external endpoint: a reader thread puts raw datagrams on the emulator's queue."""

    def __init__(self, uav: int, url: str, q: queue.Queue, key: str) -> None:
        self.uav, self.url = uav, url
        self.conn = mavutil.mavlink_connection(url, source_system=mm.CC_SYSTEM_ID)
        self.q, self.key = q, key
        self.pending: list[bytes] = []
        self.mav = mm.make_mav(mm.CC_SYSTEM_ID, mm.CC_COMPONENT_ID)
        threading.Thread(target=self._read, daemon=True, name=f"bridge-{uav}").start()

    def _read(self) -> None:
        while True:
            if not select.select([self.conn.port], [], [], 0.5)[0]:
                continue
            try:
                data = self.conn.recv()            # also registers the peer for replies
            except OSError:
                continue
            if data:
                self.q.put((self.key, bytes(data)))

    def tick(self, slot: int, slot_ms: int, final: bool) -> None:
        """The SIL clock for the endpoint, in order with the commands: SYSTEM_TIME with
        time_boot_ms = slot start, time_unix_usec = 1 on the final tick (else 0)."""
        self.write(mm.pack(self.mav, self.mav.system_time_encode(int(final), slot_ms)))

    def write(self, data: bytes) -> None:
        if not getattr(self.conn, "clients", True):
            self.pending.append(data)              # the peer has not spoken yet
            return
        for d in self.pending:
            self.conn.write(d)
        self.pending = []
        self.conn.write(data)
