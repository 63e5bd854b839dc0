"""The radio's process: every message of the SIL that crosses a link, judged by
:class:`~link_emulator.emulator.LinkModel` and moved by key (see :mod:`link_emulator.__main__`
for the routes). It never parses MAVLink."""
from __future__ import annotations

import queue
import sys
import threading
from collections.abc import Callable

from scc.bus import protocol
from scc.bus import lockstep
from scc.bus.keys import Keys
from scc.node import Context, ProcessError, get

from .emulator import LinkModel

MAX_BUNDLE_BYTES = 60_000
"""A bundle to the CC is sent once it holds this much, whatever still waits."""


class CcBundle:
    """The radio's datagrams bound for the CC, sent together on ``cc/rx``."""

    def __init__(self, bus, keys: Keys) -> None:
        self.bus, self.key = bus, keys.cc_rx()
        self.entries: list[tuple[int, bytes, None]] = []
        self.size = 0

    def add(self, j: int, frames: bytes) -> None:
        """One datagram of vehicle j's link; one a link cannot carry is refused alone."""
        protocol.check_datagram(frames, f"UAV_A {j}'s datagram to the CC")
        self.entries.append((j, bytes(frames), None))
        self.size += len(frames)
        if self.size >= MAX_BUNDLE_BYTES:
            self.flush()

    def flush(self) -> None:
        if self.entries:
            entries, self.entries, self.size = self.entries, [], 0
            self.bus.put(self.key, protocol.LinkBundle(tuple(entries)).encode())


def vehicle_shares(steps: lockstep.SlotSteps, n_uav: int,
                   crossed: Callable[[int, bytes | None, int], bool]) -> dict[int, lockstep.VehicleSteps]:
    """Each vehicle's share of a slot's steps: its sub-ticks and, in order, the datagrams that
    crossed its link. ``crossed(j, attachment, sub)`` judges one datagram for vehicle j sent
    after sub-tick ``sub``; it is called once per datagram in the order the CC sent them (the
    order of the link's random draws when they came tick by tick)."""
    share: dict[int, list[int | bytes]] = {j: [] for j in range(1, n_uav + 1)}
    for sub, entries in steps.steps:
        if sub:
            for items in share.values():
                items.append(sub)
        for j, frames, att in entries:
            if crossed(j, att, sub):
                share[j].append(frames)
    return {j: lockstep.VehicleSteps(steps.slot, tuple(items)) for j, items in share.items() if items}


