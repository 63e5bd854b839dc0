"""Interleaved A/B of the batch engine between two checkouts, on one pinned core.

    python bench/ab_engine.py BASE_DIR NEW_DIR [--slots 300000] [--rounds 5] [--scheme proposed]

Each round runs BASE, then NEW, each in a fresh process pinned to the same CPU with its own numba
cache directory (so each compiles its own sources): a 5000-slot warm-up, then the median of 3
runs of --slots slots of configs/paper.yaml in process CPU time (steadier than wall time on a
shared machine). Prints each round's slots/s and NEW/BASE ratio, then the median ratio, and
whether the two give the same metrics (a change that should not move the numbers must not).
Make BASE with e.g. ``git worktree add /tmp/base HEAD~1``.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

_CHILD = r"""
import json, sys, time
from pathlib import Path
root, n, scheme = Path(sys.argv[1]), int(sys.argv[2]), sys.argv[3]
sys.path.insert(0, str(root))
from scc.config import load_scenario
from scc import engine
sc = load_scenario(root / "configs" / "paper.yaml")
engine.run(sc, slots=5000, scheme=scheme)
times = []
for _ in range(3):
    t = time.process_time()
    res = engine.run(sc, slots=n, scheme=scheme)
    times.append(time.process_time() - t)
m = res.metrics.data
print(json.dumps({"slots_per_s": n / sorted(times)[1],
                  "metrics": {k: m[k] for k in ("service_failure_rate", "symbols_rate",
                                                "scheduling_rate", "sensing_success_rate")}}))
"""


def run_one(root: Path, slots: int, scheme: str, cpu: int, cache: Path) -> dict:
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache), PYTHONPATH=str(root),
               OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1", MKL_NUM_THREADS="1")
    out = subprocess.run(["taskset", "-c", str(cpu), sys.executable, "-c", _CHILD, str(root),
                          str(slots), scheme], env=env, capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("base", type=Path)
    ap.add_argument("new", type=Path)
    ap.add_argument("--slots", type=int, default=300_000)
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--scheme", default="proposed")
    ap.add_argument("--cpu", type=int, default=max(os.sched_getaffinity(0)))
    args = ap.parse_args()
    caches = {k: Path(tempfile.mkdtemp(prefix=f"numba-{k}-")) for k in ("base", "new")}
    ratios, same = [], True
    for r in range(1, args.rounds + 1):
        a = run_one(args.base.resolve(), args.slots, args.scheme, args.cpu, caches["base"])
        b = run_one(args.new.resolve(), args.slots, args.scheme, args.cpu, caches["new"])
        ratios.append(b["slots_per_s"] / a["slots_per_s"])
        same &= a["metrics"] == b["metrics"]
        print(f"round {r}: base {a['slots_per_s']:,.0f}, new {b['slots_per_s']:,.0f} slots/s, "
              f"new/base {ratios[-1]:.3f}", flush=True)
    print(f"median new/base {statistics.median(ratios):.3f} over {args.rounds} rounds; "
          f"metrics {'identical' if same else 'DIFFER'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
