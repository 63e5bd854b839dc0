"""`python -m uav_sim --config CFG --uav 3 [--uav 1,2,3] --connect ROUTER --seed S [--mavlink URL]`

Without ``--connect``: one standalone, free-running vehicle on a MAVLink connection
(:mod:`uav_sim.standalone`), what a GCS or the CC connects to.

With ``--connect``: one OS process hosting one (or several) simulated UAV_A. Each follows the SIL clock and
publishes its truth (evaluation only) on Zenoh. Its MAVLink side is either Zenoh (the default:
frames on the vehicle's keys, through the link emulator) or, with `--mavlink`, a real MAVLink
connection (e.g. `udpout:127.0.0.1:14560`), as an external autopilot would run; the link
emulator then bridges that endpoint. As in PX4's SITL lockstep, the simulator clock still
comes from the SIL.
"""
from __future__ import annotations

import json
import queue
import select
import sys
import threading
import time

from pymavlink import mavutil

from scc.sil import mavlink_map as mm
from scc.sil.process import ProcessError, loads, pack_truth, parser, run_main, setup

from .vehicle import SimVehicle

SETPOINT_WAIT_S = 2.0


class LegacySensing:
    """The sensing report of one UAV_A, served where the CC requests it today (REQUEST_MESSAGE
    251 to the autopilot's component). Stand-in until the ranging payload (uav_sim/payload.py,
    component 158) takes this over; it only reads the truth and the sensor stream."""

    def __init__(self, world, v: SimVehicle, seed: int) -> None:
        from scc import streams
        self.world, self.v = world, v
        self.sensor = streams.sensor_noise(seed, v.uav)
        self.mav = mm.make_mav(v.sysid, mm.SENSING_COMPONENT_ID)
        self.parser = mm.FrameParser()
        self.beacon_ids = [int(b) + 1 for b in world.triples[v.j]]
        self.requested: set[int] = set()
        import numpy as np
        self.ranges, self.kin = np.zeros(3), np.zeros(4)

    def sense(self) -> None:
        """Measure the slot the vehicle just moved to (one sensor draw per slot)."""
        import numpy as np
        from scc.slot import vehicle_sense
        s = self.world.scenario.sensing
        vehicle_sense(self.v.x, self.world.hps[self.v.j], self.world.beacons_of(self.v.j),
                      np.sqrt(s.range_variance_m2), s.velocity_std_mps, s.acceleration_std_mps2,
                      self.sensor.next(), self.ranges, self.kin)

    def requests(self, data: bytes) -> None:
        for msg in self.parser.feed(data):
            slot_ms = mm.decode_sensing_request(msg)
            if slot_ms is not None:
                self.requested.add(slot_ms)

    def serve(self) -> list[bytes]:
        now = self.v.slot_ms(self.v.slot)
        blobs = []
        if now in self.requested:
            blobs = mm.encode_sensing_report(self.mav, now, self.beacon_ids, list(self.ranges),
                                             (self.kin[0], self.kin[1]), (self.kin[2], self.kin[3]),
                                             self.world.scenario.geometry.altitude_m)
        self.requested = {ms for ms in self.requested if ms > now}
        return blobs


class ZenohLink:
    """MAVLink frames on the vehicle's Zenoh keys."""

    def __init__(self, ctx, j: int, q: queue.Queue) -> None:
        self.ctx, self.j = ctx, j
        ctx.bus.subscribe_queue(ctx.keys.uav_rx(j), q)

    def send(self, frames: list[bytes]) -> None:
        for f in frames:
            self.ctx.bus.put(self.ctx.keys.uav_tx(self.j), f)

    def send_sensing(self, blobs: list[bytes]) -> None:
        for k, blob in enumerate(blobs):
            self.ctx.bus.put(self.ctx.keys.uav_sense(self.j, k), blob)


