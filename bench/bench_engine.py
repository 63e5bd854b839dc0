"""Benchmark of the batch engine on the paper's scenario (configs/paper.yaml, proposed scheme).

    python bench/bench_engine.py [--slots 1000000] [--baseline-slots 3000]

Measures, on one core (the process pins itself to one CPU and limits BLAS/OpenMP to a thread):

(a) the engine, ``scc.engine.run(sc, slots=N)``: median of 3 runs after one warm-up run that
    compiles; random-number generation, world set-up and all slot work are included;
(b) the straightforward baseline: the same code, i.e. the same per-slot functions of
    scc/slot.py called slot by slot, with the JIT disabled (NUMBA_DISABLE_JIT=1 in a
    subprocess); median of 3 runs of --baseline-slots slots. Its metrics are checked to equal
    the compiled engine's for the same slots;
(c) peak memory (VmHWM: the process's own peak resident set) of a fresh process running 10^5 and
    10^6 slots without traces, to show that memory does not grow with the number of slots.

By default numba compiles into a fresh cache directory, so the numbers are those of the current
sources (numba's cache is not invalidated when a called function in another file changes);
--reuse-cache uses the normal cache instead.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "configs" / "paper.yaml"
SCHEME = "proposed"
THREAD_VARS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS")


def _one_core() -> int:
    """Limit this process (and its children) to one CPU and one BLAS thread; returns the CPU."""
    for var in THREAD_VARS:
        os.environ[var] = "1"
    cpu = min(os.sched_getaffinity(0))
    os.sched_setaffinity(0, {cpu})
    return cpu


def _scenario():
    sys.path.insert(0, str(ROOT))
    from scc.config import load_scenario
    return load_scenario(CONFIG)


def _timed_runs(slots: int, repeats: int, warmup_slots: int) -> dict:
    """Warm-up run (compiles unless the JIT is off), then `repeats` timed runs of `slots`."""
    from scc import engine
    sc = _scenario()
    t = time.perf_counter()
    engine.run(sc, slots=warmup_slots, scheme=SCHEME)
    warmup_s = time.perf_counter() - t
    times, metrics = [], None
    for _ in range(repeats):
        t = time.perf_counter()
        res = engine.run(sc, slots=slots, scheme=SCHEME)
        times.append(time.perf_counter() - t)
        metrics = res.metrics.data
    return {"slots": slots, "times_s": times, "warmup_s": warmup_s, "metrics": metrics}


def _child(mode: str, slots: int, repeats: int) -> None:
    """Subprocess entry: prints one JSON line."""
    _one_core()
    if mode == "baseline":
        import numba
        from scc import slot
        assert numba.config.DISABLE_JIT and not hasattr(slot.cc_plan, "py_func"), "JIT is on"
        out = _timed_runs(slots, repeats, warmup_slots=min(slots, 50))
    else:  # memory
        from scc import engine
        sc = _scenario()
        engine.run(sc, slots=100, scheme=SCHEME)             # load the compiled code
        before = _peak_rss_kib()
        t = time.perf_counter()
        engine.run(sc, slots=slots, scheme=SCHEME)
        out = {"slots": slots, "seconds": time.perf_counter() - t, "maxrss_before_kib": before,
               "maxrss_kib": _peak_rss_kib()}
    print(json.dumps(out))


def _peak_rss_kib() -> int:
    """This process's own peak resident set (KiB): VmHWM of /proc/self/status. Not
    getrusage's ru_maxrss: Linux carries that over exec from the process that forked us, so a
    child of this benchmark (which compiled with LLVM, ~490 MiB) reported the parent's peak."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1])
    except OSError:
        pass
    import resource
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss


