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


@numba.njit(cache=True)
def projected_variance(h, q2):
    """h^T Q h: squared projected length of a UAV_A covariance ellipse on the UE direction (eq. 35)."""
    return (h[0] * (q2[0, 0] * h[0] + q2[0, 1] * h[1])
            + h[1] * (q2[1, 0] * h[0] + q2[1, 1] * h[1]))


@numba.njit(cache=True)
def expected_mse(s, base, d_cl, d_ol, p_cl):
    """E{MSE_m,t+1} over all 2^(N_A^U) sensing events (eq. 37-39).

    s: S(p_m) (2 x n); base = sigma_r^2 tr P(p_m); d_cl[j], d_ol[j] = h^T Q^(c|o) h of the j-th
    serving UAV_A; p_cl[j] = P^(c)_j (eq. 37). Each event g is a bit pattern (bit j set = CL);
    its MSE is tr(Q_dp) of eq. (35)-(36), its probability eq. (39).
    """
    n = d_cl.shape[0]
    w = np.empty(n)
    for j in range(n):
        w[j] = s[0, j] * s[0, j] + s[1, j] * s[1, j]      # tr(S diag(e_j) S^T)
    total = 0.0
    for g in range(1 << n):
        prob = 1.0
        mse = base
        for j in range(n):
            if (g >> j) & 1:
                prob *= p_cl[j]
                mse += w[j] * d_cl[j]
            else:
                prob *= 1.0 - p_cl[j]
                mse += w[j] * d_ol[j]
        total += prob * mse
    return total


@numba.njit(cache=True)
def ranging(p, q_true, h_v, sigma_r, z, out):
    """r^_m^j = ||p_m^3D - q_j,t^3D|| + n_r (eq. 16, 17) to the serving UAV_A's true positions."""
    for j in range(q_true.shape[0]):
        dx = p[0] - q_true[j, 0]
        dy = p[1] - q_true[j, 1]
        out[j] = np.sqrt(dx * dx + dy * dy + h_v * h_v) + sigma_r * z[j]
