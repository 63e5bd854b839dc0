"""The ranging payload of a UAV_A: TWR to its three UAV_B and its onboard sensors (eq. 2, 8).

The payload is its own MAVLink component (:data:`~scc.mavlink.ids.SENSING_COMPONENT_ID`
= 158, MAV_COMP_ID_PERIPHERAL) of the vehicle's system, apart from the autopilot (component
1), so that a real autopilot can fly the UAV_A while the payload keeps ranging. It reads the
vehicle's true state (in the SIL the simulated truth; next to a real SITL the ground truth that
the bridge publishes on the vehicle's truth key) and measures every slot with its own sensor
noise stream (``sensor_noise/uavJ``, drawn every slot whatever happens, so the numbers are the
batch engine's).

The CC asks for a report with COMMAND_LONG MAV_CMD_REQUEST_MESSAGE, param1 = 251
(NAMED_VALUE_FLOAT, the range message), param2 = slot_ms, addressed to (sysid, 158); the
payload answers COMMAND_ACK at once and sends the report of that slot as soon as it has
measured it (a request that overtook the clock waits for its slot; requests for a slot already
left behind are refused). The report travels over the three beacon links (the UAV_B relay it to
their BS), one part per link k, not over the autopilot's link: :meth:`RangingPayload.report`
builds the parts (:func:`scc.mavlink.ranging.report_parts`), :meth:`RangingPayload.publish_report` puts them in one message on the beacon
links' key ``uav/j/sense``, the slot in the attachment.
"""
from __future__ import annotations

from collections import Counter

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from scc import streams
from scc.mavlink.commands import decode_sensing_request, send_command_ack
from scc.mavlink.ids import BROADCAST_ID, SENSING_COMPONENT_ID
from scc.mavlink.node import Node
from scc.mavlink.ranging import report_parts
from scc.bus import protocol
from scc.slot import vehicle_sense
from scc.world import World

REQUEST_REASONS = ("request_accepted", "request_late", "request_bad_param", "request_duplicate",
                   "bad_input")


class RangingPayload:
    """The ranging payload of UAV_A ``uav`` (1-based), MAVLink system ``sysid``, component 158."""

    def __init__(self, world: World, uav: int, seed: int, sysid: int | None) -> None:
        """``sysid``: the vehicle's system id; None next to an external autopilot whose id is
        not configured (its link tells it apart: every request on it is for this payload)."""
        self.world, self.uav, self.j, self.sysid = world, uav, uav - 1, sysid
        own = sysid if sysid is not None else ((uav - 1) % 254) + 1
        self.node = Node(own, SENSING_COMPONENT_ID)
        self.sensor = streams.sensor_noise(seed, uav)
        self.beacon_ids = [int(b) + 1 for b in world.triples[self.j]]
        self.slot = -1
        self.ranges = np.zeros(3)
        self.kin = np.zeros(4)
        self.requested: set[int] = set()           # slot_ms of requests not served yet
        self.counts: Counter = Counter({r: 0 for r in REQUEST_REASONS})

    def sign_with(self, key: bytes) -> None:
        """MAVLink 2 signing: sign the reports and ACKs, accept only signed requests."""
        self.node.sign(key)

    @property
    def mav(self):
        """The payload's pymavlink MAVLink object (packer and parser)."""
        return self.node.mav

    @property
    def counters(self) -> dict[str, int]:
        """Its requests by outcome, and the frames its parser refused by reason (``payload_``
        before the name: the autopilot parses the same datagrams and counts them too)."""
        return {**self.counts, **{f"payload_{name}": n for name, n in self.node.counters.items()}}

    @property
    def slot_ms_now(self) -> int:
        return self.slot_ms(self.slot)

    def slot_ms(self, t: int) -> int:
        return int(round(t * self.world.scenario.dynamics.slot_s * 1000))

    def measure(self, t: int, x: np.ndarray) -> None:
        """Measure slot t at the true state x (called once per slot, in order)."""
        s = self.world.scenario.sensing
        z = self.sensor.next()
        vehicle_sense(np.asarray(x, dtype=float), self.world.hps[self.j],
                      self.world.beacons_of(self.j), np.sqrt(s.range_variance_m2),
                      s.velocity_std_mps, s.acceleration_std_mps2, z, self.ranges, self.kin)
        self.slot = t

    def handle(self, data: bytes) -> list[bytes]:
        """Frames from the CC's link: sensing requests for this component; returns the ACKs."""
        for msg in self.node.parse(data):
            if msg.get_type() != "COMMAND_LONG" or msg.target_component != SENSING_COMPONENT_ID:
                continue                            # the autopilot's business
            if self.sysid is not None and msg.target_system not in (BROADCAST_ID, self.sysid):
                continue
            send_command_ack(self.node.mav, msg.command, self._request(msg), msg.get_srcSystem(),
                             msg.get_srcComponent())
        return self.node.take()

    def _request(self, msg) -> int:
        """Record one sensing request; the MAV_RESULT for its ACK."""
        if msg.command != mavlink2.MAV_CMD_REQUEST_MESSAGE:
            return mavlink2.MAV_RESULT_UNSUPPORTED
        slot_ms = decode_sensing_request(msg)
        if slot_ms is None:
            self.counts["request_bad_param"] += 1
            return mavlink2.MAV_RESULT_DENIED
        if self.slot >= 0 and slot_ms < self.slot_ms_now:
            self.counts["request_late"] += 1
            return mavlink2.MAV_RESULT_TEMPORARILY_REJECTED
        if slot_ms in self.requested:
            self.counts["request_duplicate"] += 1
            return mavlink2.MAV_RESULT_ACCEPTED
        self.requested.add(slot_ms)
        self.counts["request_accepted"] += 1
        return mavlink2.MAV_RESULT_ACCEPTED

    def answer(self, bus, keys, data: bytes) -> None:
        """Handle frames from the CC's link and send their ACKs in one datagram."""
        acks = self.handle(data)
        if acks:
            bus.put(keys.uav_tx(self.uav), b"".join(acks))

    def publish_report(self, bus, keys) -> None:
        """Send the report requested for the current slot, if any: its three parts in one
        message on the beacon links' key, the slot in the attachment."""
        parts = self.report()
        if parts is not None:
            bus.put(keys.uav_sense(self.uav), parts.encode(),
                    attachment=protocol.slot_attachment(self.slot))

    def report(self) -> protocol.ReportParts | None:
        """The parts (one per beacon link k) of the report requested for the current slot
        (once), else None."""
        now = self.slot_ms_now
        if self.slot < 0 or now not in self.requested:
            self.requested = {ms for ms in self.requested if ms > now}
            return None
        self.requested = {ms for ms in self.requested if ms > now}
        blobs = report_parts(
            self.node.mav, now, self.beacon_ids, list(self.ranges), (self.kin[0], self.kin[1]),
            (self.kin[2], self.kin[3]), self.world.scenario.geometry.altitude_m)
        return protocol.ReportParts(tuple(enumerate(blobs)))


