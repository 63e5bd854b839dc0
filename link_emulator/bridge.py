"""`python -m link_emulator.bridge --config CFG --connect ROUTER --uav J --mavlink URL`

Carries one real MAVLink endpoint (an external autopilot, e.g. ArduPilot SITL on
``udpin:0.0.0.0:14550``) into the SIL on the vehicle side of the radio: frames from the endpoint
are published on UAV_A J's uplink key ``uav/J/tx``, frames the radio delivers on ``uav/J/rx``
are written to the endpoint, so the same loss model applies to it as to a simulated vehicle and
the CC tells it apart from the others by its link, whatever its system id.

URLs are pymavlink's: ``udpin:HOST:PORT`` (wait for the endpoint to send first; its address is
then pinned and datagrams from any other address are dropped and counted), ``udpout:HOST:PORT``
(send to the endpoint from the start), ``tcp:HOST:PORT`` (connect), ``tcpin:HOST:PORT`` (accept
one connection). Frames are cut with pymavlink (:class:`scc.mavlink.receive.Receiver`; a TCP byte
stream keeps partial frames for the next read), so every Zenoh sample holds one whole frame. The bridge forwards frames as they are (signatures intact: signing is end to end
between the CC and the vehicle) and never answers anything itself.
"""
from __future__ import annotations

import queue
import select
import socket
import sys
import threading
import time
from collections import Counter

import numpy as np
from pymavlink import mavutil

from scc.mavlink.geodesy import Origin
from scc.mavlink.node import make_mav
from scc.mavlink.receive import Receiver
from scc.mavlink.truth import ground_truth
from scc.bus import protocol
from scc.node import ProcessError, freeze_heap, parser, run_main, setup
from scc.bus.session import Sample

SCHEMES = ("udpin:", "udpout:", "tcp:", "tcpin:")


CONNECT_TIMEOUT_S = 60.0
"""How long ``tcp:`` keeps trying to reach an endpoint that is not listening yet."""


def open_endpoint(url: str, timeout_s: float = CONNECT_TIMEOUT_S):
    """The pymavlink connection for ``url``; ProcessError naming the URL if it cannot open.
    A ``tcp:`` endpoint that refuses is tried again (an autopilot may still be booting)."""
    if not url.startswith(SCHEMES):
        raise ProcessError(f"--mavlink {url!r}: expected one of {', '.join(SCHEMES)}HOST:PORT")
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            return mavutil.mavlink_connection(url, source_system=255, source_component=0, retries=0)
        except ConnectionRefusedError as err:
            if not url.startswith("tcp:") or time.monotonic() > deadline:
                raise ProcessError(f"--mavlink {url}: cannot open: {err}") from None
            time.sleep(0.5)
        except (OSError, ValueError) as err:
            raise ProcessError(f"--mavlink {url}: cannot open: {err}") from None


class Endpoint:
    """One MAVLink endpoint: frames in on a reader thread (into ``inbox``), frames out."""

    def __init__(self, url: str, inbox: queue.Queue, key: str) -> None:
        self.url = url
        self.conn = open_endpoint(url)
        self.udp = url.startswith(("udpin:", "udpout:"))
        self.server = url.startswith("udpin:")
        self.peer: tuple[str, int] | None = None
        self.counts: Counter = Counter()
        # frames of ids the dialect does not know are forwarded too (the CC counts them)
        self.receiver = Receiver(make_mav(255, 0), datagram=self.udp, keep_unknown=True)
        self.inbox, self.key = inbox, key
        threading.Thread(target=self._read, daemon=True, name=f"endpoint {url}").start()

    def _socket(self):
        if isinstance(self.conn, mavutil.mavtcpin) and self.conn.port is None:
            return self.conn.listen
        return self.conn.port

    def _read(self) -> None:
        while True:
            sock = self._socket()
            if sock is None or not select.select([sock], [], [], 0.5)[0]:
                continue
            try:
                data = self._receive()
            except OSError:
                self.counts["read_error"] += 1
                continue
            if data:
                self._frame(data)

    def _receive(self) -> bytes:
        if not self.udp:
            return bytes(self.conn.recv() or b"")
        data, addr = self.conn.port.recvfrom(65535)
        if self.server:
            if self.peer is None:
                self.peer = addr                   # the first sender is the endpoint: pinned
                self.conn.clients = {addr}
                self.conn.clients_last_alive = {addr: 0.0}
            elif addr != self.peer:
                self.counts["foreign_peer"] += 1
                return b""
        return data

    def _frame(self, data: bytes) -> None:
        """Split received bytes into whole frames with pymavlink and queue them."""
        for msg in self.receiver.feed(data):
            self.counts["from_endpoint"] += 1
            self.inbox.put(Sample(self.key, bytes(msg.get_msgbuf()), None))

    def summary(self) -> dict[str, int]:
        """What the endpoint moved and refused, by name (refusals only when there were some)."""
        refused = {name: n for name, n in self.receiver.counters.items() if n}
        return {**self.counts, **refused}

    def write(self, data: bytes) -> None:
        """Send frames to the endpoint (dropped and counted while a udpin peer is unknown)."""
        if self.server and self.peer is None:
            self.counts["no_peer_yet"] += 1
            return
        try:
            self.conn.write(data)
            self.counts["to_endpoint"] += 1
        except (OSError, socket.error):
            self.counts["write_error"] += 1


