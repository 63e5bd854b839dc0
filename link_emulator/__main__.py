"""`python -m link_emulator --config CFG --connect ROUTER --seed S [--slots N] [--realtime]`

The radio moves bytes by key and never parses MAVLink: commands, the entries of a bundle on
``cc/tx`` (one per vehicle link j), -> ``uav/j/rx``; telemetry ``uav/j/tx`` and the sensing
report ``uav/j/sense`` (the slot in the attachment, one part per beacon link k) -> an entry for j
of a bundle on ``cc/rx``: each part through the loss model of
:class:`~link_emulator.emulator.LinkModel` on its own link, the parts that got through forwarded
together. What is bound for the CC is bundled while more waits in the radio's queue, and sent
before anything else the CC hears from the radio (channel state, slot done, counters), so the
CC never hears of a slot's end before its reports.

Lockstep: the CC sends the rest of a slot (its sub-ticks and their setpoints) as one
:class:`~scc.bus.protocol.SlotSteps` on ``clock``; the radio judges every datagram in it on its
own link and hands each vehicle its share (sub-ticks and datagrams, in order) as one
:class:`~scc.bus.protocol.VehicleSteps` on ``uav/j/rx``. Only slot ticks and the final tick go
on ``clock/air``.
"""
from __future__ import annotations

import queue
import sys
import threading
from collections.abc import Callable

from scc.bus import protocol
from scc.bus.keys import Keys
from scc.node import ProcessError, freeze_heap, get, parser, run_main, setup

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
        self.entries.append((j, bytes(frames), None))
        self.size += len(frames)
        if self.size >= MAX_BUNDLE_BYTES:
            self.flush()

    def flush(self) -> None:
        if self.entries:
            entries, self.entries, self.size = self.entries, [], 0
            self.bus.put(self.key, protocol.LinkBundle(tuple(entries)).encode())


def vehicle_shares(steps: protocol.SlotSteps, n_uav: int,
                   crossed: Callable[[int, bytes | None], bool]) -> dict[int, protocol.VehicleSteps]:
    """Each vehicle's share of a slot's steps: its sub-ticks and, in order, the datagrams that
    crossed its link. ``crossed(j, attachment)`` judges one datagram for vehicle j; it is called
    once per datagram in the order the CC sent them (the order of the link's random draws when
    they came tick by tick)."""
    share: dict[int, list[int | bytes]] = {j: [] for j in range(1, n_uav + 1)}
    for sub, entries in steps.steps:
        if sub:
            for items in share.values():
                items.append(sub)
        for j, frames, att in entries:
            if crossed(j, att):
                share[j].append(frames)
    return {j: protocol.VehicleSteps(steps.slot, tuple(items)) for j, items in share.items() if items}


def serve(args):
    ctx = setup("link_emulator", args)
    k, bus, w = ctx.keys, ctx.bus, ctx.world
    model = LinkModel(w, ctx.seed)
    q: queue.SimpleQueue = queue.SimpleQueue()
    for key in (k.clock(), k.link_alloc(), k.link_control(), k.uav_tx_all(), k.uav_sense_all(),
                k.cc_tx()):
        bus.subscribe_queue(key, q)
    max_theta = float(ctx.scenario.radio.max_blocklength_symbols)
    to_cc = CcBundle(bus, k)
    freeze_heap()
    print("link_emulator ready", file=sys.stderr, flush=True)

    def deliver(j: int, data: bytes, to_vehicle: bool) -> None:
        """A datagram that crossed vehicle j's link, after the link's latency (real time)."""
        lat = model.latency_s() if args.realtime else 0.0
        if lat <= 0:
            if to_vehicle:
                bus.put(k.uav_rx(j), data)
            else:
                to_cc.add(j, data)
            return
        key = k.uav_rx(j) if to_vehicle else k.cc_rx()
        payload = data if to_vehicle else protocol.LinkBundle(((j, data, None),)).encode()
        threading.Timer(lat, bus.put, (key, payload)).start()

    def to_the_cc(key: str, data: bytes) -> None:
        """Anything else for the CC: after the frames before it."""
        to_cc.flush()
        bus.put(key, data)

    def done_if_complete() -> None:
        if model.report_done():
            to_the_cc(k.link_slot_done(), protocol.SlotDone(model.slot, dict(model.counts)).encode())
            if not args.realtime:        # lockstep: the next slot's channel before its tick
                to_the_cc(k.link_csi(), protocol.Csi(model.slot + 1, model.next_gain()).encode())

    def crossed(j: int, attachment: bytes | None, where: str) -> bool:
        """One CC -> vehicle j datagram through its command link: delivered, or dropped (a lost
        sensing request, known by its attachment, counts its report's parts as dropped)."""
        if model.command(j - 1):
            return True
        if attachment is not None:
            model.request_lost(j - 1, protocol.decode_slot_attachment(attachment, where))
            done_if_complete()
        return False

    def forward_steps(steps: protocol.SlotSteps) -> None:
        """Lockstep: the rest of a slot, each vehicle's share in one message."""
        for j, share in vehicle_shares(steps, w.n_uav, lambda j, att: crossed(j, att, k.clock())).items():
            bus.put(k.uav_rx(j), share.encode(), attachment=protocol.STEPS_ATTACHMENT)

    prefix_uav = f"{k.prefix}/uav/"
    while True:
        if q.empty():
            to_cc.flush()                                # nothing more waits: send what is bundled
        key, data, attachment = get(q, ctx.scenario.sil.lockstep_timeout_s * 10, "the control centre", bus)
        try:
            if key == k.clock():
                tick = protocol.decode_clock(data, key, w.n_uav)
                if isinstance(tick, protocol.SlotSteps):
                    forward_steps(tick)
                    continue
                bus.put(k.clock_air(), data)             # after every command sent before it
                if tick.final:
                    to_the_cc(k.link_stats(), protocol.encode_counters(model.counts))
                    return ctx
                if tick.sub == 0 and tick.slot >= 0:
                    gains = model.start_slot(tick.slot)
                    to_the_cc(k.link_csi(), protocol.Csi(model.slot, gains).encode())
            elif key == k.link_alloc():
                alloc = protocol.Alloc.decode(data, key, w.n_uav, max_theta)
                model.allocate(alloc.slot, alloc.links)
                done_if_complete()
            elif key == k.link_control():
                model.control(protocol.json_object(data, key))
            elif key == k.cc_tx():
                for j, frames, att in protocol.LinkBundle.decode(data, key, w.n_uav).entries:
                    if crossed(j, att, key):
                        deliver(j, frames, to_vehicle=True)
            elif key.startswith(prefix_uav):
                j, kind = k.parse_uav_key(key)
                if j > w.n_uav:
                    raise ValueError(f"no UAV_A {j}")
                if kind == "tx":
                    model.counts["telemetry_passed"] += 1
                    deliver(j, data, to_vehicle=False)
                elif kind == "sense":
                    slot = protocol.decode_slot_attachment(attachment, key)
                    report = protocol.ReportParts.decode(data, key)
                    passed = [blob for kk, blob in report.parts if model.sensing_part(j - 1, kk, slot)]
                    if passed:
                        deliver(j, b"".join(passed), to_vehicle=False)
                    done_if_complete()
        except (ValueError, KeyError, TypeError, ProcessError) as err:
            model.counts["bad_input"] += 1
            print(f"link_emulator: dropped message on {key}: {err}", file=sys.stderr, flush=True)


def main(argv: list[str] | None = None) -> int:
    args = parser("link_emulator", slots=True).parse_args(argv)
    return run_main("link_emulator", lambda: serve(args))


if __name__ == "__main__":
    sys.exit(main())