# --- the payload as its own process (next to an external autopilot) -------------------------

def serve(args):
    """`python -m uav_sim.payload --uav J ...`: the ranging payload of an external autopilot's
    UAV_A J. It measures at each slot on the truth the bridge publishes for J (that SITL's
    ground truth) and answers the CC's sensing requests like the payload of a simulated vehicle."""
    import queue
    import sys

    from scc.node import ProcessError, freeze_heap, setup
    from scc.mavlink.signing import KeyFileError, KeyRing

    ctx = setup("payload", args)
    j, k, bus = int(args.uav), ctx.keys, ctx.bus
    if not 1 <= j <= ctx.world.n_uav:
        raise ProcessError(f"--uav {j}: the scenario has UAV_A 1..{ctx.world.n_uav}")
    payload = RangingPayload(ctx.world, j, ctx.seed, args.sysid)
    if args.key_file:
        try:
            payload.sign_with(KeyRing.read(args.key_file, [j]).key(j))
        except KeyFileError as err:
            raise ProcessError(str(err)) from None
    q: queue.SimpleQueue = queue.SimpleQueue()
    for key in (k.clock_air(), k.truth(j), k.uav_rx(j)):
        bus.subscribe_queue(key, q)
    freeze_heap()
    print(f"payload {j} ready", file=sys.stderr, flush=True)
    while True:
        key, data, _ = q.get()
        try:
            if key == k.clock_air():
                if protocol.Tick.decode(data, key).final:
                    bus.put(k.uav_stats(j), protocol.encode_counters(payload.counters))
                    return ctx
                continue
            if key == k.truth(j):
                truth = protocol.Truth.decode(data, key)
                if truth.slot > payload.slot:
                    payload.measure(truth.slot, truth.x)
            else:
                payload.answer(bus, k, data)
            payload.publish_report(bus, k)
        except protocol.ProtocolError as err:
            payload.counts["bad_input"] += 1
            print(f"payload {j}: dropped {err}", file=sys.stderr, flush=True)


def main(argv: list[str] | None = None) -> int:
    from scc.node import parser, run_main
    ap = parser("uav_sim.payload")
    ap.add_argument("--uav", required=True, type=int, help="the UAV_A whose payload this is")
    ap.add_argument("--sysid", type=int, default=None, help="its autopilot's system id (default: J)")
    args = ap.parse_args(argv)
    return run_main("payload", lambda: serve(args))


if __name__ == "__main__":
    import sys
    sys.exit(main())
