"""What a standard normal costs: NumPy's generator (the engine's named streams) against
counter-based generators drawn inside a compiled kernel (issue 17's suggestion).

    python bench/bench_random_draws.py [--chunk 4096] [--repeat 7]

A paper slot draws 149 standard normals (process noise 6 and sensor noise 7 per UAV_A, one per
serving UAV_A of each UE); the engine draws a chunk of 4096 slots of them at once. Measured on
one pinned core, best of --repeat, process CPU time, ns per normal:

(a) NumPy ``Generator(PCG64).standard_normal(out=...)`` (ziggurat), what scc.streams does;
(b) SplitMix64 of (key, counter) and Box-Muller, in a numba kernel;
(c) Philox4x32-10 of (key, counter) and Box-Muller, in a numba kernel;
(d) Philox4x32-10 raw 64-bit words only (a floor for any normal built from them: a ziggurat
    needs at least one word per normal).

Mean and standard deviation of the draws are printed as a sanity check.
"""
from __future__ import annotations

import argparse
import math
import os
import time

import numba
import numpy as np

NORMALS_PER_SLOT = 149


@numba.njit
def _splitmix(x):
    z = x + np.uint64(0x9E3779B97F4A7C15)
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    return z ^ (z >> np.uint64(31))


@numba.njit
def _mulhilo(a, b):
    p = np.uint64(a) * np.uint64(b)
    return np.uint32(p >> np.uint64(32)), np.uint32(p & np.uint64(0xFFFFFFFF))


@numba.njit
def _philox(c0, c1, c2, c3, k0, k1):
    """Philox4x32-10 (Salmon et al., SC'11) of counter (c0..c3) under key (k0, k1)."""
    for _ in range(10):
        hi0, lo0 = _mulhilo(np.uint32(0xD2511F53), c0)
        hi1, lo1 = _mulhilo(np.uint32(0xCD9E8D57), c2)
        c0, c1, c2, c3 = np.uint32(hi1 ^ c1 ^ k0), lo1, np.uint32(hi0 ^ c3 ^ k1), lo0
        k0 = np.uint32(k0 + np.uint32(0x9E3779B9))
        k1 = np.uint32(k1 + np.uint32(0xBB67AE85))
    return c0, c1, c2, c3


@numba.njit
def _box_muller(a, b, out, i):
    u1 = ((a >> np.uint64(11)) + np.uint64(1)) * (1.0 / 9007199254740993.0)
    u2 = (b >> np.uint64(11)) * (1.0 / 9007199254740992.0)
    r = math.sqrt(-2.0 * math.log(u1))
    out[i] = r * math.cos(2.0 * math.pi * u2)
    out[i + 1] = r * math.sin(2.0 * math.pi * u2)


@numba.njit
def splitmix_normals(key, out):
    for i in range(0, out.shape[0] - 1, 2):
        _box_muller(_splitmix(key ^ np.uint64(i)), _splitmix(key ^ np.uint64(i + 1)), out, i)


@numba.njit
def _words(c, key):
    a0, a1, a2, a3 = _philox(np.uint32(c), np.uint32(0), np.uint32(0), np.uint32(0),
                             np.uint32(key), np.uint32(7))
    return ((np.uint64(a0) << np.uint64(32)) | np.uint64(a1),
            (np.uint64(a2) << np.uint64(32)) | np.uint64(a3))


@numba.njit
def philox_normals(key, out):
    for i in range(0, out.shape[0] - 1, 2):
        a, b = _words(i, key)
        _box_muller(a, b, out, i)


@numba.njit
def philox_words(key, out):
    for i in range(0, out.shape[0] - 1, 2):
        a, b = _words(i, key)
        out[i] = a
        out[i + 1] = b


def _best(f, repeat: int) -> float:
    f()
    times = []
    for _ in range(repeat):
        t = time.process_time()
        f()
        times.append(time.process_time() - t)
    return min(times)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--chunk", type=int, default=4096, help="slots drawn at once")
    ap.add_argument("--repeat", type=int, default=7)
    args = ap.parse_args()
    os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
    n = NORMALS_PER_SLOT * args.chunk
    out, words = np.empty(n), np.empty(n, np.uint64)
    gen = np.random.Generator(np.random.PCG64(1))
    cases = [
        ("(a) NumPy PCG64 ziggurat", lambda: gen.standard_normal(out=out), out),
        ("(b) SplitMix64 + Box-Muller, numba", lambda: splitmix_normals(np.uint64(3), out), out),
        ("(c) Philox4x32-10 + Box-Muller, numba", lambda: philox_normals(3, out), out),
        ("(d) Philox4x32-10 words only, numba", lambda: philox_words(3, words), None),
    ]
    base = None
    for name, f, check in cases:
        ns = 1e9 * _best(f, args.repeat) / n
        base = base or ns
        stats = f"  mean {check.mean():+.4f} sd {check.std():.4f}" if check is not None else ""
        print(f"{name:40s} {ns:6.2f} ns per normal ({ns / base:.2f}x (a)), "
              f"{ns * NORMALS_PER_SLOT / 1000:.2f} us per slot{stats}")


if __name__ == "__main__":
    main()
