"""The CC's ground-station output (``scc sil --gcs URL``), as MAVProxy's ``--out`` is.

Every frame a vehicle's link delivers to the CC (the autopilots' telemetry: HEARTBEAT,
positions, STATUSTEXT, ACKs, parameters ...) is forwarded as it came, signature and sequence
number intact, to one MAVLink endpoint where QGroundControl, MAVProxy or Mission Planner
listens, together with the CC's own HEARTBEAT (MAV_TYPE_GCS, 1 Hz, its own sequence counter on
this link). The ranging payload's report parts are radio data for the CC, not telemetry: they
are not forwarded.

Frames the ground station sends back are routed like MAVProxy routes them: by
``target_system`` to every link whose vehicle has that system id (0: to all). A GCS tells
vehicles apart by system id, so vehicles sharing one (several SITLs at their default 1) show as
one vehicle there; give them distinct ids (``SYSID_THISMAV`` / ``MAV_SYS_ID``) to see them apart.

With MAVLink signing on, this link is signed with the run's one ground-station key
(:meth:`scc.mavlink.signing.KeyRing.gcs_key`, the passphrase in ``<out>/secrets/gcs-passphrase``
that MAVProxy's ``signing key`` or QGroundControl's signing page takes): what the GCS sends is
accepted only validly signed and fresh, refusals counted by reason (``from_gcs_unsigned``,
``from_gcs_bad_signature``, ``from_gcs_replayed``, ...; a frame for a system id no vehicle has
is ``from_gcs_no_vehicle``), and the CC passes it on signed with the addressed vehicle's own
key (:func:`scc.mavlink.relay.relay`), as MAVProxy signs what it passes to its master link.
SETUP_SIGNING from the GCS is never passed on (``from_gcs_setup_signing``): the run's keys are
the run's. What the vehicles send reaches the GCS signed with the ground-station key (source,
sequence number and content as they came).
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
from scc.mavlink.relay import relay
from scc.mavlink.signing import secure

_SCHEMES = ("udpout:", "udpin:", "tcp:", "tcpin:", "udpbcast:")


class GcsError(ValueError):
    """The --gcs endpoint is unusable; the message names it."""


class GcsOutput:
    """One ground-station endpoint; ``route(msg, target_system)`` delivers what it sends to the
    vehicles and returns how many it went to. With ``key`` the link is signed (see above)."""

    def __init__(self, url: str, route: Callable[[Message, int], int],
                 key: bytes | None = None) -> None:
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
        self.signed = key is not None
        if key is not None:
            self.node.sign(key)
            secure(self.receiver.mav, key)
        self.counts: Counter = Counter()
        self._lock = threading.Lock()
        threading.Thread(target=self._read, daemon=True, name="gcs-in").start()

    def forward(self, msg: Message) -> None:
        """Forward one frame a vehicle sent (not the payload's report parts)."""
        if msg.get_srcComponent() == SENSING_COMPONENT_ID:
            return
        if self.signed:
            with self._lock:
                relay(self.node.mav, msg)
                data = self.node.take_bytes()
        else:
            data = msg.get_msgbuf()
        self._write(data)
        self.counts["to_gcs"] += 1

    def heartbeat(self) -> None:
        """The CC's own HEARTBEAT, as a ground station's (its own sequence counter)."""
        with self._lock:
            send_gcs_heartbeat(self.node.mav)
            data = self.node.take_bytes()
        self._write(data)

    def _write(self, data: bytes) -> None:
        with self._lock:
            try:
                self.conn.write(bytes(data))
            except OSError:
                self.counts["write_error"] += 1

    def _read(self) -> None:
        sock = getattr(self.conn, "port", None)
        while sock is not None:
            try:
                if not select.select([sock], [], [], 0.5)[0]:
                    continue
            except (OSError, ValueError):            # the connection was closed: done
                return
            try:
                data = self.conn.recv()
            except OSError:
                continue
            if data:
                self._route(bytes(data))

    def _route(self, data: bytes) -> None:
        """Route the good frames of ``data`` (whatever a GCS sends never stops the CC)."""
        for msg in self.receiver.feed(data):
            if msg.get_type() == "SETUP_SIGNING":
                self.counts["from_gcs_setup_signing"] += 1
                continue
            self.counts["from_gcs"] += 1
            if not self.route(msg, int(getattr(msg, "target_system", 0))):
                self.counts["from_gcs_no_vehicle"] += 1
        for reason, n in self.receiver.counters.items():
            if n:
                self.counts[f"from_gcs_{reason}"] = n
