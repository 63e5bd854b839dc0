"""The CC's ground-station output (``scc sil --gcs URL``), as MAVProxy's ``--out`` is.

Every frame a vehicle's link delivers to the CC (the autopilots' telemetry: HEARTBEAT,
positions, STATUSTEXT, ACKs, parameters ...) is forwarded as it came, signature and sequence
number intact, to one MAVLink endpoint where QGroundControl, MAVProxy or Mission Planner
listens, together with the CC's own HEARTBEAT (MAV_TYPE_GCS, 1 Hz, its own sequence counter on
this link). The ranging payload's report parts are radio data for the CC, not telemetry: they
are not forwarded.

Frames the ground station sends back are routed like MAVProxy routes them: by
``target_system`` to every link whose vehicle has that system id (0: to all), as they came.
With MAVLink signing on, a ground station without a vehicle's key is refused by the vehicle
(and counted there): signing is end to end. A GCS tells vehicles apart by system id, so
vehicles sharing one (several SITLs at their default 1) show as one vehicle there; give them
distinct ids (``SYSID_THISMAV`` / ``MAV_SYS_ID``) to see them apart.
"""
from __future__ import annotations

import select
import threading
from collections import Counter
from collections.abc import Callable

from pymavlink import mavutil

from scc.mavlink.heartbeat import send_gcs_heartbeat
from scc.mavlink.ids import CC_COMPONENT_ID, CC_SYSTEM_ID, SENSING_COMPONENT_ID, Message
from scc.mavlink.node import Node, make_mav
from scc.mavlink.receive import Receiver

_SCHEMES = ("udpout:", "udpin:", "tcp:", "tcpin:", "udpbcast:")


class GcsError(ValueError):
    """The --gcs endpoint is unusable; the message names it."""


class GcsOutput:
    """One ground-station endpoint; ``route(frame, target_system)`` delivers what it sends."""

    def __init__(self, url: str, route: Callable[[bytes, int], None]) -> None:
        if not url.startswith(_SCHEMES):
            raise GcsError(f"--gcs {url!r}: expected one of {', '.join(_SCHEMES)}HOST:PORT")
        try:
            self.conn = mavutil.mavlink_connection(url, source_system=CC_SYSTEM_ID,
                                                   source_component=CC_COMPONENT_ID)
        except (OSError, ValueError) as err:
            raise GcsError(f"--gcs {url}: cannot open: {err}") from None
        self.url, self.route = url, route
        self.node = Node(CC_SYSTEM_ID, CC_COMPONENT_ID)   # MAVLink 2, whatever mavutil's dialect
        # what the GCS sends, parsed on the reader thread with a MAVLink object of its own (a byte
        # stream over TCP: partial frames wait for the next read)
        self.receiver = Receiver(make_mav(CC_SYSTEM_ID, CC_COMPONENT_ID), datagram=False)
        self.counts: Counter = Counter()
        self._lock = threading.Lock()
        threading.Thread(target=self._read, daemon=True, name="gcs-in").start()

    def forward(self, msg: Message) -> None:
        """Forward one frame a vehicle sent (not the payload's report parts)."""
        if msg.get_srcComponent() == SENSING_COMPONENT_ID:
            return
        self._write(msg.get_msgbuf())
        self.counts["to_gcs"] += 1

    def heartbeat(self) -> None:
        """The CC's own HEARTBEAT, as a ground station's (its own sequence counter)."""
        send_gcs_heartbeat(self.node.mav)
        self._write(self.node.take_bytes())

    def _write(self, data: bytes) -> None:
        with self._lock:
            try:
                self.conn.write(bytes(data))
            except OSError:
                self.counts["write_error"] += 1

    def _read(self) -> None:
        sock = getattr(self.conn, "port", None)
        while sock is not None:
            if not select.select([sock], [], [], 0.5)[0]:
                continue
            try:
                data = self.conn.recv()
            except OSError:
                continue
            if data:
                self._route(bytes(data))

    def _route(self, data: bytes) -> None:
        """Route the good frames of ``data`` (whatever a GCS sends never stops the CC)."""
        for msg in self.receiver.feed(data):
            self.counts["from_gcs"] += 1
            self.route(bytes(msg.get_msgbuf()), int(getattr(msg, "target_system", 0)))
        bad = sum(self.receiver.counters.values())
        if bad:
            self.counts["from_gcs_bad"] = bad
