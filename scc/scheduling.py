"""The scheduling quantity of Prop. 1 (eq. 45-50); the schemes that use it are in scc.schemes."""
from __future__ import annotations

import numba
import numpy as np

from .positioning import projected_variance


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
