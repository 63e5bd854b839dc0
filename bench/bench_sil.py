"""SIL speed: lockstep slots per second end to end (all processes, real Zenoh router).

    python bench/bench_sil.py [--config configs/paper.yaml] [--slots 300] [--runs 3]

Each run starts the whole process graph; the start-up (process launch, imports, compiled-code
cache load, vehicle discovery, arming) is measured by a run of 1 slot and subtracted. Prints
the median over runs.
"""
from __future__ import annotations

import argparse
import statistics
import tempfile
import time

from scc.config import load_scenario
from scc.sil.launch import run_sil


def timed(cfg: str, slots: int) -> float:
    sc = load_scenario(cfg)
    with tempfile.TemporaryDirectory() as out:
        t = time.perf_counter()
        run_sil(cfg, sc, slots=slots, out=out)
        return time.perf_counter() - t


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--config", default="configs/paper.yaml")
    ap.add_argument("--slots", type=int, default=300)
    ap.add_argument("--runs", type=int, default=3)
    a = ap.parse_args()
    starts = [timed(a.config, 1) for _ in range(a.runs)]
    fulls = [timed(a.config, a.slots) for _ in range(a.runs)]
    s, f = statistics.median(starts), statistics.median(fulls)
    rate = (a.slots - 1) / (f - s)
    print(f"{a.config}: start-up {s:.2f} s (median of {a.runs}); {a.slots} slots in {f:.2f} s; "
          f"lockstep {rate:.1f} slots/s end to end after start-up")


if __name__ == "__main__":
    main()
