"""The scheduling quantities of Prop. 1 (eq. 45-50); the schemes that use them are in scc.schemes."""
from __future__ import annotations

import numba
import numpy as np

from .positioning import projected_variance
from .stability import open_loop_moment_ahead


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
def qos_ratio(h_served, sigma2_served, q2):
    """max_m h^T Q h / sigma^2_dq,m over the UEs a UAV_A serves: at most 1 iff the UAV_A meets
    the per-UAV condition (46) of Prop. 1 with the second moment Q (0 when it serves none)."""
    best = 0.0
    for m in range(h_served.shape[0]):
        v = projected_variance(h_served[m], q2) / sigma2_served[m]
        if v > best:
            best = v
    return best


@numba.njit(cache=True, inline="always", error_model="numpy")
def look_ahead(steps, a, a_pred, q_w, served_h, served_sigma2, served_count, xbar, e, qc, qo,
               ahead, scratch):
    """What a scheme with a look-ahead needs of the state: ahead[j, 0] = g(Q^(c)_t+1) and
    ahead[j, k] = g(Q^(o)_t+k), k = 1 .. steps, with g the per-UAV QoS ratio of Prop. 1
    (scc.models.scheduling.qos_ratio) and Q^(o)_t+k the open-loop second moment k slots ahead."""
    work, q2 = scratch[:6], scratch[6:8, :2]
    for j in range(xbar.shape[0]):
        n = served_count[j]
        h, s2 = served_h[j, :n], served_sigma2[j, :n]
        ahead[j, 0] = qos_ratio(h, s2, qc[j])
        ahead[j, 1] = qos_ratio(h, s2, qo[j])
        for k in range(2, steps + 1):
            open_loop_moment_ahead(a, a_pred, q_w, xbar[j], e[j], k, work, q2)
            ahead[j, k] = qos_ratio(h, s2, q2)