class Radio:
    """The link emulator of one run: its model, its subscriptions, and what it forwards."""

    def __init__(self, ctx: Context, realtime: bool) -> None:
        self.ctx, self.realtime = ctx, realtime
        k, bus = ctx.keys, ctx.bus
        self.model = LinkModel(ctx.world, ctx.seed)
        self.q: queue.SimpleQueue = queue.SimpleQueue()
        for key in (k.clock(), k.link_alloc(), k.link_control(), k.uav_tx_all(), k.uav_sense_all(),
                    k.cc_tx()):
            bus.subscribe_queue(key, self.q)
        self.max_theta = float(ctx.scenario.radio.max_blocklength_symbols)
        self.to_cc = CcBundle(bus, k)
        self.prefix_uav = f"{k.prefix}/uav/"
        self.subs = protocol.subticks(ctx.scenario.sil.command_rate_hz, ctx.scenario.dynamics.slot_s)
        self.done = False

    # ---- moving bytes -----------------------------------------------------------------------
    def deliver(self, j: int, data: bytes, to_vehicle: bool) -> None:
        """A datagram that crossed vehicle j's link, after the link's latency (real time)."""
        k, bus = self.ctx.keys, self.ctx.bus
        lat = self.model.latency_s(j if to_vehicle else None) if self.realtime else 0.0
        if lat <= 0:
            if to_vehicle:
                bus.put(k.uav_rx(j), data)
            else:
                self.to_cc.add(j, data)
            return
        key = k.uav_rx(j) if to_vehicle else k.cc_rx()
        payload = data if to_vehicle else protocol.LinkBundle(((j, data, None),)).encode()
        threading.Timer(lat, bus.put, (key, payload)).start()

    def to_the_cc(self, key: str, data: bytes) -> None:
        """Anything else for the CC: after the frames before it."""
        self.to_cc.flush()
        self.ctx.bus.put(key, data)

    def done_if_complete(self) -> None:
        """The slot's end to the CC once every scheduled part is delivered or dropped."""
        model, k = self.model, self.ctx.keys
        if model.report_done():
            self.to_the_cc(k.link_slot_done(), protocol.SlotDone(model.slot, dict(model.counts)).encode())
            if not self.realtime:        # lockstep: the next slot's channel before its tick
                self.to_the_cc(k.link_csi(), protocol.Csi(model.slot + 1, model.next_gain()).encode())

    def crossed(self, j: int, attachment: bytes | None, where: str) -> bool:
        """One CC -> vehicle j datagram through its command link: delivered, or dropped (a lost
        sensing request, known by its attachment, counts its report's parts as dropped)."""
        if self.model.command(j - 1):
            return True
        if attachment is not None:
            self.model.request_lost(j - 1, protocol.decode_slot_attachment(attachment, where))
            self.done_if_complete()
        return False

    def forward_steps(self, steps: lockstep.SlotSteps) -> None:
        """Lockstep: the rest of a slot, each vehicle's share in one message."""
        k, bus, n = self.ctx.keys, self.ctx.bus, self.ctx.world.n_uav
        model, slot_s, subs = self.model, self.ctx.scenario.dynamics.slot_s, self.subs

        def crossed(j: int, att: bytes | None, sub: int) -> bool:
            model.time_s = protocol.tick_time_s(protocol.Tick(steps.slot, sub), slot_s, subs)
            return self.crossed(j, att, k.clock())
        for j, share in vehicle_shares(steps, n, crossed).items():
            bus.put(k.uav_rx(j), share.encode(), attachment=lockstep.STEPS_ATTACHMENT)

    # ---- what arrives -----------------------------------------------------------------------
    def on_clock(self, key: str, data: bytes) -> None:
        """A tick (to every process, after every command sent before it) or a slot's steps."""
        k, model = self.ctx.keys, self.model
        tick = lockstep.decode_clock(data, key, self.ctx.world.n_uav)
        if isinstance(tick, lockstep.SlotSteps):
            self.forward_steps(tick)
            return
        self.ctx.bus.put(k.clock_air(), data)
        model.time_s = (protocol.tick_time_s(tick, self.ctx.scenario.dynamics.slot_s, self.subs)
                        if tick.slot >= 0 else None)
        if tick.final:
            self.to_the_cc(k.link_stats(), protocol.encode_counters(model.counts))
            self.done = True
        elif tick.sub == 0 and tick.slot >= 0:
            gains = model.start_slot(tick.slot)
            self.to_the_cc(k.link_csi(), protocol.Csi(model.slot, gains).encode())

    def on_vehicle(self, key: str, data: bytes, attachment: bytes | None) -> None:
        """Vehicle j's telemetry (``uav/j/tx``) or sensing report (``uav/j/sense``)."""
        model = self.model
        j, kind = self.ctx.keys.parse_uav_key(key)
        if j > self.ctx.world.n_uav:
            raise ValueError(f"no UAV_A {j}")
        if kind == "tx":
            protocol.check_datagram(data, key)           # refused here, not in the CC's bundle
            if model.telemetry_crosses():
                model.counts["telemetry_passed"] += 1
                self.deliver(j, data, to_vehicle=False)
        elif kind == "sense":
            slot = protocol.decode_slot_attachment(attachment, key)
            report = protocol.ReportParts.decode(data, key)
            passed = [blob for kk, blob in report.parts if model.sensing_part(j - 1, kk, slot)]
            if passed:
                self.deliver(j, b"".join(passed), to_vehicle=False)
            self.done_if_complete()

    def handle(self, key: str, data: bytes, attachment: bytes | None) -> None:
        """One received sample; a malformed one is dropped and counted, never raised."""
        k, w = self.ctx.keys, self.ctx.world
        try:
            if key == k.clock():
                self.on_clock(key, data)
            elif key == k.link_alloc():
                alloc = protocol.Alloc.decode(data, key, w.n_uav, self.max_theta)
                self.model.allocate(alloc.slot, alloc.links)
                self.done_if_complete()
            elif key == k.link_control():
                self.model.control(protocol.json_object(data, key))
            elif key == k.cc_tx():
                for j, frames, att in protocol.LinkBundle.decode(data, key, w.n_uav).entries:
                    if self.crossed(j, att, key):
                        self.deliver(j, frames, to_vehicle=True)
            elif key.startswith(self.prefix_uav):
                self.on_vehicle(key, data, attachment)
        except (ValueError, KeyError, TypeError, ProcessError) as err:
            self.model.counts["bad_input"] += 1
            print(f"link_emulator: dropped message on {key}: {err}", file=sys.stderr, flush=True)

    def run(self) -> None:
        """Until the final tick: what is bundled for the CC goes out whenever nothing waits."""
        timeout = self.ctx.scenario.sil.lockstep_timeout_s * 10
        while not self.done:
            if self.q.empty():
                self.to_cc.flush()                       # nothing more waits: send what is bundled
            key, data, attachment = get(self.q, timeout, "the control centre", self.ctx.bus)
            self.handle(key, data, attachment)
