"""`python -m uav_sim --config CFG --uav 3 [--uav 1,2,3] --connect ROUTER --seed S [--mavlink URL]`

One OS process hosting one (or several) simulated UAV_A of a SIL run. Each vehicle follows the
SIL clock (ticks on the Zenoh key ``clock/air``: never a MAVLink message), publishes its truth
(evaluation and payload only) and runs its ranging payload, whose reports go out over the beacon
links' key ``uav/j/sense`` (one part per link) with the slot in the attachment. The autopilot's
MAVLink link is the vehicle's Zenoh keys ``uav/j/tx`` / ``uav/j/rx`` by default or, with
``--mavlink URL``, a real MAVLink connection (e.g. ``udpout:127.0.0.1:14560``) that the bridge
(``python -m link_emulator.bridge``) carries into the SIL, as an external autopilot's would be;
the clock still comes from the SIL, as in PX4's SITL lockstep. In lockstep, a Zenoh-linked
vehicle gets the sub-ticks of a slot with its setpoints in one message on ``uav/j/rx``
(:class:`scc.bus.protocol.VehicleSteps`), the slot ticks on ``clock/air``.

Without ``--connect`` the vehicle runs standalone (see :mod:`uav_sim.standalone`).
"""
from __future__ import annotations

import queue
import select
import sys
import threading
import time

from pymavlink import mavutil

from scc.mavlink.mavconn import read_frames, socket_of, write_frames
from scc.mavlink.signing import KeyFileError, KeyRing
from scc.bus import protocol
from scc.node import ProcessError, freeze_heap, parser, run_main, setup, timed_out
from scc.bus.session import Sample

from .payload import RangingPayload
from .vehicle import SimVehicle

SETPOINT_WAIT_S = 2.0
POLL_S = 0.02
"""The vehicles' housekeeping (HEARTBEAT, streams, failsafe check) runs every POLL_S of wall
time, not after every received frame: a process hosting 100 vehicles receives thousands of
frames per second, and polling all of them each time was most of its CPU."""


class ZenohLink:
    """The autopilot's MAVLink link on the vehicle's Zenoh keys."""

    def __init__(self, ctx, j: int, q: queue.Queue) -> None:
        self.ctx, self.j = ctx, j
        ctx.bus.subscribe_queue(ctx.keys.uav_rx(j), q)

    def send(self, frames: list[bytes]) -> None:
        """Frames produced together go out as one datagram (as a radio modem packs them)."""
        if frames:
            self.ctx.bus.put(self.ctx.keys.uav_tx(self.j), b"".join(frames))


class UdpLink:
    """The autopilot's MAVLink link over a pymavlink connection (UDP or TCP); a reader thread
    feeds the process queue with whole frames keyed ``udp/{j}``."""

    def __init__(self, url: str, j: int, sysid: int, q: queue.Queue) -> None:
        try:
            self.conn = mavutil.mavlink_connection(url, source_system=sysid, source_component=1)
        except Exception as err:  # noqa: BLE001 - pymavlink raises many kinds
            raise ProcessError(f"--mavlink {url}: cannot open: {err}") from None
        self.q, self.key = q, f"udp/{j}"
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        while True:
            if not select.select([socket_of(self.conn)], [], [], 0.5)[0]:
                continue
            try:
                frames = read_frames(self.conn)
            except OSError:
                continue
            for data in frames:
                self.q.put(Sample(self.key, data, None))

    def send(self, frames: list[bytes]) -> None:
        write_frames(self.conn, frames)


