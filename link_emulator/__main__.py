"""`python -m link_emulator --config CFG --connect ROUTER --seed S [--slots N] [--realtime]`

The radio moves bytes by key and never parses MAVLink: commands ``cc/tx/j`` -> ``uav/j/rx``,
telemetry ``uav/j/tx`` -> ``cc/rx/j``, and the sensing report ``uav/j/sense`` (the slot in the
attachment, one part per beacon link k) -> ``cc/rx/j``: each part through the loss model of
:class:`~link_emulator.emulator.LinkModel` on its own link, the parts that got through forwarded
together.
"""
from __future__ import annotations

import queue
import sys
import threading

from scc.sil import protocol
from scc.sil.process import ProcessError, get, parser, run_main, setup

from .emulator import LinkModel


def serve(args):
    ctx = setup("link_emulator", args)
    k, bus, w = ctx.keys, ctx.bus, ctx.world
    model = LinkModel(w, ctx.seed)
    q: queue.SimpleQueue = queue.SimpleQueue()
    for key in (k.clock(), k.link_alloc(), k.link_control(), k.uav_tx_all(), k.uav_sense_all(),
                k.cc_tx_all()):
        bus.subscribe_queue(key, q)
    max_theta = float(ctx.scenario.radio.max_blocklength_symbols)
    print("link_emulator ready", file=sys.stderr, flush=True)

    def deliver(key: str, data: bytes) -> None:
        lat = model.latency_s()
        if lat > 0 and args.realtime:
            threading.Timer(lat, bus.put, (key, data)).start()
        else:
            bus.put(key, data)

    def done_if_complete() -> None:
        if model.report_done():
            bus.put(k.link_slot_done(), protocol.SlotDone(model.slot, dict(model.counts)).encode())

    prefix_cc_tx, prefix_uav = f"{k.prefix}/cc/tx/", f"{k.prefix}/uav/"
    while True:
        key, data, attachment = get(q, ctx.scenario.sil.lockstep_timeout_s * 10, "the control centre", bus)
        try:
            if key == k.clock():
                tick = protocol.Tick.decode(data, key)
                bus.put(k.clock_air(), data)             # after every command sent before it
                if tick.final:
                    bus.put(k.link_stats(), protocol.encode_counters(model.counts))
                    return ctx
                if tick.sub == 0 and tick.slot >= 0:
                    gains = model.start_slot(tick.slot)
                    bus.put(k.link_csi(), protocol.Csi(model.slot, gains).encode())
            elif key == k.link_alloc():
                alloc = protocol.Alloc.decode(data, key, w.n_uav, max_theta)
                model.allocate(alloc.slot, alloc.links)
                done_if_complete()
            elif key == k.link_control():
                model.control(protocol.json_object(data, key))
            elif key.startswith(prefix_cc_tx):
                j = k.parse_cc_tx_key(key)
                if j > w.n_uav:
                    raise ValueError(f"no UAV_A {j}")
                if model.command(j - 1):
                    deliver(k.uav_rx(j), data)
                elif attachment is not None:            # a sensing request lost on the way
                    model.request_lost(j - 1, protocol.decode_slot_attachment(attachment, key))
                    done_if_complete()
            elif key.startswith(prefix_uav):
                j, kind = k.parse_uav_key(key)
                if j > w.n_uav:
                    raise ValueError(f"no UAV_A {j}")
                if kind == "tx":
                    model.counts["telemetry_passed"] += 1
                    deliver(k.cc_rx(j), data)
                elif kind == "sense":
                    slot = protocol.decode_slot_attachment(attachment, key)
                    report = protocol.ReportParts.decode(data, key)
                    passed = [blob for kk, blob in report.parts if model.sensing_part(j - 1, kk, slot)]
                    if passed:
                        deliver(k.cc_rx(j), b"".join(passed))
                    done_if_complete()
        except (ValueError, KeyError, TypeError, ProcessError) as err:
            model.counts["bad_input"] += 1
            print(f"link_emulator: dropped message on {key}: {err}", file=sys.stderr, flush=True)


def main(argv: list[str] | None = None) -> int:
    args = parser("link_emulator", slots=True).parse_args(argv)
    return run_main("link_emulator", lambda: serve(args))


if __name__ == "__main__":
    sys.exit(main())
