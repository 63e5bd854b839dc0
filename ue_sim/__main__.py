"""`python -m ue_sim --config CFG --connect ROUTER --seed S --out DIR`

The UEs' positioning service evaluated on the vehicles' truth keys (the CC never reads them):
after each slot it publishes every UE's realised ILS error and every UAV_A's true position
error on ``eval/errors`` and, on the final
tick, its totals on ``eval/summary``; the CC assembles the run's record from them.
"""
from __future__ import annotations

import queue
import sys

from scc.bus import protocol
from scc.node import freeze_heap, get, parser, run_main, setup

from .evaluator import UeEvaluator

RESEND_SLOTS = 4
"""How many of the last slots' errors the evaluator sends again when a slot repeats or a
resumed CC asks (:class:`~scc.bus.protocol.Tick` ``resend``)."""


def resends(tick: protocol.Tick, last_tick: int) -> bool:
    """Whether ``tick`` (not final) asks for the last slots' errors again: a resumed CC repeats
    a slot, or starts after its checkpoint and says so (``resend``): errors sent to the CC that
    died may never have been recorded."""
    return tick.sub == 0 and (0 <= tick.slot <= last_tick or tick.resend)


def serve(args):
    ctx = setup("ue_sim", args)
    k = ctx.keys
    ev = UeEvaluator(ctx.world, ctx.seed)
    q: queue.SimpleQueue = queue.SimpleQueue()
    ctx.bus.subscribe_queue(k.clock_air(), q)
    ctx.bus.subscribe_queue(k.truth_all(), q)
    freeze_heap()
    print("ue_sim ready", file=sys.stderr, flush=True)
    final_slot = None
    dropped = 0
    last_tick = -1
    recent: dict = {}                      # the last slots' errors, sent again on a repeated slot
    while True:
        key, data, _ = get(q, ctx.scenario.sil.lockstep_timeout_s * 10, "truth samples", ctx.bus)
        try:
            if key == k.clock_air():
                tick = protocol.Tick.decode(data, key)
                if tick.final:
                    final_slot = tick.slot
                elif resends(tick, last_tick):
                    for slot, (errors, pos) in sorted(recent.items()):
                        ctx.bus.put(k.eval_errors(), protocol.UeErrors(slot, errors, pos).encode())
                    if tick.resend:
                        print(f"ue_sim: a resumed CC at slot {tick.slot}: sent the errors of "
                              f"slots {sorted(recent)} again", file=sys.stderr, flush=True)
                last_tick = max(last_tick, tick.slot)
            else:
                j = k.parse_truth_key(key)
                if not 1 <= j <= ctx.world.n_uav:
                    raise protocol.ProtocolError(f"{key}: no UAV_A {j}")
                truth = protocol.Truth.decode(data, key)
                ev.add_truth(truth.slot, j, truth.x)
        except (protocol.ProtocolError, ValueError) as err:
            dropped += 1
            print(f"ue_sim: dropped {err}", file=sys.stderr, flush=True)
            continue
        while ev.ready():
            slot = ev.next_slot - 1
            errors, pos = ev.evaluate()
            recent[slot] = errors, pos
            recent.pop(slot - RESEND_SLOTS, None)
            ctx.bus.put(k.eval_errors(), protocol.UeErrors(slot, errors, pos).encode())
        if final_slot is not None and ev.next_slot > final_slot:
            s = ev.summary()
            ctx.bus.put(k.eval_summary(), protocol.EvalSummary(
                s["slots"], s["max_position_error"], s["sum_err2"], s["err_count"]).encode())
            return ctx


def main(argv: list[str] | None = None) -> int:
    args = parser("ue_sim").parse_args(argv)
    return run_main("ue_sim", lambda: serve(args))


if __name__ == "__main__":
    sys.exit(main())
