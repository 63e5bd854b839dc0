"""The paper's co-design scheme (Sec. IV): sense UAV_A j when kappa_j >= 0 (eq. 50-51), with
the blocklength of eq. (52) (the same success target P_req^(1/3) on each of its three links)."""
from __future__ import annotations

import numba

from .allocation import allocate_scheduled


@numba.njit(cache=True, error_model="numpy")
def plan(t, sp, cc, st, pl):
    kap, phi, target = pl.kappa, pl.phi, pl.target
    for j in range(phi.shape[0]):
        phi[j] = kap[j] >= 0.0                      # eq. (51)
        target[j] = sp.q_inv                        # eq. (52)
    allocate_scheduled(cc, pl)
