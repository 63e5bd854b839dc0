"""`python -m uav_sim --config CFG --uav 3 [--uav 1,2,3] --connect ROUTER --seed S`

One OS process hosting one (or several) simulated UAV_A on the Zenoh bus: it follows the
clock, publishes MAVLink telemetry and its truth (evaluation only), answers the CC.
"""
from __future__ import annotations

import queue
import sys
import time

from scc.sil.process import ProcessError, loads, pack_truth, parser, run_main, setup

from .vehicle import SimVehicle


def serve(args) -> None:
    ctx = setup("uav_sim", args)
    try:
        ids = [int(v) for v in args.uav.split(",")]
    except ValueError:
        raise ProcessError(f"--uav {args.uav!r}: expected ids like 3 or 1,2,3") from None
    for j in ids:
        if not 1 <= j <= ctx.world.n_uav:
            raise ProcessError(f"--uav {j}: the scenario has UAV_A 1..{ctx.world.n_uav}")
    vehicles = {j: SimVehicle(ctx.world, j, ctx.seed) for j in ids}
    k = ctx.keys
    q: queue.Queue = queue.Queue()
    ctx.bus.subscribe_queue(k.clock_air(), q)
    for j in ids:
        ctx.bus.subscribe_queue(k.uav_rx(j), q)
    slot_s = ctx.scenario.dynamics.slot_s
    start = time.monotonic()
    print(f"uav_sim {ids} ready", file=sys.stderr, flush=True)

    def now(v: SimVehicle) -> float:
        return time.monotonic() - start if args.realtime else v.slot * slot_s

    idle_since = time.monotonic()
    while True:
        try:
            key, data = q.get(timeout=1.0)
        except queue.Empty:                       # before the first tick: 1 Hz heartbeat
            if time.monotonic() - idle_since > ctx.scenario.sil.lockstep_timeout_s * 10:
                raise ProcessError("no clock tick from the control centre") from None
            for j, v in vehicles.items():
                ctx.bus.put(k.uav_tx(j), v.autopilot.heartbeat())
            continue
        idle_since = time.monotonic()
        if key == k.clock_air():
            msg = loads(data, key)
            for j, v in vehicles.items():
                v.tick(msg["slot"], msg["slot"] * slot_s if not args.realtime else now(v))
                ctx.bus.put(k.truth(j), pack_truth(v.slot, v.x))
                for frame in v.telemetry():
                    ctx.bus.put(k.uav_tx(j), frame)
            if msg["final"]:
                return
            continue
        j = k.parse_uav_key(key)[0]
        v = vehicles[j]
        replies, blobs = v.handle(data, now(v))
        for frame in replies:
            ctx.bus.put(k.uav_tx(j), frame)
        for idx, blob in enumerate(blobs):
            ctx.bus.put(k.uav_sense(j, idx), blob)


def main(argv: list[str] | None = None) -> int:
    args = parser("uav_sim", uav=True).parse_args(argv)
    return run_main("uav_sim", lambda: serve(args))


if __name__ == "__main__":
    sys.exit(main())
