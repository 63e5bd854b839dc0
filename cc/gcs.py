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

from scc.sil import mavlink_map as mm
from scc.sil.mavzenoh import classify

_SCHEMES = ("udpout:", "udpin:", "tcp:", "tcpin:", "udpbcast:")


class GcsError(ValueError):
    """The --gcs endpoint is unusable; the message names it."""


class GcsOutput:
    """One ground-station endpoint; ``route(frame, target_system)`` delivers what it sends."""

    def __init__(self, url: str, route: Callable[[bytes, int], None]) -> None:
        if not url.startswith(_SCHEMES):
            raise GcsError(f"--gcs {url!r}: expected one of {', '.join(_SCHEMES)}HOST:PORT")
        try:
            self.conn = mavutil.mavlink_connection(url, source_system=mm.CC_SYSTEM_ID,
                                                   source_component=mm.CC_COMPONENT_ID)
        except (OSError, ValueError) as err:
            raise GcsError(f"--gcs {url}: cannot open: {err}") from None
        self.url, self.route = url, route
        self.mav = mm.make_mav(mm.CC_SYSTEM_ID, mm.CC_COMPONENT_ID)
        self.counts: Counter = Counter()
        self._lock = threading.Lock()
        threading.Thread(target=self._read, daemon=True, name="gcs-in").start()

    def forward(self, msg: mm.Message) -> None:
        """Forward one frame a vehicle sent (not the payload's report parts)."""
        if msg.get_srcComponent() == mm.SENSING_COMPONENT_ID:
            return
        self._write(msg.get_msgbuf())
        self.counts["to_gcs"] += 1

    def heartbeat(self) -> None:
        """The CC's own HEARTBEAT, as a ground station's."""
        self._write(mm.pack(self.mav, self.mav.heartbeat_encode(
            mavutil.mavlink.MAV_TYPE_GCS, mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0,
            mavutil.mavlink.MAV_STATE_ACTIVE)))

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
            if not data:
                continue
            try:
                msgs = self.conn.mav.parse_buffer(bytes(data)) or []
            except Exception:  # noqa: BLE001 - whatever a GCS sends never stops the CC
                self.counts["from_gcs_bad"] += 1
                continue
            for msg in msgs:
                if classify(msg) is not None:
                    self.counts["from_gcs_bad"] += 1
                    continue
                self.counts["from_gcs"] += 1
                self.route(bytes(msg.get_msgbuf()), int(getattr(msg, "target_system", 0)))