def serve(args):
    ctx = setup("uav_sim", args)
    try:
        ids = [int(v) for v in args.uav.split(",")]
    except ValueError:
        raise ProcessError(f"--uav {args.uav!r}: expected ids like 3 or 1,2,3") from None
    for j in ids:
        if not 1 <= j <= ctx.world.n_uav:
            raise ProcessError(f"--uav {j}: the scenario has UAV_A 1..{ctx.world.n_uav}")
    if args.mavlink and len(ids) != 1:
        raise ProcessError("--mavlink serves exactly one UAV_A (give a single --uav)")
    k, bus = ctx.keys, ctx.bus
    q: queue.SimpleQueue = queue.SimpleQueue()
    bus.subscribe_queue(k.clock_air(), q)
    vehicles = {j: SimVehicle(ctx.world, j, ctx.seed) for j in ids}
    payloads = {j: RangingPayload(ctx.world, j, ctx.seed, vehicles[j].sysid) for j in ids}
    if args.key_file:                              # MAVLink 2 signing with each vehicle's key
        try:
            ring = KeyRing.read(args.key_file, ids)
        except KeyFileError as err:
            raise ProcessError(str(err)) from None
        for j in ids:
            vehicles[j].sign_with(ring.key(j))
            payloads[j].sign_with(ring.key(j))
    links = {j: (UdpLink(args.mavlink, j, vehicles[j].sysid, q) if args.mavlink
                 else ZenohLink(ctx, j, q)) for j in ids}
    if args.mavlink:                               # the payload still hears the CC on the radio
        for j in ids:
            bus.subscribe_queue(k.uav_rx(j), q)
    rx_of = {k.uav_rx(j): j for j in ids}
    udp_of = {f"udp/{j}": j for j in ids}
    slot_s = ctx.scenario.dynamics.slot_s
    subs = protocol.subticks(ctx.scenario.sil.command_rate_hz, slot_s)
    freeze_heap()
    print(f"uav_sim {ids} ready", file=sys.stderr, flush=True)

    def tick_vehicle(j: int, tick: protocol.Tick) -> list[bytes]:
        """Vehicle j at a tick: a slot tick sends its frames, truth and report itself; a
        sub-tick returns its frames (the autopilot's timers ran) for the caller to send."""
        v, sim_s = vehicles[j], protocol.tick_time_s(tick, slot_s, subs)
        if (tick.sub == 0 or tick.final) and tick.slot >= 0:   # slot < 0: the flight phase
            moved = tick.slot > v.slot
            links[j].send(v.tick(tick.slot, sim_s))
            if moved:
                bus.put(k.truth(j), protocol.Truth(v.slot, v.x).encode())
                payloads[j].measure(v.slot, v.x)
            payloads[j].publish_report(bus, k)
            return []
        return v.tick(tick.slot, sim_s)

    def play_steps(j: int, data: bytes, where: str) -> None:
        """Lockstep: vehicle j's share of the rest of a slot (see protocol.VehicleSteps), in
        order; what it sends in reply goes out as one datagram. Its datagrams are the
        autopilot's (setpoints, requests to component 1): the payload, which answers only
        sensing requests, is not given them to parse."""
        steps = protocol.VehicleSteps.decode(data, where)
        v, out = vehicles[j], []
        for item in steps.items:
            if isinstance(item, int):
                out += tick_vehicle(j, protocol.Tick(steps.slot, item))
            else:
                out += v.handle(item, time.monotonic())
        links[j].send(out)

    def do_tick(tick: protocol.Tick) -> bool:
        for j in vehicles:
            links[j].send(tick_vehicle(j, tick))
        if tick.final:
            for j, v in vehicles.items():
                counters = {**v.autopilot.counters, **payloads[j].counts}
                bus.put(k.uav_stats(j), protocol.encode_counters(counters))
        return tick.final

    deferred: list = []                          # ticks waiting for the setpoint sent before them
    idle_since = time.monotonic()
    next_poll = idle_since
    while True:
        if deferred:
            tick, since = deferred[0]
            # a setpoint over --mavlink takes another path than the tick (the bridge) and may be
            # overtaken by it; on the Zenoh link both pass the link emulator in order
            waiting = (args.mavlink is not None and not args.realtime and tick.slot >= 0
                       and any(v.awaits_setpoint(tick.slot, tick.sub) for v in vehicles.values()))
            if not waiting or time.monotonic() - since > SETPOINT_WAIT_S:
                deferred.pop(0)
                if do_tick(tick):
                    return ctx
                continue
        wall = time.monotonic()
        if wall >= next_poll:                     # housekeeping on the wall clock
            for j, v in vehicles.items():
                links[j].send(v.poll(wall))
            next_poll = wall + POLL_S
        try:
            key, data, attachment = q.get(timeout=max(0.001, next_poll - time.monotonic()))
        except queue.Empty:
            if time.monotonic() - idle_since > ctx.scenario.sil.lockstep_timeout_s * 10:
                raise timed_out(ctx.scenario.sil.lockstep_timeout_s * 10, "a clock tick", bus) from None
            continue
        idle_since = time.monotonic()
        if key == k.clock_air():
            try:
                deferred.append((protocol.Tick.decode(data, key), time.monotonic()))
            except protocol.ProtocolError as err:
                print(f"uav_sim: dropped {err}", file=sys.stderr, flush=True)
            continue
        if key in udp_of:                        # autopilot frames from the MAVLink link
            j = udp_of[key]
            links[j].send(vehicles[j].handle(data, time.monotonic()))
            continue
        j = rx_of[key]                           # from the radio: autopilot (Zenoh link) and payload
        if attachment == protocol.STEPS_ATTACHMENT and args.mavlink is None:
            try:
                play_steps(j, data, key)
            except protocol.ProtocolError as err:
                print(f"uav_sim: dropped {err}", file=sys.stderr, flush=True)
            continue
        if args.mavlink is None:
            links[j].send(vehicles[j].handle(data, time.monotonic()))
        payloads[j].answer(bus, k, data)
        payloads[j].publish_report(bus, k)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if not any(a == "--connect" or a.startswith("--connect=") for a in argv):
        from .standalone import main as standalone_main   # its own options (--autopilot, --set)
        return standalone_main(argv)
    args = parser("uav_sim", uav=True).parse_args(argv)
    return run_main("uav_sim", lambda: serve(args))


if __name__ == "__main__":
    sys.exit(main())
