"""Sensing scheduling (Prop. 1, eq. 45-51) and the benchmark schemes of Sec. V."""
from __future__ import annotations

import numba
import numpy as np

from .positioning import projected_variance

PROPOSED, CONTINUOUS, PERIODIC, NONE = 0, 1, 2, 3
SCHEME_CODES = {"proposed": PROPOSED, "continuous": CONTINUOUS, "periodic": PERIODIC, "none": NONE}


@numba.njit(cache=True, inline="always", error_model="numpy")
def kappa(h_served, sigma2_served, lam2, qo):
    """kappa_j = max_m { h^T Q^(o)_dq h - lambda^2 sigma^2_dq,m } over the UEs j serves (eq. 50).

    -inf when the UAV_A serves no UE (it never needs sensing for the QoS).
    """
    best = -np.inf
    for m in range(h_served.shape[0]):
        v = projected_variance(h_served[m], qo) - lam2 * sigma2_served[m]
        if v > best:
            best = v
    return best


@numba.njit(cache=True, inline="always", error_model="numpy")
def scheduled(scheme, kappa_j, slot, interval):
    """phi_j,t (eq. 51) for the proposed scheme; the benchmark rules otherwise.

    continuous: every slot; periodic: slots 0, interval, 2 interval, ... (regardless of success);
    none: the conventional system without sensing and control.
    """
    if scheme == PROPOSED:
        return kappa_j >= 0.0
    if scheme == CONTINUOUS:
        return True
    if scheme == PERIODIC:
        return slot % interval == 0
    return False
