"""One vehicle process of a SIL run: its simulated UAV_A, their links, and the loop that feeds
them the SIL clock and their frames.

Each vehicle follows the SIL clock (ticks on the Zenoh key ``clock/air``: never a MAVLink
message), publishes its truth (evaluation and payload only) and runs its ranging payload, whose
reports go out over the beacon links' key ``uav/j/sense``. The autopilot's MAVLink link is the
vehicle's Zenoh keys ``uav/j/tx`` / ``uav/j/rx`` (:class:`ZenohLink`) or a real MAVLink
connection that the bridge carries into the SIL (:class:`UdpLink`). In lockstep a Zenoh-linked
vehicle gets the sub-ticks of a slot with its setpoints in one message on ``uav/j/rx``
(:class:`scc.bus.lockstep.VehicleSteps`).
"""
from __future__ import annotations

import queue
import select
import sys
import threading
import time
from dataclasses import dataclass

from pymavlink import mavutil

from scc.bus import protocol
from scc.bus import lockstep
from scc.bus.session import Sample
from scc.mavlink.mavconn import read_frames, socket_of, write_frames
from scc.mavlink.signing import KeyRing
from scc.node import Context, ProcessError, timed_out

from .events import OtherGcs, Timeline, VehicleEvents
from .payload import RangingPayload
from .setpoint_hold import SetpointHold
from .vehicle import SimVehicle

SETPOINT_WAIT_S = 2.0
"""Lockstep over --mavlink: how long a tick waits for the setpoint the CC sent before it."""
POLL_S = 0.02
"""The vehicles' housekeeping (HEARTBEAT, streams, failsafe check) runs every POLL_S of wall
time, not after every received frame: a process hosting 100 vehicles receives thousands of
frames per second, and polling all of them each time was most of its CPU."""


class ZenohLink:
    """The autopilot's MAVLink link on the vehicle's Zenoh keys."""

    def __init__(self, ctx: Context, j: int, q: queue.SimpleQueue) -> None:
        self.ctx, self.j = ctx, j
        ctx.bus.subscribe_queue(ctx.keys.uav_rx(j), q)

    def send(self, frames: list[bytes]) -> None:
        """Frames produced together go out as one datagram (as a radio modem packs them)."""
        if frames:
            self.ctx.bus.put(self.ctx.keys.uav_tx(self.j), b"".join(frames))


class UdpLink:
    """The autopilot's MAVLink link over a pymavlink connection (UDP or TCP); a reader thread
    feeds the process queue with whole frames keyed ``udp/{j}``."""

    def __init__(self, url: str, j: int, sysid: int, q: queue.SimpleQueue) -> None:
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


@dataclass
class HostOptions:
    """How a vehicle process was started (its command line's say)."""

    ids: list[int]
    mavlink: str | None = None       # the autopilot's link is this MAVLink URL, not Zenoh
    realtime: bool = False
    ring: KeyRing | None = None      # MAVLink 2 signing keys, per vehicle
    restarted: bool = False          # started again after a crash (scenario events: uav_sim.events)