class UdpLink:
    """MAVLink over a pymavlink connection; a reader thread feeds the process queue."""

    def __init__(self, url: str, j: int, q: queue.Queue, rx_key: str, clock_key: str,
                 slot_ms: int) -> None:
        try:
            self.conn = mavutil.mavlink_connection(url, source_system=j, source_component=1)
        except Exception as err:  # noqa: BLE001 - pymavlink raises many kinds
            raise ProcessError(f"--mavlink {url}: cannot open: {err}") from None
        self.q, self.rx_key, self.clock_key, self.slot_ms = q, rx_key, clock_key, slot_ms
        self.parser = mm.FrameParser()
        threading.Thread(target=self._read, daemon=True).start()

    def _route(self, data: bytes) -> None:
        """SYSTEM_TIME from the CC side is the SIL clock (see link_emulator.bridge); the rest
        goes to the autopilot as it came (bad frames included: the autopilot counts them)."""
        msgs = self.parser.feed(data)
        if msgs and all(m.get_type() == "SYSTEM_TIME" for m in msgs):
            for m in msgs:
                tick = {"slot": m.time_boot_ms // self.slot_ms, "final": bool(m.time_unix_usec)}
                self.q.put((self.clock_key, json.dumps(tick).encode()))
            return
        self.q.put((self.rx_key, data))

    def _read(self) -> None:
        while True:
            if not select.select([self.conn.port], [], [], 0.5)[0]:
                continue
            try:
                data = self.conn.recv()
            except OSError:
                continue
            if data:
                self._route(bytes(data))

    def send(self, frames: list[bytes]) -> None:
        for f in frames:
            self.conn.write(f)

    def send_sensing(self, blobs: list[bytes]) -> None:
        self.send(blobs)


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
    k = ctx.keys
    q: queue.Queue = queue.Queue()
    if not args.mavlink:                          # a bridged endpoint gets the clock over MAVLink
        ctx.bus.subscribe_queue(k.clock_air(), q)
    vehicles = {j: SimVehicle(ctx.world, j, ctx.seed) for j in ids}
    sensing = {j: LegacySensing(ctx.world, v, ctx.seed) for j, v in vehicles.items()}
    links = {j: (UdpLink(args.mavlink, j, q, k.uav_rx(j), k.clock_air(), ctx.slot_ms)
                 if args.mavlink else ZenohLink(ctx, j, q)) for j in ids}
    slot_s = ctx.scenario.dynamics.slot_s
    print(f"uav_sim {ids} ready", file=sys.stderr, flush=True)

    def do_tick(msg: dict) -> bool:
        t = msg["slot"]
        for j, v in vehicles.items():
            moved = t > v.slot
            links[j].send(v.tick(t, t * slot_s))
            if moved:
                sensing[j].sense()
            ctx.bus.put(k.truth(j), pack_truth(v.slot, v.x))
            links[j].send(v.poll(time.monotonic()))
            links[j].send_sensing(sensing[j].serve())
        if msg["final"]:
            for j, v in vehicles.items():
                ctx.bus.put_json(f"{k.prefix}/uav/{j}/stats", v.autopilot.counters)
        return msg["final"]

    deferred: list = []                          # ticks waiting for the previous setpoint
    idle_since = time.monotonic()
    while True:
        if deferred:
            msg, since = deferred[0]
            waiting = not args.realtime and any(v.awaits_setpoint(msg["slot"]) for v in vehicles.values())
            if not waiting or time.monotonic() - since > SETPOINT_WAIT_S:
                deferred.pop(0)
                if do_tick(msg):
                    return ctx
                continue
        for j, v in vehicles.items():
            links[j].send(v.poll(time.monotonic()))
        try:
            key, data = q.get(timeout=0.05)
        except queue.Empty:
            if not deferred and time.monotonic() - idle_since > ctx.scenario.sil.lockstep_timeout_s * 10:
                raise ProcessError("no clock tick from the control centre") from None
            continue
        idle_since = time.monotonic()
        if key == k.clock_air():
            deferred.append((loads(data, key), time.monotonic()))
            continue
        j = k.parse_uav_key(key)[0]
        links[j].send(vehicles[j].handle(data, time.monotonic()))
        sensing[j].requests(data)
        links[j].send_sensing(sensing[j].serve())


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if not any(a == "--connect" or a.startswith("--connect=") for a in argv):
        from .standalone import main as standalone_main
        return standalone_main(argv)
    args = parser("uav_sim", uav=True).parse_args(argv)
    return run_main("uav_sim", lambda: serve(args))


if __name__ == "__main__":
    sys.exit(main())
