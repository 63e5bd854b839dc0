"""The conventional system of Sec. V-A: no sensing and no control (B u removed from eq. 11);
the UAV_A drift freely and the CC's prediction is the open-loop one."""
from __future__ import annotations

import numba

from .allocation import allocate_scheduled, schedule_all


@numba.njit(cache=True, error_model="numpy")
def plan(t, sp, cc, st, pl):
    schedule_all(pl, False, sp.q_inv)
    allocate_scheduled(cc, pl)