class VehicleHost:
    """The vehicles of one process: built, signed and linked; :meth:`run` until the final tick."""

    def __init__(self, ctx: Context, opts: HostOptions) -> None:
        self.ctx, self.opts = ctx, opts
        k, bus, w = ctx.keys, ctx.bus, ctx.world
        self.q: queue.SimpleQueue = queue.SimpleQueue()
        bus.subscribe_queue(k.clock_air(), self.q)
        self.vehicles = {j: SimVehicle(w, j, ctx.seed) for j in opts.ids}
        self.payloads = {j: RangingPayload(w, j, ctx.seed, self.vehicles[j].sysid) for j in opts.ids}
        if opts.ring is not None:
            for j in opts.ids:
                self.vehicles[j].sign_with(opts.ring.key(j))
                self.payloads[j].sign_with(opts.ring.key(j))
        self.links = {j: (UdpLink(opts.mavlink, j, self.vehicles[j].sysid, self.q) if opts.mavlink
                          else ZenohLink(ctx, j, self.q)) for j in opts.ids}
        if opts.mavlink:                               # the payload still hears the CC on the radio
            for j in opts.ids:
                bus.subscribe_queue(k.uav_rx(j), self.q)
        self.rx_of = {k.uav_rx(j): j for j in opts.ids}
        self.udp_of = {f"udp/{j}": j for j in opts.ids}
        # lockstep over --mavlink: a setpoint may overtake its tick (see setpoint_hold)
        self.holds = ({j: SetpointHold() for j in opts.ids}
                      if opts.mavlink is not None and not opts.realtime else {})
        self.slot_s = ctx.scenario.dynamics.slot_s
        self.subs = protocol.subticks(ctx.scenario.sil.command_rate_hz, self.slot_s)
        self.deferred: list[tuple[protocol.Tick, float]] = []   # ticks waiting for a setpoint
        sc = ctx.scenario
        run_end_s = sc.slots * self.slot_s
        self.events = {j: VehicleEvents(
            Timeline(sc.events, j, self.slot_s, self.subs, restarted=opts.restarted),
            self.vehicles[j], OtherGcs(opts.ring.key(j) if opts.ring else None, link_id=j),
            run_end_s) for j in opts.ids}
        self.done = False

    # ---- the SIL clock ----------------------------------------------------------------------
    def tick_vehicle(self, j: int, tick: protocol.Tick) -> list[bytes]:
        """Vehicle j at a tick: a slot tick sends its frames, truth and report itself; a
        sub-tick returns its frames (the autopilot's timers ran) for the caller to send."""
        k, bus, events = self.ctx.keys, self.ctx.bus, self.events[j]
        v, sim_s = self.vehicles[j], protocol.tick_time_s(tick, self.slot_s, self.subs)
        events.before(tick, time.monotonic())           # a scenario's vehicle_crash ends here
        if (tick.sub == 0 or tick.final) and tick.slot >= 0:   # slot < 0: the flight phase
            moved = tick.slot > v.slot
            self.links[j].send(v.tick(tick.slot, sim_s))
            if moved:
                bus.put(k.truth(j), protocol.Truth(v.slot, v.x).encode())
                self.payloads[j].measure(v.slot, v.x)
            self.payloads[j].publish_report(bus, k)
            self.links[j].send(events.after(time.monotonic()))
            return []
        frames = v.tick(tick.slot, sim_s)
        if tick.slot >= 0 and not self.opts.realtime:   # lockstep: its HEARTBEAT on sim time, in
            frames += v.sim_heartbeat(sim_s)            # the one answer to the slot's steps
        return frames + events.after(time.monotonic())

    def play_steps(self, j: int, data: bytes, where: str) -> None:
        """Lockstep: vehicle j's share of the rest of a slot (see lockstep.VehicleSteps), in
        order; what it sends in reply goes out as one datagram. Its datagrams are the
        autopilot's (setpoints, requests to component 1): the payload, which answers only
        sensing requests, is not given them to parse."""
        steps = lockstep.VehicleSteps.decode(data, where)
        v, out = self.vehicles[j], []
        for item in steps.items:
            if isinstance(item, int):
                out += self.tick_vehicle(j, protocol.Tick(steps.slot, item))
            else:
                out += v.handle(item, time.monotonic())
        self.links[j].send(out)

    def do_tick(self, tick: protocol.Tick) -> None:
        """Every vehicle at ``tick`` (then the held setpoints now due); at the final one, their
        counters to the CC."""
        for j in self.vehicles:
            self.links[j].send(self.tick_vehicle(j, tick))
        for j, hold in self.holds.items():
            self.handle_link(j, hold.release(None if tick.final else self.vehicles[j].sim_ms))
        if tick.final:
            k, bus = self.ctx.keys, self.ctx.bus
            for j, v in self.vehicles.items():
                counters = {**v.counters, **self.payloads[j].counters}
                bus.put(k.uav_stats(j), protocol.encode_counters(counters))
            self.done = True

    def _due_tick(self) -> protocol.Tick | None:
        """The oldest deferred tick, once it may be played: a setpoint over --mavlink takes
        another path than the tick (the bridge) and may be overtaken by it; on the Zenoh link
        both pass the link emulator in order."""
        if not self.deferred:
            return None
        tick, since = self.deferred[0]
        waiting = (self.opts.mavlink is not None and not self.opts.realtime and tick.slot >= 0
                   and any(v.awaits_setpoint(tick.slot, tick.sub) for v in self.vehicles.values()))
        if waiting and time.monotonic() - since <= SETPOINT_WAIT_S:
            return None
        self.deferred.pop(0)
        return tick

    # ---- what arrives -----------------------------------------------------------------------
    def handle_link(self, j: int, datagrams: list[bytes]) -> None:
        """Vehicle j's autopilot takes datagrams from its MAVLink link; its replies go back."""
        for data in datagrams:
            self.links[j].send(self.vehicles[j].handle(data, time.monotonic()))

    def on_sample(self, key: str, data: bytes, attachment: bytes | None) -> None:
        """One received sample: a tick, the autopilot's frames, or the radio's delivery."""
        k, bus = self.ctx.keys, self.ctx.bus
        if key == k.clock_air():
            try:
                self.deferred.append((protocol.Tick.decode(data, key), time.monotonic()))
            except protocol.ProtocolError as err:
                print(f"uav_sim: dropped {err}", file=sys.stderr, flush=True)
            return
        if key in self.udp_of:                        # autopilot frames from the MAVLink link
            j = self.udp_of[key]
            hold = self.holds.get(j)
            self.handle_link(j, [data] if hold is None else hold.offer(data, self.vehicles[j].sim_ms))
            return
        j = self.rx_of[key]                    # from the radio: autopilot (Zenoh link) and payload
        if attachment == lockstep.STEPS_ATTACHMENT and self.opts.mavlink is None:
            try:
                self.play_steps(j, data, key)
            except protocol.ProtocolError as err:
                print(f"uav_sim: dropped {err}", file=sys.stderr, flush=True)
            return
        if self.opts.mavlink is None:
            self.links[j].send(self.vehicles[j].handle(data, time.monotonic()))
        self.payloads[j].answer(bus, k, data)
        self.payloads[j].publish_report(bus, k)

    def run(self) -> None:
        """Ticks, frames and housekeeping (every POLL_S of wall time) until the final tick."""
        limit = self.ctx.scenario.sil.lockstep_timeout_s * 10
        idle_since = next_poll = time.monotonic()
        while not self.done:
            tick = self._due_tick()
            if tick is not None:
                self.do_tick(tick)
                continue
            wall = time.monotonic()
            if wall >= next_poll:                     # housekeeping on the wall clock
                for j, v in self.vehicles.items():
                    self.links[j].send(v.poll(wall))
                next_poll = wall + POLL_S
            try:
                key, data, attachment = self.q.get(timeout=max(0.001, next_poll - time.monotonic()))
            except queue.Empty:
                if time.monotonic() - idle_since > limit:
                    raise timed_out(limit, "a clock tick", self.ctx.bus) from None
                continue
            idle_since = time.monotonic()
            self.on_sample(key, data, attachment)