def _run_child(mode: str, slots: int, repeats: int, extra_env: dict | None = None) -> dict:
    env = dict(os.environ, **(extra_env or {}))
    cmd = [sys.executable, __file__, "--_child", mode, "--slots", str(slots),
           "--repeats", str(repeats)]
    done = subprocess.run(cmd, env=env, capture_output=True, text=True, check=False)
    if done.returncode != 0:
        sys.exit(f"{mode} subprocess failed:\n{done.stderr}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def _median(xs: list[float]) -> float:
    return sorted(xs)[len(xs) // 2]


def _machine() -> dict:
    model = "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    import numba
    import numpy
    return {"nproc": os.cpu_count(), "cpu": model, "python": sys.version.split()[0],
            "numpy": numpy.__version__, "numba": numba.__version__}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--slots", type=int, default=1_000_000, help="slots per engine run")
    ap.add_argument("--baseline-slots", type=int, default=3000, help="slots per baseline run")
    ap.add_argument("--repeats", type=int, default=3, help="timed runs (the median is reported)")
    ap.add_argument("--memory-slots", type=int, nargs=2, default=(100_000, 1_000_000),
                    metavar=("SMALL", "LARGE"), help="slot counts of the memory comparison")
    ap.add_argument("--reuse-cache", action="store_true",
                    help="use numba's normal cache instead of compiling into a fresh one")
    ap.add_argument("--_child", choices=("baseline", "memory"), help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args._child:
        _child(args._child, args.slots, args.repeats)
        return

    cpu = _one_core()
    cache = None
    if not args.reuse_cache:
        cache = tempfile.TemporaryDirectory(prefix="scc-bench-numba-")
        os.environ["NUMBA_CACHE_DIR"] = cache.name       # children reuse this compiled code
    machine = _machine()
    load_before = os.getloadavg()

    print(f"machine: {machine['cpu']}, nproc {machine['nproc']}; pinned to CPU {cpu}; "
          f"python {machine['python']}, numpy {machine['numpy']}, numba {machine['numba']}")
    print(f"scenario: {CONFIG.relative_to(ROOT)}, scheme {SCHEME}; load average "
          f"{load_before[0]:.2f} at start")

    eng = _timed_runs(args.slots, args.repeats, warmup_slots=min(args.slots, 5000))
    eng_rate = args.slots / _median(eng["times_s"])
    print(f"engine:   warm-up (compile) {eng['warmup_s']:.1f} s; runs of {args.slots:,} slots: "
          + ", ".join(f"{t:.2f} s" for t in eng["times_s"]))

    base = _run_child("baseline", args.baseline_slots, args.repeats, {"NUMBA_DISABLE_JIT": "1"})
    base_rate = args.baseline_slots / _median(base["times_s"])
    print(f"baseline: runs of {args.baseline_slots:,} slots (NUMBA_DISABLE_JIT=1): "
          + ", ".join(f"{t:.2f} s" for t in base["times_s"]))
    same = _timed_runs(args.baseline_slots, 1, warmup_slots=10)["metrics"] == base["metrics"]
    print(f"baseline metrics equal the compiled engine's for the same {args.baseline_slots:,} "
          f"slots: {'yes' if same else 'NO'}")

    mem = [_run_child("memory", n, 1) for n in args.memory_slots]
    load_after = os.getloadavg()

    rows = [
        ("engine (numba), median of %d" % args.repeats, f"{args.slots:,}",
         f"{_median(eng['times_s']):.2f} s", f"{eng_rate:,.0f}"),
        ("baseline (NUMBA_DISABLE_JIT=1), median of %d" % args.repeats,
         f"{args.baseline_slots:,}", f"{_median(base['times_s']):.2f} s", f"{base_rate:,.0f}"),
    ]
    print()
    print(f"| {'measurement':46} | {'slots':>9} | {'time':>8} | {'slots/s':>9} |")
    print(f"|{'-' * 48}|{'-' * 10}:|{'-' * 9}:|{'-' * 10}:|")
    for r in rows:
        print(f"| {r[0]:46} | {r[1]:>9} | {r[2]:>8} | {r[3]:>9} |")
    print(f"| {'speed-up engine / baseline':46} | {'':>9} | {'':>8} | "
          f"{eng_rate / base_rate:>8,.0f}x |")
    print()
    print(f"| {'peak memory (fresh process, no traces)':46} | {'slots':>9} | {'peak RSS':>10} |")
    print(f"|{'-' * 48}|{'-' * 10}:|{'-' * 11}:|")
    for m in mem:
        print(f"| {'engine.run':46} | {m['slots']:>9,} | {m['maxrss_kib'] / 1024:>6.1f} MiB |")
    print()
    grow = (mem[-1]["maxrss_kib"] - mem[0]["maxrss_kib"]) / 1024
    print(f"memory growth from {args.memory_slots[0]:,} to {args.memory_slots[1]:,} slots: "
          f"{grow:+.1f} MiB")
    print(f"requirement >= 100,000 slots/s on one core: "
          f"{'met' if eng_rate >= 100_000 else 'NOT met'} ({eng_rate:,.0f} slots/s); "
          f"load average {load_after[0]:.2f} at end")


if __name__ == "__main__":
    main()