class TruthTap:
    """The endpoint's ground truth (SIM_STATE from ArduPilot SITL, HIL_STATE_QUATERNION from PX4
    SITL) as the paper's state x of UAV_A j relative to its hovering point, for the evaluator
    and the ranging payload (``--truth``). A real autopilot in a real aircraft has no such
    stream: there the payload would range for real and no evaluator would run."""

    def __init__(self, world, j: int) -> None:
        self.origin = Origin.of(world.scenario)
        self.hp = world.hps[j - 1]
        self.receiver = Receiver(make_mav(255, 0))
        self.latest: np.ndarray | None = None

    def feed(self, frame: bytes) -> None:
        for msg in self.receiver.feed(frame):
            gt = ground_truth(msg, self.origin)
            if gt is not None:
                self.latest = np.array([gt.north_m - self.hp[0], gt.east_m - self.hp[1],
                                        gt.vn, gt.ve, gt.an, gt.ae])


def serve(args):
    ctx = setup("bridge", args)
    j = int(args.uav)
    if not 1 <= j <= ctx.world.n_uav:
        raise ProcessError(f"--uav {j}: the scenario has UAV_A 1..{ctx.world.n_uav}")
    k, bus = ctx.keys, ctx.bus
    q: queue.SimpleQueue = queue.SimpleQueue()
    endpoint = Endpoint(args.mavlink, q, "endpoint")
    tap = TruthTap(ctx.world, j) if args.truth else None
    bus.subscribe_queue(k.uav_rx(j), q)
    bus.subscribe_queue(k.clock_air(), q)
    freeze_heap()
    print(f"bridge UAV_A {j} <-> {args.mavlink} ready", file=sys.stderr, flush=True)
    while True:
        key, data, _ = q.get()
        if key == "endpoint":
            bus.put(k.uav_tx(j), data)
            if tap is not None:
                tap.feed(data)
        elif key == k.uav_rx(j):
            endpoint.write(data)
        else:
            try:
                tick = protocol.Tick.decode(data, key)
            except protocol.ProtocolError:
                continue
            if tap is not None and tick.sub == 0 and tick.slot >= 0 and tap.latest is not None:
                bus.put(k.truth(j), protocol.Truth(tick.slot, tap.latest).encode())
            if tick.final:
                print(f"bridge UAV_A {j}: {endpoint.summary()}", file=sys.stderr, flush=True)
                return ctx


def main(argv: list[str] | None = None) -> int:
    ap = parser("link_emulator.bridge")
    ap.add_argument("--uav", required=True, type=int, help="the UAV_A this endpoint flies")
    ap.add_argument("--mavlink", required=True, help="the endpoint, e.g. udpin:0.0.0.0:14550")
    ap.add_argument("--truth", action="store_true",
                    help="publish the endpoint's SITL ground truth as UAV_A J's truth")
    args = ap.parse_args(argv)
    return run_main("bridge", lambda: serve(args))


if __name__ == "__main__":
    sys.exit(main())
