"""The periodic benchmark (Sec. V-C): every UAV_A is sensed in slots 0, interval, 2 interval,
... whatever the outcome (the paper's 1 s, 8 s, ... with 7-slot intervals), eq. (52)."""
from __future__ import annotations

import numba

from .allocation import allocate_scheduled, schedule_all


@numba.njit(cache=True, error_model="numpy")
def plan(t, sp, cc, st, pl):
    schedule_all(pl, t % sp.interval == 0, sp.q_inv)
    allocate_scheduled(cc, pl)
