"""SIL speed: lockstep slots per second end to end (all processes, real Zenoh router).

    python bench/bench_sil.py [--config configs/paper.yaml] [--slots 300] [--runs 3]

Each run starts the whole process graph; the rate is measured inside the run, over the CC's slot
loop (first tick to last command), so start-up (process launch, imports, compiled-code load,
vehicle discovery, arming) is reported apart. Prints the median over runs.
"""
from __future__ import annotations

import argparse
import statistics
import tempfile
import time

from scc.config import load_scenario
from scc.sil.launch import run_sil


def timed(cfg: str, slots: int) -> tuple[float, float]:
    """(wall time of the whole run, wall time of the slot loop)."""
    sc = load_scenario(cfg)
    with tempfile.TemporaryDirectory() as out:
        t = time.perf_counter()
        m = run_sil(cfg, sc, slots=slots, out=out)
        return time.perf_counter() - t, m["sil"]["slot_loop_s"]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--config", default="configs/paper.yaml")
    ap.add_argument("--slots", type=int, default=300)
    ap.add_argument("--runs", type=int, default=3)
    a = ap.parse_args()
    runs = [timed(a.config, a.slots) for _ in range(a.runs)]
    walls = [w for w, _ in runs]
    rates = [a.slots / loop for _, loop in runs]
    print(f"{a.config}, {a.slots} slots, {a.runs} runs: lockstep {statistics.median(rates):.1f} "
          f"slots/s end to end (median; runs: {', '.join(f'{r:.1f}' for r in rates)}); "
          f"whole run incl. start-up {statistics.median(walls):.1f} s (median)")


if __name__ == "__main__":
    main()
