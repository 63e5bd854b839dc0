"""`python -m link_emulator --config CFG --connect ROUTER --seed S [--slots N] [--realtime]`"""
from __future__ import annotations

import queue
import sys
import threading

from scc.sil.process import ProcessError, get, loads, parser, run_main, setup

from scc.sil import mavlink_map as mm

from .bridge import MavlinkBridge, PartGrouper
from .emulator import LinkModel


def serve(args):
    ctx = setup("link_emulator", args)
    k, bus = ctx.keys, ctx.bus
    model = LinkModel(ctx.world, ctx.seed)
    q: queue.Queue = queue.Queue()
    for key in (k.clock(), k.link_alloc(), k.link_control(), k.uav_tx_all(), k.uav_sense_all(),
                k.cc_tx_all()):
        bus.subscribe_queue(key, q)
    bridges = {v.uav: MavlinkBridge(v.uav, v.mavlink, q, f"bridge/{v.uav}")
               for v in ctx.scenario.sil.vehicles if v.mavlink}
    groupers = {j: PartGrouper([int(b) + 1 for b in ctx.world.triples[j - 1]]) for j in bridges}
    parsers = {j: mm.FrameParser() for j in bridges}
    print(f"link_emulator ready (bridged UAV_A: {sorted(bridges)})", file=sys.stderr, flush=True)

    def from_bridge(j: int, data: bytes) -> None:
        for msg in parsers[j].feed(data):
            if msg.get_srcComponent() == mm.SENSING_COMPONENT_ID:
                part = groupers[j].feed(msg)
                if part is not None and model.sensing_part(j - 1, part[0], part[1]):
                    deliver(k.cc_rx(), part[1])
            else:
                model.counts["telemetry_passed"] += 1
                deliver(k.cc_rx(), msg.get_msgbuf())
        done_if_complete()

    def deliver(key: str, data: bytes) -> None:
        lat = model.latency_s()
        if lat > 0 and args.realtime:
            threading.Timer(lat, bus.put, (key, data)).start()
        else:
            bus.put(key, data)

    def done_if_complete() -> None:
        if model.report_done():
            bus.put_json(k.link_slot_done(), {"slot": model.slot, "counts": dict(model.counts)})

    while True:
        key, data = get(q, ctx.scenario.sil.lockstep_timeout_s * 10, "the control centre")
        try:
            if key == k.clock():
                msg = loads(data, key)
                bus.put(k.clock_air(), data)             # after every command sent before it
                for b in bridges.values():
                    b.tick(msg["slot"], ctx.slot_ms * msg["slot"], msg["final"])
                if msg["final"]:
                    bus.put_json(k.link_stats(), dict(model.counts))
                    return ctx
                gains = model.start_slot(msg["slot"])
                bus.put_json(k.link_csi(), {"slot": model.slot, "gain": gains})
            elif key == k.link_alloc():
                msg = loads(data, key)
                model.allocate(msg["slot"], msg["links"])
                done_if_complete()
            elif key == k.link_control():
                model.control(loads(data, key))
            elif key.startswith("bridge/"):
                from_bridge(int(key.split("/")[1]), data)
            elif key.startswith(f"{k.prefix}/cc/tx/"):
                j = k.parse_cc_tx_key(key)
                if model.command(j - 1):
                    if j in bridges:
                        bridges[j].write(data)
                    else:
                        deliver(k.uav_rx(j), data)
            else:
                j, kind, idx = k.parse_uav_key(key)
                if kind == "tx":
                    model.counts["telemetry_passed"] += 1
                    deliver(k.cc_rx(), data)
                elif model.sensing_part(j - 1, idx, data):
                    deliver(k.cc_rx(), data)
                done_if_complete()
        except (ValueError, KeyError, TypeError, ProcessError) as err:
            model.counts["bad_input"] += 1
            print(f"link_emulator: dropped message on {key}: {err}", file=sys.stderr, flush=True)


def main(argv: list[str] | None = None) -> int:
    args = parser("link_emulator", slots=True).parse_args(argv)
    return run_main("link_emulator", lambda: serve(args))


if __name__ == "__main__":
    sys.exit(main())
