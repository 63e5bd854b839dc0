"""The continuous benchmark (Sec. V-B): every UAV_A is sensed in every slot, blocklength by
eq. (52)."""
from __future__ import annotations

import numba

from .allocation import allocate_scheduled, schedule_all


@numba.njit(cache=True, error_model="numpy")
def plan(t, sp, cc, st, pl):
    schedule_all(pl, True, sp.q_inv)
    allocate_scheduled(cc, pl)
