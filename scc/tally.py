"""The counters of a run, kept the same way by the batch engine and the CC service.

One :class:`Tally` per run; :func:`count_plan` counts a slot's schedule, symbols, cap hits,
successes and service failures (a UE-slot whose E{MSE} for the next slot, eq. 38, exceeds
MSE_req); :func:`count_errors` the UEs' realised ILS errors of a slot. :func:`totals` turns them
into :class:`scc.metrics.Totals`.

A run whose scheme never reads MSE_req (``SchemeSpec.reads_mse_req`` false) is the same run at
any MSE_req: only its service failures depend on the threshold. Such a run can count them at
further thresholds at once (``Tally.zeros(..., count_at=...)``, ``totals(..., at=k)``), which is
how the reproduction runs one trajectory for a whole MSE_req sweep of those schemes.
"""
from __future__ import annotations

from typing import NamedTuple

import numba
import numpy as np

from .metrics import Totals

# stats[...] of a Tally
MAX_EXP_MSE, CAP_HITS, MAX_ERR, SUM_ERR2, ERR_COUNT = range(5)


class Tally(NamedTuple):
    schedules: np.ndarray       # (N_A,) int64
    successes: np.ndarray       # (N_A,) int64
    symbols: np.ndarray         # (N_A,) float
    failures: np.ndarray        # (M,) int64: UE-slots with E{MSE} > MSE_req
    stats: np.ndarray           # (5,) max E{MSE}, cap hits, max ILS error, sum err^2, err count
    count_at: np.ndarray        # (K,) further MSE_req thresholds the failures are counted at
    failures_at: np.ndarray     # (K, M) int64: UE-slots with E{MSE} > count_at[k]

    @classmethod
    def zeros(cls, n_uav: int, n_ue: int, count_at: tuple[float, ...] = ()) -> "Tally":
        """Zero counters; `count_at`: further thresholds to count the failures at."""
        k = len(count_at)
        return cls(np.zeros(n_uav, np.int64), np.zeros(n_uav, np.int64), np.zeros(n_uav),
                   np.zeros(n_ue, np.int64), np.zeros(5), np.array(count_at, dtype=float),
                   np.zeros((k, n_ue), np.int64))


_INLINE = dict(cache=True, inline="always", error_model="numpy")


@numba.njit(**_INLINE)
def slot_symbols(theta, j):
    """Symbols spent on UAV_A j in a slot: theta_j^1 + theta_j^2 + theta_j^3 (eq. 40)."""
    return theta[j, 0] + theta[j, 1] + theta[j, 2]


@numba.njit(**_INLINE)
def count_plan(ty, pl, success, mse_req):
    """Count one slot: schedules, symbols and cap hits of the plan, successful sensings, and
    the UEs whose expected MSE for the next slot exceeds mse_req (and each of ty.count_at)."""
    exp_mse, phi, theta, cap_hit = pl.exp_mse, pl.phi, pl.theta, pl.cap_hit
    failures, stats, schedules, symbols, successes = (ty.failures, ty.stats, ty.schedules,
                                                      ty.symbols, ty.successes)
    count_at, failures_at = ty.count_at, ty.failures_at
    for m in range(exp_mse.shape[0]):
        if exp_mse[m] > mse_req:
            failures[m] += 1
        for k in range(count_at.shape[0]):
            if exp_mse[m] > count_at[k]:
                failures_at[k, m] += 1
        if exp_mse[m] > stats[MAX_EXP_MSE]:
            stats[MAX_EXP_MSE] = exp_mse[m]
    for j in range(phi.shape[0]):
        if phi[j]:
            schedules[j] += 1
            symbols[j] += slot_symbols(theta, j)
            for k in range(3):
                if cap_hit[j, k]:
                    stats[CAP_HITS] += 1
            if success[j]:
                successes[j] += 1


@numba.njit(**_INLINE)
def count_errors(ty, err):
    """Count the realised ILS errors of one slot (max, sum of squares, count)."""
    stats = ty.stats
    for m in range(err.shape[0]):
        if err[m] > stats[MAX_ERR]:
            stats[MAX_ERR] = err[m]
        stats[SUM_ERR2] += err[m] * err[m]
        stats[ERR_COUNT] += 1


def totals(ty: Tally, slots: int, slot_s: float, errors: dict | None = None,
           at: int | None = None) -> Totals:
    """The run's :class:`~scc.metrics.Totals`; `errors` (max_position_error, sum_err2,
    err_count) replaces the error counters when the UEs are evaluated elsewhere (SIL); `at`
    = k: the service failures counted at the threshold ty.count_at[k] instead of MSE_req."""
    failures = ty.failures if at is None else ty.failures_at[at]
    err = errors or {"max_position_error": ty.stats[MAX_ERR], "sum_err2": ty.stats[SUM_ERR2],
                     "err_count": ty.stats[ERR_COUNT]}
    return Totals(slots=slots, slot_s=slot_s, schedules=ty.schedules.copy(),
                  successes=ty.successes.copy(), symbols=ty.symbols.copy(),
                  failures_per_ue=failures.copy(), max_expected_mse=float(ty.stats[MAX_EXP_MSE]),
                  max_position_error=float(err["max_position_error"]),
                  cap_hits=int(ty.stats[CAP_HITS]), sum_err2=float(err["sum_err2"]),
                  err_count=int(err["err_count"]))
