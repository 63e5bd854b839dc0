"""`python -m ue_sim --config CFG --connect ROUTER --seed S --out DIR`"""
from __future__ import annotations

import json
import queue
import sys
from pathlib import Path

import numpy as np

from scc.sil.process import get, loads, parser, run_main, setup, unpack_truth

from .evaluator import UeEvaluator


def serve(args):
    ctx = setup("ue_sim", args)
    k = ctx.keys
    ev = UeEvaluator(ctx.world, ctx.seed)
    q: queue.Queue = queue.Queue()
    ctx.bus.subscribe_queue(k.clock_air(), q)
    ctx.bus.subscribe_queue(k.truth_all(), q)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    print("ue_sim ready", file=sys.stderr, flush=True)
    final_slot = None
    while True:
        key, data = get(q, ctx.scenario.sil.lockstep_timeout_s * 10, "truth samples")
        if key == k.clock_air():
            msg = loads(data, key)
            if msg["final"]:
                final_slot = msg["slot"]
        else:
            slot, x = unpack_truth(data)
            ev.add_truth(slot, k.parse_truth_key(key), x)
        while ev.ready():
            ev.evaluate()
        if final_slot is not None and ev.next_slot > final_slot:
            np.save(out / "ue_errors.npy", np.array(ev.errors))
            summary = ev.summary()
            (out / "ue_eval.json").write_text(json.dumps(summary) + "\n")
            ctx.bus.put_json(ctx.eval_summary_key(), summary)
            return ctx


def main(argv: list[str] | None = None) -> int:
    args = parser("ue_sim", out=True).parse_args(argv)
    return run_main("ue_sim", lambda: serve(args))


if __name__ == "__main__":
    sys.exit(main())
