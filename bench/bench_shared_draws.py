"""Runs that share their draws (``scc.engine.run_many``) against the same runs one by one.

    python bench/bench_shared_draws.py [--slots 250000] [--rounds 3] [--members 6]

On one pinned core (BLAS threads 1), after a warm-up that loads the compiled code: each round
runs the members one by one (``engine.run`` each) and then together (``engine.run_many``),
in process CPU time, and checks that every member's metrics are the same both ways. The members
are the first --members points of the Fig. 12b grid (proposed scheme on configs/paper.yaml,
lambda x P_req), the experiments of ``scc reproduce`` that share one seed and stream layout.
Prints each round's times and together / one-by-one ratio.
"""
from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--slots", type=int, default=250_000)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--members", type=int, default=6)
    args = ap.parse_args()
    for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[var] = "1"
    cpu = max(os.sched_getaffinity(0))
    os.sched_setaffinity(0, {cpu})
    sys.path.insert(0, str(ROOT))
    from scc import engine
    from scc.config import load_scenario
    from scc.reproduce.experiments import SWEEP_LAMBDA, SWEEP_P_REQ

    grid = [(lam, p) for lam in SWEEP_LAMBDA for p in SWEEP_P_REQ][:args.members]
    scs = [load_scenario(ROOT / "configs" / "paper.yaml",
                         [f"scheme.scaling_factor={lam}", f"scheme.success_rate={p}"])
           for lam, p in grid]
    members = [engine.Member(sc, "proposed") for sc in scs]
    engine.run_many(members, 2000, 2)                       # load the compiled code
    ratios = []
    for r in range(args.rounds):
        t = time.process_time()
        alone = [engine.run(sc, slots=args.slots, seed=2, scheme="proposed").metrics.data
                 for sc in scs]
        t_alone = time.process_time() - t
        t = time.process_time()
        together = [res.metrics.data for res in engine.run_many(members, args.slots, 2)]
        t_together = time.process_time() - t
        same = together == alone
        ratios.append(t_together / t_alone)
        print(f"round {r + 1}: {len(members)} members x {args.slots:,} slots: one by one "
              f"{t_alone:.2f} s, together {t_together:.2f} s, ratio {ratios[-1]:.3f}, "
              f"metrics {'identical' if same else 'DIFFER'} (cpu {cpu})", flush=True)
        if not same:
            return 1
    print(f"median together / one by one: {statistics.median(ratios):.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
