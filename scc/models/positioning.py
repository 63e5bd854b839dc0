"""UE positioning (eq. 16-23) and its MSE under UAV_A control error (eq. 32-39)."""
from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from .geometry import range_jacobian


@dataclass(frozen=True)
class UeGeometry:
    """Per-UE constants of eq. (20), (22), (23), (42), (47) at the true UE position p_m.

    h: (N_A^U, 2) rows h_m^j(p_m); s: (2, N_A^U) S(p_m) = P H^T; trace_p = tr P(p_m).
    """

    h: np.ndarray
    s: np.ndarray
    trace_p: float

    @classmethod
    def at(cls, p: np.ndarray, hps: np.ndarray, h_v: float) -> "UeGeometry":
        h = range_jacobian(p, 0.0, hps, h_v)
        pm = np.linalg.inv(h.T @ h)
        return cls(h=h, s=pm @ h.T, trace_p=float(np.trace(pm)))


def threshold(mse_req: float, sigma_r2: float, trace_p: float) -> float:
    """Thr_m = MSE_req - sigma_r^2 tr P(p_m) (below eq. 45)."""
    return mse_req - sigma_r2 * trace_p


def projected_threshold(mse_req: float, sigma_r2: float, trace_p: float) -> float:
    """sigma^2_dq,m = Thr_m / tr P(p_m) (eq. 47)."""
    return threshold(mse_req, sigma_r2, trace_p) / trace_p


# Hot-path helpers are inlined into their callers (no call overhead, no array-view refcounts).
_INLINE = dict(cache=True, inline="always", error_model="numpy")


@numba.njit(**_INLINE)
def projected_variance(h, q2):
    """h^T Q h: squared projected length of a UAV_A covariance ellipse on the UE direction (eq. 35)."""
    return (h[0] * (q2[0, 0] * h[0] + q2[0, 1] * h[1])
            + h[1] * (q2[1, 0] * h[0] + q2[1, 1] * h[1]))


@numba.njit(**_INLINE)
def serving_weight(s, j):
    """tr(S diag(e_j) S^T) = |S_:,j|^2: how the j-th serving UAV_A's error enters tr Q_dp (eq. 36)."""
    return s[0, j] * s[0, j] + s[1, j] * s[1, j]


@numba.njit(**_INLINE)
def event_sum(base, c_cl, c_ol, p_cl):
    """E{MSE} = sum over the 2^n events g of P_g MSE_g (eq. 37-39), in closed form.

    Event g is a bit pattern (bit j set = the j-th serving UAV_A is closed loop); its MSE is
    base + sum_j c_j with c_j = c_cl[j] or c_ol[j] (eq. 35-36), its probability the product of
    p_cl[j] or 1 - p_cl[j] (eq. 39). MSE_g is one term per UAV_A added to base and the P_g sum
    to one, so by linearity of expectation the 2^n-term sum is exactly

        base + sum_j (p_cl[j] c_cl[j] + (1 - p_cl[j]) c_ol[j]),

    n terms instead of n 2^n (tests/test_slot_kernels sums the 2^n events of eq. 39 itself).
    """
    total = base
    for j in range(c_cl.shape[0]):
        total += p_cl[j] * c_cl[j] + (1.0 - p_cl[j]) * c_ol[j]
    return total


@numba.njit(cache=True, error_model="numpy")
def expected_mse(s, base, d_cl, d_ol, p_cl):
    """E{MSE_m,t+1} over all 2^(N_A^U) sensing events (eq. 37-39).

    s: S(p_m) (2 x n); base = sigma_r^2 tr P(p_m); d_cl[j], d_ol[j] = h^T Q^(c|o) h of the j-th
    serving UAV_A; p_cl[j] = P^(c)_j (eq. 37). See :func:`event_sum`.
    """
    n = d_cl.shape[0]
    c = np.empty((2, n))
    for j in range(n):
        w = serving_weight(s, j)
        c[0, j] = w * d_cl[j]
        c[1, j] = w * d_ol[j]
    return event_sum(base, c[0], c[1], p_cl)


@numba.njit(**_INLINE)
def range_report(px, py, qx, qy, h_v, sigma_r, z):
    """r^ = ||p^3D - q^3D|| + n_r (eq. 16, 17): one UE's TWR range to a UAV_A at (qx, qy)."""
    dx = px - qx
    dy = py - qy
    return np.sqrt(dx * dx + dy * dy + h_v * h_v) + sigma_r * z


@numba.njit(**_INLINE)
def ranging(p, q_true, h_v, sigma_r, z, out):
    """r^_m^j = ||p_m^3D - q_j,t^3D|| + n_r (eq. 16, 17) to the serving UAV_A's true positions."""
    for j in range(q_true.shape[0]):
        out[j] = range_report(p[0], p[1], q_true[j, 0], q_true[j, 1], h_v, sigma_r, z[j])
